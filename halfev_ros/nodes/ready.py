# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Start-up handshake: a node says it is ready once its publishers reach their readers.

The graph view (``count_subscribers``) of one participant does not prove that
another participant's writer has matched a reader, and a reliable writer only
delivers to matched readers: in lockstep a first message published too early
is lost for that reader (e.g. a recorder). So each controller watches the
writer-side match count of its own publishers (``get_subscription_count()``)
and, once every output has its consumers (plus ``extra_subscribers``),
publishes its name once on the latched ``graph_ready`` topic. The plant starts
the lockstep run only after the nodes named in its ``wait_for_ready``
parameter have reported.
"""

from std_msgs.msg import String

from halfev_ros import contract
from halfev_ros.nodes.common import LATCHED_QOS


def expected_readers(topic, extra):
    return len(contract.CONSUMERS.get(topic, ())) + extra


class ReadyAnnouncer:
    """Publish ``node``'s name on ``graph_ready`` once ``publishers`` are matched.

    :param publishers: {topic: publisher} of the node's outputs
    :param extra: readers expected beyond the graph's own consumers (1 with a recorder)
    """

    def __init__(self, node, publishers, extra=0):
        self.node = node
        self.publishers = publishers
        self.extra = extra
        self.ready = False
        self.pub = node.create_publisher(String, "graph_ready", LATCHED_QOS)
        self.timer = node.create_timer(0.02, self._check, clock=node.steady_clock)

    def missing(self):
        return {topic: (pub.get_subscription_count(), expected_readers(topic, self.extra))
                for topic, pub in self.publishers.items()
                if pub.get_subscription_count() < expected_readers(topic, self.extra)}

    def _check(self):
        if self.ready or self.missing():
            return
        self.ready = True
        self.timer.cancel()
        self.pub.publish(String(data=self.node.get_name()))


def ready_spec():
    from halfev_ros.config.params import Spec
    return Spec(int, 0, "", "Readers expected on each output beyond the graph's own consumers "
                "(1 with a recorder); the node reports graph_ready when they are matched",
                min=0, max=16, read_only=True)

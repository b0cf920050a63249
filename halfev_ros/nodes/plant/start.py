# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The plant's start: wait until the graph around it is connected, then begin the run.

Lockstep starts once every topic of the graph has its publishers and
subscribers (plus ``extra_subscribers`` per topic, e.g. a recorder) and the
controllers named in ``wait_for_ready`` have reported on ``graph_ready``
(:mod:`halfev_ros.nodes.ready`); a second producer of a command topic (another
simulation in the same domain and namespace) is refused. Paced mode starts
once connected, or after ``start_timeout`` anyway.
"""

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from halfev_ros import contract

# every controller's latched graph_ready sample must fit
LATCHED_READY_QOS = QoSProfile(depth=16, history=HistoryPolicy.KEEP_LAST,
                               reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)
CONTROLLERS = ("driver", "speed_pi", "current_pi", "commutation")
COMMAND_TOPICS = ("speed_ref", "current_ref", "duty", "gates")


class StartHandshake:
    """Polls the graph every 20 ms until the plant ``node`` may start, then calls ``begin(now)``.

    ``node.pub`` holds the plant's own publishers by topic (their matched readers are
    counted on the writer side); ``now`` is the node's steady time [s].
    """

    def __init__(self, node, begin):
        self.node = node
        self.begin = begin
        values = node.values
        self.lockstep = values["mode"] == "lockstep"
        self.extra = values["extra_subscribers"]
        node.declare_parameter(
            "wait_for_ready", list(CONTROLLERS),
            ParameterDescriptor(description="Lockstep: nodes that must report on graph_ready "
                                "before the first tick (empty list: do not wait for any)",
                                read_only=True))
        self.wait_for_ready = [n for n in node.get_parameter("wait_for_ready").value if n]
        self.ready_nodes = set()
        node.create_subscription(String, "graph_ready", self._on_ready, LATCHED_READY_QOS)
        self._since = node.now_steady()
        self._connected_at = None
        self._timer = node.create_timer(0.02, self._try_start, clock=node.steady_clock)

    def expected_edges(self):
        """(topic, publishers needed, subscribers needed) of the graph around this plant."""
        edges = []
        for name in contract.PLANT_OUTPUTS:
            if name == "/clock" and "/clock" not in self.node.pub:
                continue
            edges.append((name, 1, len(contract.CONSUMERS.get(name, ())) + self.extra))
        for name in COMMAND_TOPICS:
            edges.append((name, 1, len(contract.CONSUMERS[name]) + self.extra))
        return edges

    def missing_edges(self):
        """What the lockstep start still waits for (empty when the graph is complete).

        Own outputs are checked on the writer side (matched readers), the other
        edges from the graph view, and the controllers named in ``wait_for_ready``
        must have reported on ``graph_ready`` (their writers matched their readers).
        """
        node = self.node
        ns = node.get_namespace().rstrip("/")
        missing = []
        for name, n_pub, n_sub in self.expected_edges():
            full = name if name.startswith("/") else f"{ns}/{name}"
            pubs = node.count_publishers(full)
            own = node.pub.get(name)
            if own is not None:
                subs = own.get_subscription_count()
            else:
                subs = node.count_subscribers(full)
            if pubs < n_pub or subs < n_sub:
                source = contract.TOPIC_BY_NAME[name].source
                users = ", ".join(contract.CONSUMERS.get(name, ())) or "-"
                missing.append(f"{full} (publishers {pubs}/{n_pub} from {source}, subscribers "
                               f"{subs}/{n_sub}: {users}{' + extra' if self.extra else ''})")
        waiting = [n for n in self.wait_for_ready if n not in self.ready_nodes]
        if waiting:
            missing.append("graph_ready from " + ", ".join(waiting) + " (a node of your own in "
                           "their place: remove it from the plant's wait_for_ready parameter)")
        return missing

    def foreign_publishers(self):
        """Lockstep needs exactly one producer per tick topic (the commands and this plant's
        own sensors): more means a second simulation, or a foreign node, shares this ROS
        domain and namespace."""
        ns = self.node.get_namespace().rstrip("/")
        out = []
        own = [name for name in contract.PLANT_OUTPUTS if not name.startswith("/")]
        for name in COMMAND_TOPICS + tuple(own):
            n = self.node.count_publishers(f"{ns}/{name}")
            if n > 1:
                out.append(f"{ns}/{name} has {n} publishers")
        return out

    def _on_ready(self, msg):
        self.ready_nodes.add(msg.data)

    def _refuse(self, message):
        self._timer.cancel()
        self.node.fail(message)

    def _try_start(self):
        now = self.node.now_steady()
        start_timeout = self.node.values["start_timeout"]   # may change at run time
        missing = self.missing_edges()
        if self.lockstep and not missing:
            foreign = self.foreign_publishers()
            if foreign:
                self._refuse("lockstep start: " + "; ".join(foreign) + " -- another simulation "
                             "runs in this ROS domain and namespace; use another ROS_DOMAIN_ID "
                             "or --namespace")
                return
        if missing:
            if now - self._since <= start_timeout:
                return
            if self.lockstep:
                self._refuse("lockstep start: the graph did not connect within "
                             f"{start_timeout:g} s; missing: " + "; ".join(missing))
                return
            # paced: run anyway; ticks without commands are fail-safe (switches open)
            self.node.get_logger().warning(
                f"paced start without a complete graph after {start_timeout:g} s; "
                "missing: " + "; ".join(missing))
        elif self._connected_at is None:
            self._connected_at = now
        delay = self.node.values["start_delay"]
        if self._connected_at is not None and now - self._connected_at < delay:
            return
        self._timer.cancel()
        self.begin(now)

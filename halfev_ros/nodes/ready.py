# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Activation of a controller: it goes active once its outputs reach their readers.

The graph view (``count_subscribers``) of one participant does not prove that
another participant's writer has matched a reader, and a reliable writer only
delivers to matched readers: in lockstep a first message published too early
is lost for that reader (e.g. a recorder). So a controller's ``activate``
transition waits, for at most ``activate_timeout`` seconds, until the
writer-side match count of each of its outputs (``get_subscription_count()``)
reaches the topic's consumers in the contract plus ``extra_subscribers`` (1
with a recorder), and fails naming the unmatched topic otherwise. The
launcher configures every node (all subscriptions exist), activates the
controllers and only then the plant, whose first tick is the first message of
the run: no first message is lost.

The wait needs no spinning: DDS matches endpoints on its own threads, so a
launcher may call the transitions of nodes that share one executor from its
own thread, and a node process may wait inside its ``change_state`` service.

An inactive (configured) controller still answers every lockstep input, with
its safe output (commutation: every switch off; current_pi: duty NaN, the
open bridge;
speed_pi, traction: current reference 0; driver: speed reference 0), so the
pairing of the ticks never breaks; activated again it starts bumpless from
that safe output (its integrators are reset, nothing wound up while inactive).
"""

import time

from halfev_ros import contract
from halfev_ros.config.params import Spec, timeout_spec
from halfev_ros.nodes.common import TransitionError, mode_spec
from halfev_ros.nodes.common import timeout_spec as input_timeout_spec
from halfev_ros.nodes.pinning import tick_io_schema

POLL = 0.005   # s between two looks at the match counts


def expected_readers(topic, extra):
    return len(contract.CONSUMERS.get(topic, ())) + extra


class OutputsMatched:
    """The activation check of a node whose ``publishers`` ({topic: publisher}) must reach
    their readers; ``extra``: readers expected beyond the graph's own consumers."""

    def __init__(self, node, publishers, extra=0):
        self.node = node
        self.publishers = publishers
        self.extra = extra

    def missing(self):
        """{topic: (matched readers, expected)} of the outputs still short of readers."""
        return {topic: (pub.get_subscription_count(), expected_readers(topic, self.extra))
                for topic, pub in self.publishers.items()
                if pub.get_subscription_count() < expected_readers(topic, self.extra)}

    def wait(self, timeout):
        """Return once nothing is missing; TransitionError after ``timeout`` [s]."""
        end = time.monotonic() + timeout
        missing = self.missing()
        while missing:
            if getattr(self.node, "finished", False):
                # SIGINT/SIGTERM (e.g. the launcher died): the process must end now, not
                # after the timeout with the launcher's lifecycle calls gone
                raise TransitionError("activation abandoned: the node was asked to stop")
            if time.monotonic() > end:
                ns = self.node.get_namespace().rstrip("/")
                raise TransitionError(
                    "outputs not matched to their readers within "
                    f"{timeout:g} s (activate_timeout): " + "; ".join(
                        f"{ns}/{topic} has {n}/{want} readers ("
                        f"{', '.join(contract.CONSUMERS.get(topic, ())) or '-'}"
                        f"{' + extra_subscribers' if self.extra else ''})"
                        for topic, (n, want) in missing.items()))
            time.sleep(POLL)
            missing = self.missing()


def ready_spec():
    return Spec(int, 0, "", "Readers expected on each output beyond the graph's own consumers "
                "(1 with a recorder); activation waits until they are matched",
                min=0, max=16, read_only=True)


def activate_timeout_spec():
    return timeout_spec(60.0, "Longest wait of the activate transition for the outputs to "
                        "match their readers (then it fails naming the topic)")


def lifecycle_schema():
    """The activation parameters every controller declares."""
    return {"extra_subscribers": ready_spec(), "activate_timeout": activate_timeout_spec()}


def controller_schema():
    """The node parameters of a lockstep controller beyond its config section: mode, input
    timeout, the activation parameters and the tick-input checks."""
    return {"mode": mode_spec(), "input_timeout": input_timeout_spec(), **lifecycle_schema(),
            **tick_io_schema()}

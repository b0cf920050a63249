# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Activation of a controller: it goes active once its outputs reach their readers.

A reliable writer only delivers to matched readers, so a controller's ``activate`` waits
(at most ``activate_timeout`` s) until the writer-side match count of each output reaches
the topic's readers under the run's parameters (:func:`halfev_ros.contract.readers`, roles
of the user's counted with the inputs they need) plus ``extra_subscribers``, and fails
naming the unmatched topic otherwise. The wait needs no spinning. An inactive controller
still answers every lockstep input with its safe output, so the ticks' pairing never breaks;
activated again it starts bumpless. Details: docs/nodes.md.
"""

import time
from collections.abc import Iterable, Mapping
from typing import Any

from rclpy.node import Node
from rclpy.publisher import Publisher

from halfev_ros import contract
from halfev_ros.config.params import Spec, timeout_spec
from halfev_ros.nodes import tap
from halfev_ros.nodes.base import TransitionError
from halfev_ros.nodes.parameters import mode_spec
from halfev_ros.nodes.parameters import timeout_spec as input_timeout_spec
from halfev_ros.nodes.pinning import tick_io_schema

POLL = 0.005   # s between two looks at the match counts


def readers_of(topic: str, settings: Mapping[str, Any] | None = None,
               external: Iterable[str] = ()) -> tuple[str, ...]:
    """The graph's readers (role names) of ``topic`` under ``settings`` ({feedback, overlap,
    traction}), the roles in ``external`` played by the user's nodes."""
    return contract.readers(topic, settings, tuple(external))


def expected_readers(topic: str, extra: int, settings: Mapping[str, Any] | None = None,
                     external: Iterable[str] = ()) -> int:
    """How many readers an output of ``topic`` waits for: the graph's and ``extra``."""
    return len(readers_of(topic, settings, external)) + extra


class OutputsMatched:
    """The activation check of a node whose ``publishers`` ({topic: publisher}) must reach
    their readers; ``extra``: readers expected beyond the graph's own; ``settings``: the
    run's input-selecting parameters the node knows (e.g. ``{"traction": True}``); the
    node's ``external_roles`` name the roles the user's nodes play."""

    def __init__(self, node: Node, publishers: Mapping[str, Publisher], extra: int = 0,
                 settings: Mapping[str, Any] | None = None) -> None:
        self.node = node
        self.publishers = publishers
        self.extra = extra
        self.settings = settings
        self.external = tuple(getattr(node, "external_roles", ()))
        self.expected = {topic: expected_readers(topic, extra, settings, self.external)
                         for topic in publishers}

    def readers(self, topic: str) -> tuple[str, ...]:
        """The roles reading ``topic`` in this run."""
        return readers_of(topic, self.settings, self.external)

    def missing(self) -> dict[str, tuple[int, int]]:
        """{topic: (matched readers, expected)} of the outputs still short of readers."""
        matched = {topic: pub.get_subscription_count() + tap.readers(pub.topic_name)
                   for topic, pub in self.publishers.items()}   # tap: a recorder in-process
        return {topic: (n, self.expected[topic]) for topic, n in matched.items()
                if n < self.expected[topic]}

    def _named(self, topic: str) -> list[str]:
        return [f"{r} (yours)" if r in self.external else r for r in self.readers(topic)]

    def wait(self, timeout: float) -> None:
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
                        f"{', '.join(self._named(topic)) or '-'}"
                        f"{' + extra_subscribers' if self.extra else ''})"
                        for topic, (n, want) in missing.items()))
            time.sleep(POLL)
            missing = self.missing()


def declare_external_roles(node: Node) -> tuple[str, ...]:
    """Declare a controller's ``external_roles`` (the roles played by nodes of the user's);
    returns them. Its activation waits for the readers those roles need."""
    from rcl_interfaces.msg import ParameterDescriptor

    from halfev_ros.config.params import ConfigError
    node.declare_parameter("external_roles", [""], ParameterDescriptor(
        name="external_roles", read_only=True, description=(
            "The roles played by nodes of the user's (halfev-launch --external): activation "
            "waits for the readers of the outputs that the roles need under the run's "
            "parameters (contract.readers), not for our nodes' readers")))
    roles = tuple(n for n in node.get_parameter("external_roles").value if n)
    unknown = [r for r in roles if r not in contract.ROLES]
    if unknown:
        raise ConfigError(f"node {node.get_fully_qualified_name()} parameters: external_roles: "
                          f"unknown role(s) {', '.join(unknown)} (roles: "
                          f"{', '.join(contract.ROLE_NAMES)})")
    return roles


def ready_spec() -> Spec:
    return Spec(int, 0, "", "Readers expected on each output beyond the graph's own consumers "
                "(1 with a recorder); activation waits until they are matched",
                min=0, max=16, read_only=True)


def activate_timeout_spec() -> Spec:
    return timeout_spec(60.0, "Longest wait of the activate transition for the outputs to "
                        "match their readers (then it fails naming the topic)")


def lifecycle_schema() -> dict[str, Spec]:
    """The activation parameters every controller declares."""
    return {"extra_subscribers": ready_spec(), "activate_timeout": activate_timeout_spec()}


def controller_schema() -> dict[str, Spec]:
    """The node parameters of a lockstep controller beyond its config section: mode, input
    timeout, the activation parameters and the tick-input checks."""
    return {"mode": mode_spec(), "input_timeout": input_timeout_spec(), **lifecycle_schema(),
            **tick_io_schema()}

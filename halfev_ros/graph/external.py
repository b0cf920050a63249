# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The user's nodes in a role's place (``halfev-launch --external ROLE``).

The launcher leaves the role's node out of the graph and waits, at most
``--external-timeout`` seconds, until a node of the user's appears in the
vehicle's namespace on the role's topics (:data:`halfev_ros.contract.ROLES`):
a publisher of each output and, from the same node, a subscription to every
input the role needs under the run's parameters. A plain rclpy node is used as
it is; a managed one (lifecycle services, state unconfigured) is configured
here and activated by the launcher's bring-up in the role's activation order.
A node that offers the role's topic with another message type, or on
best-effort QoS, is refused at once with one line naming the node, the topic
and what the role expects (exit status 1): lockstep needs reliable, KEEP_ALL
topics of the contract's types. rclpy is imported inside the methods.
"""

import sys
import time
from collections.abc import Callable, Iterable, Mapping
from typing import IO, Any

from halfev_ros import contract
from halfev_ros.errors import UserError
from halfev_ros.graph.lifecycle import BringUpError, LifecycleManager

POLL = 0.05          # s between two looks at the graph
DEFAULT_TIMEOUT = 60.0
QOS_TEXT = "reliable, KEEP_ALL"
# Our own nodes and helpers that are never a user's node in a role's place.
OWN_NODES = ("plant", "recorder", "replay") + contract.ROLE_NAMES


class ConformanceError(UserError):
    """A user's node breaks its role's contract: the run stops, exit status 1."""

    exit_code = 1


def settings_of(params: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The input-selecting settings of one vehicle's ``node_parameters``."""
    return {"feedback": params["speed_pi"]["feedback"],
            "overlap": bool(params["commutation"]["overlap"]),
            "traction": bool(params["plant"].get("traction", False))}


def external_of(params: Mapping[str, Mapping[str, Any]]) -> tuple[str, ...]:
    """The roles played by the user's nodes in one vehicle's ``node_parameters``."""
    return tuple(r for r in params["plant"].get("external_roles", ()) if r)


def full_name(ns: str, topic: str) -> str:
    return topic if topic.startswith("/") else f"{ns.rstrip('/')}/{topic}"


def _typed(names):
    return ", ".join(f"{t} ({contract.TOPIC_BY_NAME[t].type})" for t in names)


def expectation(role: str, settings: Mapping[str, Any]) -> str:
    """What a node in ``role``'s place must do, in words (one line)."""
    ins = contract.needed_inputs(role, settings, external=True)
    outs = contract.ROLES[role].outputs
    text = f"publish {_typed(outs)}"
    if ins:
        text = f"subscribe {_typed(ins)} and " + text
    return text + f", {QOS_TEXT}, one message per {contract.ROLES[role].loop}-loop tick"


class ExternalNodes:
    """Finds the user's node of every external role of ``vehicles`` ([(namespace,
    node_parameters)]) and configures the managed ones."""

    def __init__(self, vehicles: Iterable[tuple[str, Mapping[str, Mapping[str, Any]]]],
                 timeout: float = DEFAULT_TIMEOUT, out: IO[str] | None = None) -> None:
        self.timeout = timeout
        self.out = out if out is not None else sys.stdout
        self.wanted = [(ns, role, settings_of(params)) for ns, params in vehicles
                       for role in external_of(params)]
        self.found: dict[tuple[str, str], str] = {}   # (ns, role) -> fully qualified name
        self.managed: dict[str, str] = {}   # fqn -> role: the launcher activates these

    def __bool__(self) -> bool:
        return bool(self.wanted)

    def describe(self) -> str:
        return "; ".join(f"{role} in {ns}: a node that will {expectation(role, s)}"
                         for ns, role, s in self.wanted)

    def wait(self, check: Callable[[], None] | None = None) -> None:
        """Return once every external role has its node; ConformanceError for a node on
        the role's topics with the wrong type or QoS, or when none appears in time."""
        if not self.wanted:
            return
        print(f"halfev-launch: waiting up to {self.timeout:g} s for your node(s): "
              f"{self.describe()}", file=self.out, flush=True)
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions
        context = Context()
        rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("halfev_launch_external", context=context,
                                 start_parameter_services=False)
        try:
            end = time.monotonic() + self.timeout
            configured: set[str] = set()
            while True:
                missing = []
                for ns, role, settings in self.wanted:
                    if (ns, role) in self.found:
                        continue
                    fqn, why = self._look(node, ns, role, settings)
                    if fqn is not None:
                        self.found[(ns, role)] = fqn
                        if fqn in self.managed:
                            self.managed[fqn] = role
                        continue
                    missing.append(f"{role} in {ns}: {why}")
                    self._configure_managed(node, ns, role, configured)
                if not missing:
                    break
                if check is not None:
                    check()
                if time.monotonic() > end:
                    raise ConformanceError(
                        f"no node of yours took the role within {self.timeout:g} s "
                        f"(--external-timeout): " + "; ".join(missing))
                time.sleep(POLL)
            for (ns, role), fqn in self.found.items():
                print(f"halfev-launch: {role} in {ns}: your node {fqn}", file=self.out,
                      flush=True)
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=context)

    # ---- the graph view ------------------------------------------------------------------
    def _look(self, node, ns, role, settings):
        """(fqn, None) when the role's node is complete, else (None, what is missing)."""
        from rclpy.qos import ReliabilityPolicy
        outputs = contract.ROLES[role].outputs
        owners = None
        for topic in outputs:
            full = full_name(ns, topic)
            names = set()
            for ep in node.get_publishers_info_by_topic(full):
                who = _fqn(ep)
                if "_NODE_NAME_UNKNOWN_" in who:
                    continue
                want = contract.TOPIC_BY_NAME[topic].type
                if ep.topic_type != want:
                    raise ConformanceError(
                        f"{who} publishes {full} as {ep.topic_type} (refused before tick 0); the "
                        f"{role} role expects {want}, {QOS_TEXT}")
                if ep.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
                    raise ConformanceError(
                        f"{who} publishes {full} best-effort (refused before tick 0); the {role} "
                        f"role expects {want}, {QOS_TEXT} (lockstep loses no message)")
                names.add(who)
            if not names:
                return None, f"no publisher of {full} yet ({expectation(role, settings)})"
            owners = names if owners is None else owners & names
        assert owners is not None   # every role has an output
        if len(owners) != 1:
            return None, f"more than one node publishes {', '.join(outputs)}: {sorted(owners)}"
        fqn = next(iter(owners))
        for topic in contract.needed_inputs(role, settings, external=True):
            full = full_name(ns, topic)
            mine = [ep for ep in node.get_subscriptions_info_by_topic(full) if _fqn(ep) == fqn]
            want = contract.TOPIC_BY_NAME[topic].type
            if not mine:
                return None, f"{fqn} does not subscribe {full} ({want}) yet"
            for ep in mine:
                if ep.topic_type != want:
                    raise ConformanceError(
                        f"{fqn} subscribes {full} as {ep.topic_type} (refused before tick 0); the "
                        f"{role} role expects {want}, {QOS_TEXT}")
                if ep.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
                    raise ConformanceError(
                        f"{fqn} subscribes {full} best-effort (refused before tick 0); the {role} "
                        f"role expects {want}, {QOS_TEXT} (lockstep loses no message)")
        return fqn, None

    def _configure_managed(self, node, ns, role, configured):
        """A managed node of the user's in ``ns`` still unconfigured: configure it, so its
        topics appear (the launcher activates it later)."""
        candidates = []
        for name, node_ns in node.get_node_names_and_namespaces():
            fqn = f"{node_ns.rstrip('/')}/{name}"
            if (node_ns.rstrip("/") or "/") != (ns.rstrip("/") or "/") or fqn in configured:
                continue
            if name in OWN_NODES and name != role or name.startswith("halfev_launch"):
                continue
            services = dict(node.get_service_names_and_types_by_node(name, node_ns))
            if f"{fqn}/change_state" in services:
                candidates.append(fqn)
        for fqn in candidates:
            configured.add(fqn)
            manager = LifecycleManager([fqn])
            try:
                manager.wait_for_services(timeout=10.0)
                state = manager._state_label(fqn)
                if state == "unconfigured":   # else it brings itself up (autostart)
                    print(f"halfev-launch: configuring your managed node {fqn}", file=self.out,
                          flush=True)
                    manager.transition(fqn, "configure", 60.0)
                    self.managed[fqn] = role
            except BringUpError as exc:
                raise ConformanceError(f"your node {fqn}: {exc}") from None
            finally:
                manager.close()


def _fqn(ep):
    return f"{ep.node_namespace.rstrip('/')}/{ep.node_name}"

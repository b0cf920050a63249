# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Bring-up of a graph of managed nodes, the way ros2_control's controller manager does it.

Order: configure every node of every vehicle (all publishers and subscriptions
then exist), activate the controllers downstream first (each activation waits
until its outputs are matched to their readers, recorder included:
:mod:`halfev_ros.nodes.ready`), then the plants, whose first tick starts the
run. In one process the launcher calls the transitions directly
(:func:`bring_up_in_process`); with one process per node it calls each node's
standard lifecycle services ``change_state`` / ``get_state``
(:class:`LifecycleManager`). rclpy is imported inside the functions.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from halfev_ros.errors import UserError

if TYPE_CHECKING:   # rclpy is imported where a graph starts
    from rclpy.client import Client
    from rclpy.lifecycle import LifecycleNode

# Controllers first, the consumer of each output before its producer; the plant last.
ACTIVATION_ORDER = ("commutation", "current_pi", "traction", "speed_pi", "driver", "plant")
# Longest wait [s] for a node process's lifecycle services to appear (it compiles first).
SERVICE_TIMEOUT = 120.0
# Longest wait [s] for one transition's answer beyond the node's own activate_timeout.
TRANSITION_MARGIN = 30.0
POLL = 0.05   # s
# Longest wait [s] for a user's managed node to answer its activate transition.
ACTIVATE_LIMIT = 90.0
# A transition's answer can be lost (Fast DDS drops a service response when the client's
# reader is not matched in time: "failed to send response (timeout)"), so while it waits the
# manager asks for the node's state this often [s] and takes the goal state as the answer.
STATE_LOOK = 5.0
GOAL_STATE = {"configure": "inactive", "activate": "active", "deactivate": "inactive",
              "cleanup": "unconfigured", "shutdown": "finalized"}
# How long a node name seen twice may take to clear [s] before the bring-up is refused (a
# killed process's node stays in the graph until its DDS lease runs out).
TWIN_GRACE = 10.0


class BringUpError(UserError):
    """A node refused a lifecycle transition: configure (bad parameters, exit status 2) or
    activate (outputs without their readers, exit status 1)."""

    def __init__(self, message: str, transition: str) -> None:
        super().__init__(message)
        self.transition = transition
        self.exit_code = 2 if transition == "configure" else 1


def node_name(fqn: str) -> str:
    return fqn.rsplit("/", 1)[-1]


def activation_order(names: Iterable[str], roles: Mapping[str, str] | None = None) -> list[str]:
    """``names`` (fully qualified) sorted for activation: ACTIVATION_ORDER, then the rest;
    ``roles`` ({fqn: role}) ranks a user's node (another name) as the role it plays."""
    rank = {n: i for i, n in enumerate(ACTIVATION_ORDER)}
    roles = roles or {}
    return sorted(names, key=lambda fqn: rank.get(roles.get(fqn, node_name(fqn)), -1))


def bring_up_in_process(nodes: Iterable[Any], external: Mapping[str, str] | None = None,
                        user: Mapping[str, tuple[LifecycleNode, str]] | None = None) -> None:
    """Configure every node, then activate them in :func:`activation_order`; the nodes share
    one executor that is not spinning (the waits need none). ``external``: {fqn: role} of
    the user's managed nodes (configured already), activated through their lifecycle
    services in their role's place of the order. ``user``: {fqn: (node, role)} of the
    user's managed nodes in this process (rclpy LifecycleNode objects, unconfigured),
    configured first and activated in their role's place through their transitions.
    Raises BringUpError."""
    by_name = {n.get_fully_qualified_name(): n for n in nodes}
    external = dict(external or {})
    user = dict(user or {})
    roles = {**external, **{f: role for f, (_, role) in user.items()}}
    steps = [("configure", _user_trigger(f, node, role, "configure"), f)
             for f, (node, role) in user.items()]
    steps += [("configure", by_name[f].trigger_configure, f) for f in by_name]
    steps += [("activate", by_name[f].trigger_activate if f in by_name else
               _user_trigger(f, *user[f], "activate") if f in user else None, f)
              for f in activation_order(list(by_name) + list(external) + list(user), roles)]
    from halfev_ros.nodes.base import SUCCESS
    manager = LifecycleManager(list(external)) if external else None
    try:
        _run_steps(steps, by_name, manager, SUCCESS)
    finally:
        if manager is not None:
            manager.close()


# The transitions that take a user's managed node down at the end of a run, in order.
TAKE_DOWN = ("deactivate", "cleanup", "shutdown")


def _user_trigger(fqn, node, role, transition):
    """The step of ``transition`` of the user's managed ``node`` (in ``role``): it raises
    BringUpError (exit status 1) naming the node and the transition when the node's
    callback returns FAILURE or ERROR (or raises)."""
    def step():
        from rclpy.lifecycle import TransitionCallbackReturn
        try:
            code = getattr(node, f"trigger_{transition}")()
        except Exception as exc:  # noqa: BLE001 - the user's callback: reported, one line
            raise _user_failed(fqn, role, transition,
                               f"raised {type(exc).__name__}: {exc}") from None
        if code != TransitionCallbackReturn.SUCCESS:
            raise _user_failed(fqn, role, transition,
                               f"its on_{transition} returned {code.name}")
        return _USER_OK
    return step


_USER_OK = object()


def _user_failed(fqn, role, transition, why):
    error = BringUpError(f"your managed node {fqn} ({role} role): {transition} failed: {why}",
                         transition)
    error.exit_code = 1   # the user's node, not our input
    return error


def take_down_user(user: Mapping[str, tuple[LifecycleNode, str]]) -> list[str]:
    """Deactivate, clean up and shut down the user's managed nodes ``user`` ({fqn: (node,
    role)}) in this process, as far as each goes; returns one line per failed transition
    (the node and the transition named)."""
    from rclpy.lifecycle import TransitionCallbackReturn
    lines = []
    for fqn, (node, role) in user.items():
        for transition in TAKE_DOWN:
            state = node._state_machine.current_state[1]
            if transition == "deactivate" and state != "active" or \
                    transition == "cleanup" and state != "inactive" or \
                    state in ("finalized",):
                continue
            try:
                code = getattr(node, f"trigger_{transition}")()
            except Exception as exc:  # noqa: BLE001 - the user's callback
                code, why = None, f"raised {type(exc).__name__}: {exc}"
            else:
                why = f"its on_{transition} returned {code.name}"
            if code != TransitionCallbackReturn.SUCCESS:
                lines.append(str(_user_failed(fqn, role, transition, why)))
                break
    return lines


def _run_steps(steps, by_name, manager, SUCCESS):
    for transition, trigger, fqn in steps:
        if trigger is None:   # the user's managed node, through its services
            manager.wait_for_services()
            manager.transition(fqn, transition, ACTIVATE_LIMIT)
            continue
        if fqn not in by_name:   # the user's managed node in this process: it raises
            trigger()
            continue
        node = by_name[fqn]
        node.log_transition_errors = False   # the launcher reports it, once
        try:
            ok = trigger() == SUCCESS
        finally:
            node.log_transition_errors = True
        if not ok:
            raise BringUpError(f"node {fqn}: {transition} failed: "
                               f"{node.transition_error or 'see its log'}", transition)


class LifecycleManager:
    """Lifecycle service clients of node processes ``fqns`` (fully qualified names), on a
    context and executor of their own in the launcher's process."""

    def __init__(self, fqns: Sequence[str]) -> None:
        import rclpy
        from lifecycle_msgs.srv import ChangeState, GetState
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor
        from rclpy.signals import SignalHandlerOptions
        self.context = Context()
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("halfev_launch_lifecycle", context=self.context,
                                      start_parameter_services=False)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.change: dict[str, Client] = {
            f: self.node.create_client(ChangeState, f"{f}/change_state") for f in fqns}
        self.get: dict[str, Client] = {
            f: self.node.create_client(GetState, f"{f}/get_state") for f in fqns}

    def wait_for_services(self, timeout: float = SERVICE_TIMEOUT,
                          check: Callable[[], None] | None = None) -> None:
        """Wait until every node offers its lifecycle services; ``check()`` is called while
        waiting (it may raise, e.g. when a node process died). Raises BringUpError."""
        end = time.monotonic() + timeout
        twins_until = None
        while True:
            missing = [f for f in self.change
                       if not (self.change[f].service_is_ready()
                               and self.get[f].service_is_ready())]
            if not missing:
                twins = self._twins()
                if not twins:
                    return
                # a process killed a moment ago stays in the graph until its lease ends
                twins_until = twins_until or time.monotonic() + TWIN_GRACE
                if time.monotonic() > twins_until:
                    self._refuse_twins(twins)
            if check is not None:
                check()
            if time.monotonic() > end:
                if not missing:   # ready, but the name stayed taken twice all the wait
                    self._refuse_twins(twins)
                raise BringUpError("lifecycle services (change_state, get_state) of "
                                   f"{', '.join(missing)} did not appear within {timeout:g} s",
                                   "configure")
            self._spin(POLL)

    def _twins(self):
        """The managed nodes whose name the graph holds more than once."""
        seen: dict[str, int] = {}
        for name, ns in self.node.get_node_names_and_namespaces():
            fqn = f"{ns.rstrip('/')}/{name}"
            seen[fqn] = seen.get(fqn, 0) + 1
        return sorted(f for f in self.change if seen.get(f, 0) > 1)

    @staticmethod
    def _refuse_twins(twins):
        """A node name taken twice (another graph in this ROS domain and namespace) would let
        the services reach the other one: refused."""
        import os
        raise BringUpError(f"node(s) {', '.join(twins)} run twice in ROS domain "
                           f"{os.environ.get('ROS_DOMAIN_ID', '0')}: another simulation "
                           "runs in this ROS domain and namespace; use another ROS_DOMAIN_ID "
                           "or --namespace", "start")

    def _spin(self, seconds):
        from rclpy.task import Future
        self.executor.spin_until_future_complete(Future(), timeout_sec=seconds)

    def _call(self, client, request, timeout, check, what):
        future = client.call_async(request)
        end = time.monotonic() + timeout
        while not future.done():
            if check is not None:
                check()
            if time.monotonic() > end:
                raise BringUpError(f"{what}: no answer within {timeout:g} s", what.split()[-1])
            self.executor.spin_until_future_complete(future, timeout_sec=POLL)
        return future.result()

    def _state_label(self, fqn):
        """The node's current state label, or None when no answer comes within STATE_LOOK
        (the node may be busy inside the transition)."""
        from lifecycle_msgs.srv import GetState
        future = self.get[fqn].call_async(GetState.Request())
        end = time.monotonic() + STATE_LOOK
        while not future.done() and time.monotonic() < end:
            self.executor.spin_until_future_complete(future, timeout_sec=POLL)
        result = future.result() if future.done() else None
        return result.current_state.label if result is not None else None

    def _changed(self, fqn, label, timeout, check, what):
        """True when the transition ``label`` of ``fqn`` succeeded: its answer says so, or,
        the answer being late, the node's state is the transition's goal."""
        from lifecycle_msgs.srv import ChangeState
        request = ChangeState.Request()
        request.transition.label = label
        future = self.change[fqn].call_async(request)
        end = time.monotonic() + timeout
        look = time.monotonic() + STATE_LOOK
        while not future.done():
            if check is not None:
                check()
            now = time.monotonic()
            if now > end:
                raise BringUpError(f"{what}: no answer within {timeout:g} s", label)
            if now > look:
                if self._state_label(fqn) == GOAL_STATE.get(label):
                    return True
                look = time.monotonic() + STATE_LOOK
            self.executor.spin_until_future_complete(future, timeout_sec=POLL)
        response = future.result()
        return response is not None and response.success

    def transition(self, fqn: str, label: str, timeout: float,
                   check: Callable[[], None] | None = None) -> None:
        """Run the transition ``label`` (``configure``, ``activate``, ...) of ``fqn``;
        raises BringUpError naming the node and the transition when it fails."""
        from lifecycle_msgs.srv import GetState
        what = f"node {fqn}: {label}"
        if not self._changed(fqn, label, timeout, check, what):
            state = self._call(self.get[fqn], GetState.Request(), timeout, check, what)
            where = f" (it stays {state.current_state.label})" if state is not None else ""
            raise BringUpError(f"{what} failed{where}; the node's log says why", label)

    def bring_up(self, fqns: Sequence[str], activate_timeout: float,
                 check: Callable[[], None] | None = None,
                 external: Mapping[str, str] | None = None) -> None:
        """configure every node of ``fqns``, then activate them in :func:`activation_order`;
        ``external`` ({fqn: role}): the user's managed nodes (configured), activated in
        their role's place."""
        limit = activate_timeout + TRANSITION_MARGIN
        external = external or {}
        for fqn in fqns:
            self.transition(fqn, "configure", limit, check)
        for fqn in activation_order(list(fqns) + list(external), external):
            self.transition(fqn, "activate", limit, check)

    def close(self) -> None:
        import rclpy
        self.executor.remove_node(self.node)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m halfev_ros.graph.lifecycle NODE STEP...``: drive a node's lifecycle from
    a shell without the ros2 command line (as ``ros2 lifecycle set/get`` do). A STEP is a
    transition label (configure, activate, deactivate, cleanup, shutdown) or ``get``."""
    import argparse
    import sys

    from halfev_ros.rosenv import apply_safe_defaults
    ap = argparse.ArgumentParser(prog="python -m halfev_ros.graph.lifecycle",
                                 description=(main.__doc__ or "").split("\n\n")[0])
    ap.add_argument("node", help="fully qualified node name, e.g. /car1/current_pi")
    ap.add_argument("steps", nargs="+", metavar="STEP",
                    help="configure | activate | deactivate | cleanup | shutdown | get")
    ap.add_argument("--timeout", type=float, default=60.0,
                    help="longest wait for the services and each answer [s] (default 60)")
    args = ap.parse_args(argv)
    apply_safe_defaults()
    fqn = "/" + args.node.strip("/")
    manager = LifecycleManager([fqn])
    try:
        manager.wait_for_services(timeout=args.timeout)
        for step in args.steps:
            if step == "get":
                from lifecycle_msgs.srv import GetState
                state = manager._call(manager.get[fqn], GetState.Request(), args.timeout,
                                      None, f"node {fqn}: get")
                print(f"{fqn}: {state.current_state.label}")
            else:
                manager.transition(fqn, step, args.timeout + TRANSITION_MARGIN)
                print(f"{fqn}: {step}: done")
    except BringUpError as exc:
        print(f"{ap.prog}: {exc}", file=sys.stderr)
        return exc.exit_code
    finally:
        manager.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``halfev-ctl``: a running graph's parameters and lifecycle states from the shell.

    halfev-ctl param list|get|set|dump NODE ...
    halfev-ctl lifecycle get [NODE] | set NODE TRANSITION | list NODE | up NODE ...

The verbs, arguments and output lines are those of ``ros2 param`` and ``ros2
lifecycle`` over the nodes' standard services; only the venv's rclpy is needed.
``param set`` reads VALUE as YAML, in the parameter's declared type. Exit status: 0
done; 2 a node, parameter, value or transition refused (one line naming it); 1 no
answer within ``--timeout`` or a transition failed in the node. Every verb and
conversion: docs/tools.md ("halfev-ctl").
"""

import argparse
import difflib
import sys
from collections.abc import Callable, Iterable, Sequence
from typing import Any, TextIO

from halfev_ros.errors import UserError
from halfev_ros.procexit import collect_once_at_exit
from halfev_ros.rosenv import apply_safe_defaults
from halfev_ros.tools.runargs import ToolParser

PROG = "halfev-ctl"
DEFAULT_TIMEOUT = 10.0   # s: discovery of the node and each service answer


class NoAnswer(UserError):
    """A node in the graph did not answer a service call in time."""
    exit_code = 1


class TransitionFailed(UserError):
    """The node ran the transition and reported failure."""
    exit_code = 1


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line of ``halfev-ctl`` (see ``--help``)."""
    ap = ToolParser(prog=PROG, description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT,
                    help=f"longest wait for the node and each answer [s] (default "
                         f"{DEFAULT_TIMEOUT:g})")
    groups = ap.add_subparsers(dest="group", required=True, metavar="{param,lifecycle}")
    param = groups.add_parser("param", help="list, get, set, dump a node's parameters")
    verbs = param.add_subparsers(dest="verb", required=True, metavar="{list,get,set,dump}")
    v = verbs.add_parser("list", help="the node's parameter names")
    v.add_argument("node")
    v.add_argument("--param-type", action="store_true", help="print each parameter's type")
    v = verbs.add_parser("get", help="one parameter's value")
    v.add_argument("node")
    v.add_argument("name")
    v.add_argument("--hide-type", action="store_true", help="print the value only")
    v = verbs.add_parser("set", help="set one parameter (VALUE in YAML)")
    v.add_argument("node")
    v.add_argument("name")
    v.add_argument("value")
    v = verbs.add_parser("dump", help="every parameter as a params file (YAML) on stdout")
    v.add_argument("node")
    life = groups.add_parser("lifecycle", help="get, set, list a node's lifecycle state")
    verbs = life.add_subparsers(dest="verb", required=True, metavar="{get,set,list,up}")
    v = verbs.add_parser("get", help="current state (of every managed node without NODE)")
    v.add_argument("node", nargs="?")
    v = verbs.add_parser("set", help="run a transition (label or id)")
    v.add_argument("node")
    v.add_argument("transition")
    v = verbs.add_parser("list", help="transitions available from the current state")
    v.add_argument("node")
    v.add_argument("--all", action="store_true", help="every transition of the state machine")
    v = verbs.add_parser("up", help="configure every NODE, then activate them in halfev-launch's "
                         "order (the plant last)")
    v.add_argument("nodes", nargs="+", metavar="NODE")
    for sub in (param, life):
        # a subcommand's mistake prints as the top parser's one line
        sub.error = ap.error  # type: ignore[method-assign]
    args = ap.parse_args(argv)
    if not (args.timeout > 0):
        ap.error(f"--timeout must be a positive number of s, got {args.timeout:g}")
    return args


def absolute(name: str) -> str:
    """``/name`` of a node name given with or without its leading slash."""
    return "/" + name.strip("/")


# ---- values -----------------------------------------------------------------------------
TYPE_NAMES = {1: "boolean", 2: "integer", 3: "double", 4: "string", 5: "byte array",
              6: "boolean array", 7: "integer array", 8: "double array", 9: "string array",
              0: "not set"}
# ``ros2 param get``'s label of each type
GET_LABELS = {1: "Boolean value is:", 2: "Integer value is:", 3: "Double value is:",
              4: "String value is:", 5: "Byte values are:", 6: "Boolean values are:",
              7: "Integer values are:", 8: "Double values are:", 9: "String values are:"}


def python_value(msg: Any) -> object:
    """The Python value of a ``rcl_interfaces/ParameterValue`` (lists for arrays)."""
    from rclpy.parameter import parameter_value_to_python
    value: Any = parameter_value_to_python(msg)
    if hasattr(value, "tolist"):
        value = value.tolist()
    elif isinstance(value, (tuple, bytes)) or type(value).__name__ == "array":
        value = list(value)
    return value


def _is_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def typed_value(text: str, type_id: int, name: str) -> Any:
    """``rcl_interfaces/ParameterValue`` of the command-line ``text`` for a parameter of the
    declared type ``type_id`` (0: none declared, the YAML type is taken)."""
    import yaml
    from rcl_interfaces.msg import ParameterValue
    try:
        value = yaml.safe_load(text) if text.strip() else ""
    except yaml.YAMLError:
        value = text
    if type_id == 4:
        value = text   # a string parameter takes the text as typed ("1.0" stays text)
    elif type_id == 3 and _is_int(value):
        value = float(value)
    elif type_id == 8 and isinstance(value, list) and all(_is_int(v) or isinstance(v, float)
                                                         for v in value):
        value = [float(v) for v in value]
    msg = ParameterValue()
    checks: dict[int, tuple[Callable[[Any], bool], str]] = {
        1: (lambda v: isinstance(v, bool), "bool_value"),
        2: (_is_int, "integer_value"),
        3: (lambda v: isinstance(v, float), "double_value"),
        4: (lambda v: isinstance(v, str), "string_value"),
        6: (lambda v: isinstance(v, list) and all(isinstance(x, bool) for x in v),
            "bool_array_value"),
        7: (lambda v: isinstance(v, list) and all(_is_int(x) for x in v), "integer_array_value"),
        8: (lambda v: isinstance(v, list) and all(isinstance(x, float) for x in v),
            "double_array_value"),
        9: (lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v),
            "string_array_value"),
    }
    if type_id == 0:   # nothing declared: the YAML value's own type
        type_id = next((t for t, (ok, _) in checks.items() if ok(value)), 4)
        if type_id == 4:
            value = text
    if type_id not in checks:
        raise UserError(f"parameter {name!r} is a {TYPE_NAMES.get(type_id, type_id)}: "
                        "not settable from the command line")
    ok, field = checks[type_id]
    if not ok(value):
        raise UserError(f"parameter {name!r} is a {TYPE_NAMES[type_id]}: {text!r} is not one")
    msg.type = type_id
    setattr(msg, field, value)
    return msg


def nested(names_values: Iterable[tuple[str, object]]) -> dict[str, Any]:
    """``{a: {b: v}}`` of dotted names ``a.b`` (the shape of a params file)."""
    out: dict[str, Any] = {}
    for name, value in names_values:
        parts = name.split(".")
        d = out
        for part in parts[:-1]:
            d = d.setdefault(part, {})
        d[parts[-1]] = value
    return out


# ---- ROS ----------------------------------------------------------------------------------
class Graph:
    """One small rclpy node of this command: the graph's names and the service calls."""

    def __init__(self, timeout: float) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        self.timeout = timeout
        self.context = Context()
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("halfev_ctl", context=self.context,
                                      start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        import rclpy
        self.executor.shutdown(timeout_sec=0.5)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def spin(self, seconds: float) -> None:
        """Let discovery and callbacks run for ``seconds``."""
        from rclpy.task import Future
        self.executor.spin_until_future_complete(Future(), timeout_sec=seconds)

    def nodes(self) -> list[str]:
        """Full names of the nodes in the graph, sorted."""
        return sorted(f"{ns.rstrip('/')}/{name}"
                      for name, ns in self.node.get_node_names_and_namespaces())

    def find(self, fqn: str, service: str | None = None) -> None:
        """Wait (up to the timeout) until ``fqn`` is in the graph (with ``service``, one of
        its services); else UserError naming the nodes there are."""
        import time
        end = time.monotonic() + self.timeout
        while True:
            names = self.nodes()
            if fqn in names and (service is None or self.has_service(fqn, service)):
                return
            if time.monotonic() > end:
                break
            self.spin(0.1)
        if fqn in names:   # a node, but not a managed one (or not a parameter server)
            kind = "parameter" if "parameter" in (service or "") else "managed (lifecycle)"
            raise UserError(f"node {fqn} has no {service} service (not a {kind} node?)")
        close = difflib.get_close_matches(fqn, names, n=1)
        hint = (f"did you mean {close[0]}?" if close else
                "nodes in the graph: " + (", ".join(names) if names else "none"))
        raise UserError(f"node {fqn} not found in ROS domain {_domain()} ({hint})")

    def has_service(self, fqn: str, service: str) -> bool:
        """Whether node ``fqn`` offers ``fqn/service`` (False once it left the graph)."""
        ns, name = fqn.rsplit("/", 1)
        try:
            services = self.node.get_service_names_and_types_by_node(name, ns or "/")
        except Exception:  # noqa: BLE001 - the node left the graph meanwhile
            return False
        return any(s == f"{fqn}/{service}" for s, _ in services)

    def call(self, srv_type: Any, fqn: str, service: str, request: Any) -> Any:
        """The answer of the service ``fqn/service``; NoAnswer after the timeout."""
        import time
        client: Any = self.node.create_client(srv_type, f"{fqn}/{service}")
        try:
            end = time.monotonic() + self.timeout
            while not client.service_is_ready():
                if time.monotonic() > end:
                    raise NoAnswer(f"node {fqn}: its {service} service is not reachable "
                                   f"within {self.timeout:g} s")
                self.spin(0.05)
            future = client.call_async(request)
            self.executor.spin_until_future_complete(future, timeout_sec=max(
                end - time.monotonic(), self.timeout))
            if not future.done() or future.result() is None:
                raise NoAnswer(f"node {fqn}: no answer from {service} within "
                               f"{self.timeout:g} s")
            return future.result()
        finally:
            self.node.destroy_client(client)


def _domain() -> str:
    import os
    return os.environ.get("ROS_DOMAIN_ID", "0")


# ---- param verbs --------------------------------------------------------------------------
def _names(graph: Graph, fqn: str) -> list[str]:
    from rcl_interfaces.srv import ListParameters
    return sorted(graph.call(ListParameters, fqn, "list_parameters",
                             ListParameters.Request()).result.names)


def _describe(graph: Graph, fqn: str, names: Iterable[str]) -> Any:
    from rcl_interfaces.srv import DescribeParameters
    return graph.call(DescribeParameters, fqn, "describe_parameters",
                      DescribeParameters.Request(names=list(names))).descriptors


def _known(graph: Graph, fqn: str, name: str) -> None:
    """Refuse a parameter ``name`` the node does not have (one line, a close name)."""
    names = _names(graph, fqn)
    if name not in names:
        close = difflib.get_close_matches(name, names, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise UserError(f"node {fqn} has no parameter {name!r}{hint}")


def param_list(graph: Graph, fqn: str, args: argparse.Namespace, out: TextIO) -> int:
    """``param list NODE [--param-type]``."""
    names = _names(graph, fqn)
    types: dict[str, str] = {}
    if args.param_type and names:
        types = {d.name: TYPE_NAMES.get(d.type, str(d.type)) for d in _describe(graph, fqn, names)}
    for name in names:
        out.write(f"  {name} (type: {types[name]})\n" if args.param_type else f"  {name}\n")
    return 0


def _values(graph: Graph, fqn: str, names: Iterable[str]) -> Any:
    from rcl_interfaces.srv import GetParameters
    return graph.call(GetParameters, fqn, "get_parameters",
                      GetParameters.Request(names=list(names))).values


def param_get(graph: Graph, fqn: str, args: argparse.Namespace, out: TextIO) -> int:
    """``param get NODE NAME [--hide-type]``."""
    _known(graph, fqn, args.name)
    (msg,) = _values(graph, fqn, [args.name])
    if msg.type == 0:
        out.write("Parameter not set.\n")
        return 0
    value = python_value(msg)
    out.write(f"{value}\n" if args.hide_type else f"{GET_LABELS[msg.type]} {value}\n")
    return 0


def param_set(graph: Graph, fqn: str, args: argparse.Namespace, out: TextIO) -> int:
    """``param set NODE NAME VALUE`` (VALUE in YAML, taken as the declared type)."""
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters
    _known(graph, fqn, args.name)
    (descriptor,) = _describe(graph, fqn, [args.name])
    value = typed_value(args.value, descriptor.type, args.name)
    (result,) = graph.call(SetParameters, fqn, "set_parameters", SetParameters.Request(
        parameters=[Parameter(name=args.name, value=value)])).results
    if not result.successful:
        raise UserError("Setting parameter failed" + (f": {result.reason}" if result.reason
                                                      else ""))
    out.write("Set parameter successful" + (f": {result.reason}" if result.reason else "")
              + "\n")
    return 0


def param_dump(graph: Graph, fqn: str, args: argparse.Namespace, out: TextIO) -> int:
    """``param dump NODE``: every parameter as a params file."""
    import yaml
    names = _names(graph, fqn)
    values = [python_value(v) for v in _values(graph, fqn, names)] if names else []
    data = {fqn: {"ros__parameters": nested(zip(names, values, strict=False))}}
    out.write(yaml.dump(data, default_flow_style=False) + "\n")
    return 0


# ---- lifecycle verbs ----------------------------------------------------------------------
def _state(graph: Graph, fqn: str) -> Any:
    from lifecycle_msgs.srv import GetState
    return graph.call(GetState, fqn, "get_state", GetState.Request()).current_state


def _available(graph: Graph, fqn: str, all_of_them: bool = False) -> Any:
    from lifecycle_msgs.srv import GetAvailableTransitions  # the type of both services
    service = "get_transition_graph" if all_of_them else "get_available_transitions"
    return graph.call(GetAvailableTransitions, fqn, service,
                      GetAvailableTransitions.Request()).available_transitions


# Discovery of every managed node (no NODE given): the list must hold still this long [s],
# and an empty graph is taken as empty after EMPTY_WAIT [s] (both within --timeout).
SETTLE = 1.5
EMPTY_WAIT = 6.0


def _managed_nodes(graph: Graph) -> list[str]:
    """The managed nodes (with a ``get_state`` service) once discovery has settled: the
    list unchanged for SETTLE, or still empty after EMPTY_WAIT (a fresh process sees the
    graph bit by bit, slower on a loaded machine)."""
    import time
    start = time.monotonic()
    seen: list[str] | None = None
    since = start
    while True:
        graph.spin(0.1)
        managed = [n for n in graph.nodes() if graph.has_service(n, "get_state")]
        now = time.monotonic()
        if managed != seen:
            seen, since = managed, now
        if now - start >= graph.timeout or (
                managed and now - since >= SETTLE) or (
                not managed and now - start >= min(EMPTY_WAIT, graph.timeout)):
            return managed


def lifecycle_get(graph: Graph, fqn: str | None, args: argparse.Namespace, out: TextIO) -> int:
    """``lifecycle get [NODE]`` (every managed node without NODE)."""
    if fqn is not None:
        state = _state(graph, fqn)
        out.write(f"{state.label} [{state.id}]\n")
        return 0
    for name in _managed_nodes(graph):
        state = _state(graph, name)
        out.write(f"{name}: {state.label} [{state.id}]\n")
    return 0


def lifecycle_set(graph: Graph, fqn: str, args: argparse.Namespace, out: TextIO) -> int:
    """``lifecycle set NODE TRANSITION`` (a label or an id)."""
    from lifecycle_msgs.srv import ChangeState
    available = [t.transition for t in _available(graph, fqn)]
    chosen = next((t for t in available if t.label == args.transition), None) or next(
        (t for t in available if str(t.id) == args.transition), None)
    if chosen is None:
        state = _state(graph, fqn)
        raise UserError(f"node {fqn}: unknown transition {args.transition!r} from state "
                        f"{state.label}; available: "
                        + ", ".join(f"{t.label} [{t.id}]" for t in available))
    answer = graph.call(ChangeState, fqn, "change_state",
                        ChangeState.Request(transition=chosen))
    if not answer.success:
        state = _state(graph, fqn)
        raise TransitionFailed(f"Transitioning failed: node {fqn} stays {state.label} (its "
                               "log says why)")
    out.write("Transitioning successful\n")
    return 0


def lifecycle_list(graph: Graph, fqn: str, args: argparse.Namespace, out: TextIO) -> int:
    """``lifecycle list NODE [--all]``."""
    for t in _available(graph, fqn, args.all):
        out.write(f"- {t.transition.label} [{t.transition.id}]\n\tStart: {t.start_state.label}"
                  f"\n\tGoal: {t.goal_state.label}\n")
    return 0


# Longest wait [s] of ``lifecycle up`` for one activation (its outputs matched to readers).
UP_ACTIVATE_TIMEOUT = 60.0


def lifecycle_up(fqns: Sequence[str], out: TextIO) -> int:
    """Configure every node of ``fqns``, then activate them in halfev-launch's order."""
    from halfev_ros.graph.lifecycle import LifecycleManager, activation_order
    manager = LifecycleManager(fqns)
    try:
        manager.wait_for_services()
        manager.bring_up(fqns, UP_ACTIVATE_TIMEOUT)
    finally:
        manager.close()
    out.write("Transitioning successful: configured " + ", ".join(fqns) + "; activated "
              + ", ".join(activation_order(list(fqns))) + "\n")
    return 0


Verb = Callable[[Graph, str, argparse.Namespace, TextIO], int]
VERBS: dict[tuple[str, str], tuple[Verb, str]] = {
    ("param", "list"): (param_list, "list_parameters"),
    ("param", "get"): (param_get, "get_parameters"),
    ("param", "set"): (param_set, "set_parameters"),
    ("param", "dump"): (param_dump, "list_parameters"),
    ("lifecycle", "get"): (lifecycle_get, "get_state"),
    ("lifecycle", "set"): (lifecycle_set, "change_state"),
    ("lifecycle", "list"): (lifecycle_list, "get_available_transitions"),
}


def main(argv: Sequence[str] | None = None, out: TextIO | None = None) -> int:
    """Run ``halfev-ctl``; returns the exit status (the module docstring's)."""
    collect_once_at_exit()
    args = parse_args(argv)
    out = out or sys.stdout
    apply_safe_defaults()
    if args.verb == "up":
        try:
            return lifecycle_up(list(dict.fromkeys(absolute(n) for n in args.nodes)), out)
        except UserError as exc:   # BringUpError: configure 2, activate 1
            print(f"{PROG}: {exc}", file=sys.stderr)
            return exc.exit_code
        except KeyboardInterrupt:
            print(f"{PROG}: interrupted", file=sys.stderr)
            return 130
    verb, service = VERBS[(args.group, args.verb)]
    fqn = absolute(args.node) if args.node else None
    graph = None
    try:
        graph = Graph(args.timeout)
        if fqn is None:   # only ``lifecycle get`` takes no NODE: every managed node
            return lifecycle_get(graph, None, args, out)
        graph.find(fqn, service)
        return verb(graph, fqn, args, out)
    except UserError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    finally:
        if graph is not None:
            graph.close()


if __name__ == "__main__":
    sys.exit(main())

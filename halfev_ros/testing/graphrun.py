# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""``run_graph``: one lockstep run of the graph in one executor, nodes of the user's in it.

The plant, our nodes for the roles the user does not replace, a recorder and
the user's nodes spin on one EventsExecutor (:class:`halfev_ros.graph.inprocess.
InProcessGraph`, always with a timeout). The run is recorded into a bag (a
temporary one unless ``record`` names a directory); :class:`GraphRun` reads its
topics and computes halfev-sim's summary from it.
"""

import math
import os
import re
import shutil
import tempfile
import time

from halfev_ros import contract
from halfev_ros.config.params import ConfigError, load_config, parse_set
from halfev_ros.config.scenario import Scenario
from halfev_ros.graph.params import TRACTION_NODE, node_parameters, recorder_parameters
from halfev_ros.rosenv import apply_safe_defaults

# The replaceable nodes (their topics, loops and rules: contract.ROLES, docs/roles.md).
ROLES = contract.ROLE_NAMES
# Longest wait [s] for the graph to connect (our activations, the plant's start handshake,
# the user's outputs reaching their readers) before the run fails naming what is missing.
START_TIMEOUT = 20.0
# Longest wait [s] of a node for the input of a tick (then the run fails naming it).
INPUT_TIMEOUT = 10.0
# Our lockstep controllers with an input timeout; the plant's is its command_timeout.
TIMED_INPUTS = ("speed_pi", "traction", "current_pi", "commutation")
# Longest wall time [s] of one run.
WALL_LIMIT = 600.0
_NAMESPACE = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")
POLL = 0.005   # s between two looks at the user's outputs


def _namespace(ns):
    ns = "/" + str(ns or "").strip("/")
    if ns != "/" and not _NAMESPACE.match(ns):
        raise ConfigError(f"namespace {ns!r}: not a ROS namespace (names of letters, digits "
                          "and _, not starting with a digit, separated by /)")
    return ns


def _overrides(values):
    """``set`` as {node: {key: value}}: a list of "node.key=value" strings (as --set) or a
    dict {"node.key": value}."""
    if values is None:
        return {}
    if isinstance(values, dict):
        out = {}
        for key, value in values.items():
            node, dot, name = str(key).partition(".")
            if not dot or not name:
                raise ConfigError(f"set: key {key!r}: expected 'node.key', e.g. 'speed_pi.kp'")
            out.setdefault(node, {})[name] = value
        return out
    if isinstance(values, str):
        values = [values]
    return parse_set(values)


def load_inputs(scenario, vehicle=None, set=None):
    """(config, scenario) of a run, as halfev-sim loads them (a vehicle of the scenario's
    layout only)."""
    from halfev_ros.tools.runargs import check_scenario_vehicle
    sc = scenario if isinstance(scenario, Scenario) else Scenario.load(scenario)
    config = load_config(vehicle or sc.vehicle, _overrides(set))
    if vehicle:
        check_scenario_vehicle(sc, config, vehicle)
    return config, sc


def role_params(config, scenario, role):
    """The parameters a law in ``role`` gets (:func:`halfev_ros.laws.role_law_params`:
    the ones ``halfev-sim --controller`` resets it with)."""
    from halfev_ros.laws import role_law_params
    return role_law_params(role, config, scenario)


def _check_roles(nodes, config):
    unknown = sorted(set(nodes) - set(ROLES))
    if unknown:
        raise ConfigError(f"nodes: unknown role(s) {', '.join(map(repr, unknown))}; roles: "
                          f"{', '.join(ROLES)}")
    if TRACTION_NODE in nodes and not config[TRACTION_NODE]["enabled"]:
        raise ConfigError("nodes: role 'traction' is not part of this run (set "
                          "traction.enabled=true)")


def _set_timeouts(params, config, roles, start_timeout, input_timeout):
    """A node that never connects fails the run after ``start_timeout`` [s]; one that stops
    answering after ``input_timeout`` [s], named by the node that reads its output: the
    nodes further down wait twice as long, so they do not fail first."""
    settings = contract.role_settings(config)
    first = {reader for role in roles for topic in contract.ROLES[role].outputs
             for reader in contract.readers(topic, settings, tuple(roles))}
    for name, values in params.items():
        values["activate_timeout" if name != "plant" else "start_timeout"] = float(start_timeout)
        if name in TIMED_INPUTS:
            values["input_timeout"] = float(input_timeout * (1 if name in first else 2))
    params["plant"]["command_timeout"] = float(input_timeout * (1 if "plant" in first else 2))


class _Context:
    """The rclpy context of the run: the user's nodes' (the default one), initialised here
    when nobody did; a private one without user nodes."""

    def __init__(self, nodes):
        import rclpy
        from rclpy.node import Node
        self.rclpy = rclpy
        self.own = False
        given = [n for n in nodes.values() if isinstance(n, Node)]
        contexts = {id(n.context): n.context for n in given}
        if len(contexts) > 1:
            raise ConfigError("nodes: the given nodes belong to different rclpy contexts; "
                              "create them in one (the default context)")
        if contexts:
            self.context = next(iter(contexts.values()))
            if not self.context.ok():
                raise ConfigError("nodes: the context of the given nodes is shut down")
        elif nodes:
            from rclpy.signals import SignalHandlerOptions
            self.context = rclpy.get_default_context()
            if not self.context.ok():
                rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
                self.own = True
        else:
            self.context = None   # InProcessGraph makes its own

    def close(self):
        if self.own:   # without a context argument rclpy makes a fresh default context
            self.rclpy.try_shutdown()


def _make_user_nodes(nodes, ns, config, sc, made):
    """{role: Node}: the given nodes, and the callables' nodes (appended to ``made``)."""
    from rclpy.node import Node
    out = {}
    for role, item in nodes.items():
        node = item
        if not isinstance(item, Node):
            if not callable(item):
                raise ConfigError(f"nodes[{role!r}]: expected an rclpy Node or a callable "
                                  f"taking the namespace, got {type(item).__name__}")
            if getattr(item, "takes_role_params", False):
                node = item(ns, params=role_params(config, sc, role))
            else:
                node = item(ns)
            if not isinstance(node, Node):
                raise ConfigError(f"nodes[{role!r}]: the callable returned "
                                  f"{type(node).__name__}, not an rclpy Node")
            made.append(node)
        if node.get_namespace() != ns:
            raise ConfigError(f"nodes[{role!r}]: node {node.get_fully_qualified_name()} is in "
                              f"namespace {node.get_namespace()!r}, the run in {ns!r}")
        out[role] = node
    return out


def _wait_outputs_matched(user, ns, config, timeout):
    """Wait (bounded) until each user node's role outputs reach their readers (the graph's
    and the recorder), so no first answer is lost; what stays short is left to the plant's
    start handshake to name."""
    settings = contract.role_settings(config)
    want = [(node, f"{ns.rstrip('/')}/{topic}",
             len(contract.readers(topic, settings, tuple(user))) + 1)
            for role, node in user.items() for topic in contract.ROLES[role].outputs]
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if all(any(p.topic_name == topic and p.get_subscription_count() >= n
                   for p in node.publishers) for node, topic, n in want):
            return
        time.sleep(POLL)


class _Bag:
    """Where the run is recorded: ``record`` (a new or empty directory) or a temporary one."""

    def __init__(self, record):
        self.tmp = None
        self.removed = False
        if record is not None:
            path = os.fspath(record)
            if os.path.exists(path) and (not os.path.isdir(path) or os.listdir(path)):
                raise ConfigError(f"record {path!r}: exists and is not empty; choose a new "
                                  "directory")
            self.path = path
        else:
            self.tmp = tempfile.mkdtemp(prefix="halfev_graph_")
            self.path = os.path.join(self.tmp, "bag")

    def remove(self):
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None
            self.removed = True


def run_graph(scenario, *, nodes=None, duration=None, set=None, vehicle=None, record=None,
              namespace="/", start_timeout=START_TIMEOUT, input_timeout=INPUT_TIMEOUT,
              wall_limit=WALL_LIMIT):
    """Run ``scenario`` in lockstep through the node graph, ``nodes`` of the user's in it.

    :param scenario: a scenario name in config/scenarios, a YAML path or a Scenario
    :param nodes: {role: node}: ``role`` one of :data:`ROLES`; ``node`` an rclpy ``Node``
        (made by the caller in the default context, in ``namespace``) or a callable
        ``make(namespace) -> Node``; it replaces our node in that role. A managed node
        (``rclpy.lifecycle.LifecycleNode``, unconfigured) is configured and activated in its
        role's place before tick 0 and deactivated, cleaned up and shut down after the run;
        a failed transition fails the run (``exit_status`` 1) naming node and transition
    :param duration: sim time [s], default the scenario's
    :param set: parameter overrides, ``["speed_pi.kp=50", ...]`` or ``{"speed_pi.kp": 50}``
    :param vehicle: vehicle name or YAML path (default the scenario's)
    :param record: keep the run's bag in this (new or empty) directory; default a temporary
        bag, removed by :meth:`GraphRun.close`
    :param namespace: the vehicle's namespace
    :param start_timeout: longest wait for the graph to connect [s]
    :param input_timeout: longest wait [s] of our node that reads a user's node's output
        for a tick's message: a user's node that stops answering fails the run this long
        after its last answer (the nodes further down wait twice as long)
    :param wall_limit: longest wall time of the run [s]
    :returns: :class:`GraphRun`; a bad argument raises ConfigError
    """
    t_call = time.monotonic()
    apply_safe_defaults()
    nodes = dict(nodes or {})
    ns = _namespace(namespace)
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"duration must be a positive number of s, got {duration!r}")
    config, sc = load_inputs(scenario, vehicle, set)
    return run_config(config, sc, nodes=nodes, duration=duration, record=record, namespace=ns,
                      start_timeout=start_timeout, input_timeout=input_timeout,
                      wall_limit=wall_limit, t_call=t_call)


def run_config(config, sc, *, nodes, duration, record, namespace, start_timeout=START_TIMEOUT,
               input_timeout=INPUT_TIMEOUT, wall_limit=WALL_LIMIT, t_call=None):
    """:func:`run_graph` on a loaded ``config`` and Scenario ``sc`` (e.g. a sweep point's)."""
    from halfev_ros.testing.result import GraphRun
    t_call = time.monotonic() if t_call is None else t_call
    ns = _namespace(namespace)
    _check_roles(nodes, config)
    params = node_parameters(config, sc, "lockstep", duration or 0.0, record=True,
                             external=tuple(nodes))
    _set_timeouts(params, config, nodes, start_timeout, input_timeout)
    bag = _Bag(record)
    rec = recorder_parameters(config, sc, bag.path, "zstd" if record is not None else "none")
    context = _Context(nodes)
    made = []
    try:
        user = _make_user_nodes(nodes, ns, config, sc, made)
        outcome = _spin(config, params, rec, ns, context.context, user, start_timeout, wall_limit)
    except BaseException:
        bag.remove()
        raise
    finally:
        for node in made:
            node.destroy_node()
        context.close()
    outcome["wall_total"] = time.monotonic() - t_call
    outcome["t_call"] = t_call
    return GraphRun(bag, ns, config, sc, outcome)


def _spin(config, params, rec, ns, context, user, start_timeout, wall_limit):
    """Build, spin and shut down the graph; the run's outcome as a dict."""
    from halfev_ros.graph.inprocess import InProcessGraph
    from halfev_ros.graph.lifecycle import BringUpError
    out = {"exit_status": 0, "failures": [], "notes": [], "first_tick": None,
           "last_tick": None}
    try:
        graph = InProcessGraph([(ns, params)], [(ns, rec)], context=context,
                               user_nodes=list(user.values()),
                               user_roles={n.get_fully_qualified_name(): role
                                           for role, n in user.items()})
    except BringUpError as exc:
        if exc.exit_code == 2:
            raise
        out.update(exit_status=exc.exit_code, failures=[str(exc)])
        return out
    try:
        plant = graph.plants[0]
        plant.done.add_done_callback(lambda _f: out.update(last_tick=time.monotonic()))
        _wait_outputs_matched(user, ns, config, start_timeout)
        try:
            failed = graph.spin(wall_limit=wall_limit)
        except TimeoutError as exc:
            failed = graph.failed()
            out["failures"].append(str(exc))
            out["exit_status"] = 1
        out["first_tick"] = plant.wall_start
        out["notes"] = graph.notes()
        for node in failed:
            out["failures"].append(f"node {node.get_fully_qualified_name()} failed: "
                                   f"{node.failure}")
        if failed:
            out["exit_status"] = max([out["exit_status"]] + [n.exit_code for n in failed])
        out["sim_time"] = plant.tick * plant.plant.dt
        down = graph.take_down_user()   # the user's managed nodes: deactivate .. shutdown
        if down:
            out["failures"] += down
            out["exit_status"] = max(out["exit_status"], 1)
    finally:
        graph.take_down_user()
        graph.shutdown()   # closes the bag
    return out


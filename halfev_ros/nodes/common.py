# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Shared pieces of the rclpy adapters: QoS, parameters from the schema, raw publishing,
main().

Nodes declare their parameters from :mod:`halfev_ros.config.params` (one schema for
files, nodes and the offline runner), with descriptors carrying unit,
description and range. Run-time changes are validated against the same
schema; structural parameters are read-only.

Start-up values (``-p``, ``--params-file``, ``parameter_overrides``) are
checked against the schema before they are declared, so a bad value is
refused with the schema's message (key, unit, expected range). An integer
given for a floating-point parameter (``mass: 600`` in a params file) is
accepted and converted to a double; the parameter stays typed double. At run
time ROS itself refuses a value of the wrong type (``ros2 param set`` with an
integer for a double parameter): give a decimal point. An empty list (``-p
wait_for_ready:=[]``, which rcl gives no type) is taken as an empty list of names.
A node started alone (:func:`main_for`) refuses a start-up parameter it does not
declare, so a misspelt name (``-p kpp:=1``) is not silently ignored.

Every graph node is a managed node (``rclpy.lifecycle``, the standard lifecycle
services ``change_state``, ``get_state``, ...): the constructor declares the
parameters; ``configure`` builds the model objects, publishers, subscriptions and
timers (``cleanup`` destroys them again); ``activate`` gives the node its real
outputs (:mod:`halfev_ros.nodes.ready`). A node started alone waits unconfigured
for a manager, or brings itself up with ``-p autostart:=true``; with ``-p
exit_on_run_end:=true`` it exits once its vehicle's plant has ended the run
(:mod:`halfev_ros.nodes.run_end`).
"""

import difflib
import os
import signal
import sys
import time
import traceback

import rclpy
import rclpy.task
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from halfev_ros.config import params as P
from halfev_ros.config.derived import DERIVE_FROM, DERIVED, node_derived_values
from halfev_ros.nodes import run_end
from halfev_ros.nodes.qos import refuse_lockstep_qos_overrides
from halfev_ros.nodes.simtime import share_clock_subscription
from halfev_ros.nodes.transitions import RunTransitions
from halfev_ros.rosenv import apply_safe_defaults

# Lockstep pairs messages by order: every tick topic is reliable and keeps all samples.
TICK_QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

MODES = ("lockstep", "paced")
STEADY = ClockType.STEADY_TIME


# Parameters rclpy itself may be given at start-up without a node declaring them.
ROS_OWN_PREFIXES = ("qos_overrides.",)


def fit_override(node, name, default):
    """Make the start-up value of ``name`` fit the type of its ``default`` where the meaning is
    plain: an integer for a double (``-p rate:=2``), an empty list for a list (rcl gives
    ``[]`` no type). Other mismatches are left to rclpy's type check."""
    overrides = getattr(node, "_parameter_overrides", None)
    if not isinstance(overrides, dict) or name not in overrides:
        return
    given = overrides[name]
    if isinstance(default, float) and given.type_ == Parameter.Type.INTEGER:
        overrides[name] = Parameter(name, value=float(given.value))
    elif _is_string_list(default) and _is_empty(given):
        # rclpy re-types an empty list as bytes: [""] is this package's empty string list
        overrides[name] = Parameter(name, value=[""])


def _is_string_list(value):
    return isinstance(value, (list, tuple)) and bool(value) and all(isinstance(v, str)
                                                                    for v in value)


def _is_empty(parameter):
    """True for a start-up value that is an empty list, whatever element type rcl gave it."""
    if parameter.type_ == Parameter.Type.NOT_SET:
        return True
    value = parameter.value
    return not isinstance(value, str) and hasattr(value, "__len__") and len(value) == 0


def check_unknown_parameters(node):
    """Refuse start-up parameters that ``node`` did not declare (a misspelt ``-p`` or params
    file key would otherwise be ignored); raises ConfigError naming the first one."""
    overrides = getattr(node, "_parameter_overrides", None)
    if not isinstance(overrides, dict):
        return
    unknown = sorted(n for n in overrides
                     if not node.has_parameter(n) and not n.startswith(ROS_OWN_PREFIXES))
    if not unknown:
        return
    known = sorted(node._parameters)
    close = difflib.get_close_matches(unknown[0], known, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise P.ConfigError(f"node {node.get_fully_qualified_name()}: unknown parameter(s) "
                        f"{', '.join(repr(n) for n in unknown)}{hint}")


def _descriptor(name, spec):
    unit = f" [{spec.unit}]" if spec.unit else ""
    d = ParameterDescriptor(name=name, description=spec.description + unit,
                            read_only=spec.read_only)
    if spec.choices:
        d.additional_constraints = "one of: " + ", ".join(spec.choices)
    if spec.type is float and (spec.min is not None or spec.max is not None or spec.positive):
        lo = spec.min if spec.min is not None else (0.0 if spec.positive else -sys.float_info.max)
        hi = spec.max if spec.max is not None else sys.float_info.max
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                     step=0.0)]
        if spec.positive:
            d.additional_constraints = "strictly positive"
    elif spec.type is int and (spec.min is not None or spec.max is not None):
        lo = int(spec.min) if spec.min is not None else -(2 ** 62)
        hi = int(spec.max) if spec.max is not None else 2 ** 62
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


AUTOSTART_SPEC = P.Spec(bool, False, "", "Configure and activate on its own at start (a node "
                        "wired by hand); false: wait unconfigured for the lifecycle services",
                        read_only=True)
EXIT_ON_RUN_END_SPEC = P.Spec(bool, False, "", run_end.DESCRIPTION, read_only=True)
SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
ERROR = TransitionCallbackReturn.ERROR


class TransitionError(Exception):
    """A lifecycle transition of a node is refused (the message names what is missing)."""


class HalfevNode(RunTransitions, LifecycleNode):
    """Base of the graph's nodes: schema parameters, validation, exit status, lifecycle.

    Subclasses build their run in :meth:`configure` (called by ``on_configure``; every
    publisher, subscription, timer and client it creates is destroyed by ``on_cleanup``),
    and may extend :meth:`activate` / :meth:`deactivate`. :attr:`active` is the one flag
    the per-tick callbacks read: an inactive node answers with its safe output.
    """

    schema_name = None  # key of params.NODE_SPECS
    safe_output = "its safe output"   # what an inactive node answers every tick with

    def __init__(self, name, extra_schema=None, **kwargs):
        super().__init__(name, **kwargs)
        self.exit_code = 0
        self.finished = False
        self.configured = False
        self.active = False
        self.activations = 0        # successful activations so far (re-activation: bumpless)
        self.transition_error = None  # why the latest transition failed
        self.inactive_ticks = 0     # ticks answered with the safe output (the run under way)
        self.run_transitions = []   # transitions during the run: all from outside
        self.log_transition_errors = True   # False while a launcher reports them itself
        self.schema = dict(P.node_schema(self.schema_name)) if self.schema_name else {}
        self.schema.update(extra_schema or {})
        self.schema.setdefault("autostart", AUTOSTART_SPEC)
        if self.schema_name in DERIVED:
            for key, spec in DERIVE_FROM.items():
                self.schema.setdefault(key, spec)
        if self.schema_name != "plant":   # the plant's run end is its own exit
            self.schema.setdefault("exit_on_run_end", EXIT_ON_RUN_END_SPEC)
        self.values = {}
        where = f"node {self.get_fully_qualified_name()} parameters"
        self._check_overrides(where)
        self._derive_missing()
        for key, spec in self.schema.items():
            self.declare_parameter(key, spec.default, _descriptor(key, spec))
        raw = {key: self.get_parameter(key).value for key in self.schema}
        for key, value in raw.items():
            self.values[key] = P.check_value(key, self.schema[key], value, where)
        if "current_loop_rate" in self.values:
            P.check_rates(self.values, where)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.steady_clock = Clock(clock_type=STEADY)
        self.done = rclpy.task.Future()
        self.failure = None
        warm_up_compiled()
        self.run_end_watch = (run_end.RunEndWatch(self, self.stop)
                              if self.values.get("exit_on_run_end") else None)
        self._base_entities = self._entities()   # the watch's timer outlives a cleanup

    def declare_parameter(self, name, value=None, descriptor=None, ignore_override=False):
        if name.startswith(ROS_OWN_PREFIXES) and self.has_parameter(name):
            # a QoS override declared by an event publisher of an earlier configure
            return self.get_parameter(name)
        fit_override(self, name, value)
        return super().declare_parameter(name, value, descriptor, ignore_override)

    # ---- lifecycle ----------------------------------------------------------------------
    def configure(self):
        """Build the node's run from ``self.values`` (raise ConfigError to refuse)."""

    def activate(self):
        """Checks before the node goes active (raise TransitionError to refuse)."""

    def deactivate(self):
        """The node goes inactive (its outputs are the safe ones from now on)."""

    def _entities(self):
        return (list(self._publishers), list(self._subscriptions), list(self._timers),
                list(self._clients), list(self._services))

    def _destroy_configured(self):
        """Destroy what :meth:`configure` created (the lifecycle services stay)."""
        kinds = zip(self._entities(), self._base_entities,
                    (self.destroy_publisher, self.destroy_subscription, self.destroy_timer,
                     self.destroy_client, self.destroy_service), strict=False)
        for now, base, destroy in kinds:
            for entity in now:
                if entity not in base:
                    destroy(entity)
        self.configured = False

    def _refused(self, what, exc):
        self.transition_error = str(exc)
        if self.log_transition_errors:
            self.get_logger().error(f"{what} failed: {exc}")

    def on_configure(self, state):
        self.transition_error = None
        try:
            self.configure()
        except (P.ConfigError, TransitionError) as exc:
            self._destroy_configured()
            self._refused("configure", exc)
            return FAILURE
        except Exception as exc:  # noqa: BLE001 - reported, the node stays unconfigured
            self._destroy_configured()
            # a bug, not a user error: its traceback goes to the log
            self.get_logger().error(traceback.format_exc())
            self._refused("configure", f"{type(exc).__name__}: {exc}")
            return ERROR
        self.configured = True
        return SUCCESS

    def on_activate(self, state):
        self.transition_error = None
        try:
            self.activate()
        except (P.ConfigError, TransitionError) as exc:
            self._refused("activate", exc)
            return FAILURE
        except Exception as exc:  # noqa: BLE001 - a bug: reported with its traceback
            self.get_logger().error(traceback.format_exc())
            self._refused("activate", f"{type(exc).__name__}: {exc}")
            return ERROR
        self.active = True
        self.activations += 1
        # during the run: named, and the status (its final inactive_ticks) goes out now
        self._note_transition("activate", f"its outputs are computed again, after "
                              f"{self.inactive_ticks} ticks answered with {self.safe_output}")
        return SUCCESS

    def on_deactivate(self, state):
        self.active = False
        self.deactivate()
        self._note_transition("deactivate", f"from now on every tick is answered with "
                              f"{self.safe_output}")
        return SUCCESS

    def on_cleanup(self, state):
        during = self._note_transition("cleanup", "its publishers and subscriptions are gone")
        self._destroy_configured()
        if during:
            # the graph cannot go on without this node's outputs: end the run now, saying why,
            # rather than leave its partners to time out waiting
            self.fail(f"node {self.get_fully_qualified_name()} was cleaned up during the run "
                      f"(from outside): its outputs are gone, the run ends (deactivate "
                      f"pauses a node; activate resumes it)")
        return SUCCESS

    def on_shutdown(self, state):
        self.active = False
        if self._note_transition("shutdown", "the node's run ends"):
            self.fail(f"node {self.get_fully_qualified_name()} was shut down during the run "
                      f"(from outside, {self.where_in_run()}): the run ends")
        else:
            self.get_logger().info("finalized: the node's run ends")
            self.stop(self.exit_code)
        return SUCCESS

    def on_error(self, state):
        self.active = False
        self._destroy_configured()
        return SUCCESS

    def destroy_node(self):
        """Destroy the node and its lifecycle state machine: rclpy's LifecycleNode leaves the
        machine alive, and with it the node and its lifecycle services in the ROS graph (a
        later graph in the same namespace would find a node of that name twice)."""
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()

    def bring_up(self):
        """configure, then activate (``autostart``); raises TransitionError naming the failed
        transition and why."""
        for name, trigger in (("configure", self.trigger_configure),
                              ("activate", self.trigger_activate)):
            self.log_transition_errors = False   # raised with the reason instead
            try:
                ok = trigger() == SUCCESS
            finally:
                self.log_transition_errors = True
            if not ok:
                exc = TransitionError(f"node {self.get_fully_qualified_name()}: {name} failed: "
                                      f"{self.transition_error or 'see the log'}")
                exc.transition = name
                raise exc

    def _check_overrides(self, where):
        """Validate the start-up values against the schema; integers become doubles where
        needed."""
        overrides = getattr(self, "_parameter_overrides", None)
        if not isinstance(overrides, dict):
            return  # another rclpy layout: rclpy's own type and range checks apply
        for key, spec in self.schema.items():
            given = overrides.get(key)
            if given is None:
                continue
            value = P.check_value(key, spec, given.value, where)
            if spec.type is float and given.type_ == Parameter.Type.INTEGER:
                overrides[key] = Parameter(key, value=value)

    def _derive_missing(self):
        """Start-up values of the :data:`DERIVED` parameters not given (``feedforward_gain``
        also when 0), from the scenario and the vehicle as ``halfev-launch`` computes them;
        they are declared as if given, so the parameter service shows what the node runs."""
        overrides = getattr(self, "_parameter_overrides", None)
        if not isinstance(overrides, dict):
            return  # another rclpy layout: the schema's defaults apply
        given = {key: p.value for key, p in overrides.items() if key in self.schema}
        missing = [key for key in DERIVED.get(self.schema_name, ())
                   if given.get(key) is None or (key == "feedforward_gain" and not given[key])]
        if not missing:
            return
        values = {key: given.get(key, spec.default) for key, spec in self.schema.items()}
        derived = node_derived_values(self.schema_name, values, self.get_namespace(),
                                      STARTUP_PARAMS_FILES)
        for key in missing:
            overrides[key] = Parameter(key, value=derived[key])

    def _on_set_parameters(self, changes):
        new = dict(self.values)
        for change in changes:
            spec = self.schema.get(change.name)
            if spec is None:
                continue
            try:
                new[change.name] = P.check_value(change.name, spec, change.value, "parameter")
            except P.ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        try:
            self.validate_values(new)
        except P.ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.values = new
        if self.configured:   # otherwise configure reads them
            self.on_values_changed(new)
        return SetParametersResult(successful=True)

    def validate_values(self, values):
        """Cross-checks of a node; raise ConfigError to refuse a change."""

    def on_values_changed(self, values):
        """Apply accepted run-time changes (take effect at the next tick)."""

    def fail(self, message):
        """Stop with an error (the process exits non-zero)."""
        self.get_logger().error(message)
        self.failure = message
        self.stop(1)

    def stop(self, code=0):
        """Finish the node's run; spinning returns and main() exits with ``code``."""
        self.exit_code = max(self.exit_code, code)
        self.finished = True
        if not self.done.done():
            self.done.set_result(code)

    @staticmethod
    def now_steady():
        """Monotonic wall time [s] (cheap: called on every message)."""
        return time.monotonic()


def mode_spec():
    return P.Spec(str, "lockstep", "", "Synchronisation: lockstep (deterministic) or paced "
                  "(wall clock)",
                  choices=MODES, read_only=True)


def timeout_spec():
    return P.timeout_spec(10.0, "Lockstep: wall time without the expected input before the "
                          "run stops")


def raw_publish(publisher):
    """A function publishing serialized bytes on ``publisher`` with the least Python overhead.

    ``Publisher.publish`` type-checks every call; the graph's hot path only
    sends bytes, so it calls the handle's ``publish_raw`` directly where this
    rclpy has it (nodes are destroyed only after spinning has stopped).
    """
    handle = getattr(publisher, "handle", None)
    fast = getattr(handle, "publish_raw", None)
    return fast if callable(fast) else publisher.publish


def warm_up_compiled():
    """Compile (or load from the cache) the controllers' kernels before any message arrives,
    so no first-call compile stalls a lockstep tick."""
    import numpy as np

    from halfev_ros.model.control.commutation import decode_gates
    from halfev_ros.model.control.pi import PIController, current_pi_sample, pi_step
    p = PIController(1.0, 1.0, -1.0, 1.0, 1.0, kb=1.0).p
    current_pi_sample(np.zeros(1), p, 4, 0.0, 0.0, 0.0, 0.0)
    decode_gates(4, 0.0, np.zeros(6))
    pi_step(np.zeros(1), p, 0.0)


def spin_node(node, executor=None, poll=0.2):
    """Spin ``node`` until it finishes or rclpy shuts down (EventsExecutor, always with a
    timeout)."""
    from rclpy.experimental import EventsExecutor
    ex = executor or EventsExecutor(context=node.context)
    ex.add_node(node)
    try:
        while rclpy.ok(context=node.context) and not node.finished:
            ex.spin_until_future_complete(node.done, timeout_sec=poll)
    finally:
        ex.remove_node(node)


# The ``--params-file`` arguments of a node process (main_for): the vehicle a node derives
# its missing start values from, unless its ``vehicle`` parameter names one.
STARTUP_PARAMS_FILES = []


def check_params_files(argv):
    """Refuse unreadable or malformed ``--params-file`` arguments with a message naming the file
    (rcl would report them as an initialisation failure). Files are only opened and read."""
    args = list(sys.argv if argv is None else argv)
    STARTUP_PARAMS_FILES[:] = []
    for i, arg in enumerate(args[:-1]):
        if arg == "--params-file":
            path = args[i + 1]
            STARTUP_PARAMS_FILES.append(path)
            if not os.path.isfile(path):
                raise P.ConfigError(f"--params-file {path!r}: no such file")
            try:
                data = P.read_yaml(path)
            except UnicodeDecodeError:
                raise P.ConfigError(f"--params-file {path!r}: not a UTF-8 text file "
                                    "(expected YAML)") from None
            if not isinstance(data, dict):
                raise P.ConfigError(f"--params-file {path!r}: expected a mapping of node "
                                    "sections, e.g. "
                                    "{/**/plant: {ros__parameters: {mass: 600.0}}}")


class _StopBetweenCallbacks:
    """SIGINT/SIGTERM handling of a node process: once the node exists a signal only ends its
    run (``node.stop()``), so spinning returns between two callbacks and the node is
    destroyed cleanly; rclpy's own handler would shut the context down under a callback
    that is publishing. Before the node exists a signal interrupts its start-up."""

    def __init__(self):
        self.node = None
        self._previous = {}

    def _handle(self, signum, frame):
        if self.node is None:
            raise KeyboardInterrupt
        self.node.stop(self.node.exit_code)

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        return False


def main_for(node_cls, args=None):
    """The ``main()`` of one node: init, run, clean shutdown, exit code (2 for bad parameters).

    The node waits unconfigured for its lifecycle services, or with ``autostart`` configures
    and activates itself first (exit status 2 when configure refuses, 1 when activation
    times out)."""
    with _StopBetweenCallbacks() as stopper:
        return _main_for(node_cls, args, stopper)


def _main_for(node_cls, args, stopper):
    apply_safe_defaults()
    try:
        check_params_files(args)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except P.ConfigError as exc:
        print(f"{node_cls.node_name}: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # rcl refused the arguments (RCLError derives from RuntimeError)
        unknown = type(exc).__name__ == "UnknownROSArgsError"
        what = "unknown ROS arguments" if unknown else "bad command-line arguments"
        print(f"{node_cls.node_name}: {what}: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    node = None
    code = 0
    try:
        node = node_cls()
        share_clock_subscription([node])   # sim time from the plant's /clock only
        check_unknown_parameters(node)
        refuse_lockstep_qos_overrides(node)
        stopper.node = node
        if node.values["autostart"]:
            node.bring_up()
        spin_node(node)
        code = node.exit_code
    except P.ConfigError as exc:
        print(f"{node_cls.node_name}: {exc}", file=sys.stderr)
        code = 2
    except TransitionError as exc:   # autostart: configure refuses parameters (2), else 1
        print(f"{node_cls.node_name}: {exc}", file=sys.stderr)
        code = 2 if getattr(exc, "transition", "") == "configure" else 1
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except Exception as exc:  # rclpy refuses a parameter type from a params file, etc.
        from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
        if isinstance(exc, (InvalidParameterTypeException, InvalidParameterValueException)):
            print(f"{node_cls.node_name}: {exc}", file=sys.stderr)
            code = 2
        elif not rclpy.ok():
            # SIGINT/SIGTERM: rclpy shut the context down under the node (a clean stop once
            # it runs; before, a start that did not finish)
            if node is None:
                print(f"{node_cls.node_name}: interrupted while starting", file=sys.stderr)
            code = 0
        else:
            raise
    finally:
        if node is not None:
            flush_publishers(node)
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


# Longest wait of a node process at its end for its readers to acknowledge what it sent [s].
FLUSH_TIMEOUT = 2.0


def flush_publishers(node, timeout=FLUSH_TIMEOUT):
    """Wait (bounded) until every reliable publisher of ``node`` has its samples acknowledged
    by the matched readers. A node process that exits right after its last publish takes the
    writer's unacknowledged samples along: a reader that lags (the recorder, a few messages
    behind at the end of a run) would never receive them. Returns False when the time ran out."""
    from rclpy.duration import Duration
    deadline = time.monotonic() + timeout
    done = True
    for pub in list(node.publishers):
        left = deadline - time.monotonic()
        try:
            done = pub.wait_for_all_acked(Duration(seconds=max(left, 0.0))) and done
        except Exception:  # noqa: BLE001 - a publisher already destroyed has nothing to flush
            continue
    return done

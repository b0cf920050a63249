# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The managed node every graph node is: schema parameters, lifecycle, exit status.

Every graph node is a managed node (``rclpy.lifecycle``, the standard lifecycle
services): the constructor declares the parameters from the schema
(:mod:`halfev_ros.nodes.parameters`); ``configure`` builds the model objects,
publishers, subscriptions and timers (``cleanup`` destroys them again); ``activate``
gives the node its real outputs (:mod:`halfev_ros.nodes.ready`). Run-time changes are
validated against the same schema; structural parameters are read-only. A node started
alone waits unconfigured for a manager, or brings itself up with ``-p autostart:=true``;
with ``-p exit_on_run_end:=true`` it exits once its vehicle's plant has ended the run
(:mod:`halfev_ros.nodes.run_end`). Details: docs/nodes.md.
"""

import time
import traceback
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import rclpy.task
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter

from halfev_ros.config import params as P
from halfev_ros.config.derived import DERIVE_FROM, DERIVED, node_derived_values
from halfev_ros.nodes import run_end
from halfev_ros.nodes.parameters import (
    AUTOSTART_SPEC,
    EXIT_ON_RUN_END_SPEC,
    ROS_OWN_PREFIXES,
    STARTUP_PARAMS_FILES,
    descriptor,
    fit_override,
    start_up_overrides,
)
from halfev_ros.nodes.transitions import RunTransitions

if TYPE_CHECKING:
    from halfev_ros.nodes.guard import InputGuard

STEADY = ClockType.STEADY_TIME
SUCCESS = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
ERROR = TransitionCallbackReturn.ERROR


class TransitionError(Exception):
    """A lifecycle transition of a node is refused (the message names what is missing);
    ``transition``: the name of the refused transition."""

    transition = ""


class HalfevNode(RunTransitions, LifecycleNode):
    """Base of the graph's nodes: schema parameters, validation, exit status, lifecycle.

    Subclasses build their run in :meth:`configure` (called by ``on_configure``; every
    publisher, subscription, timer and client it creates is destroyed by ``on_cleanup``),
    and may extend :meth:`activate` / :meth:`deactivate`. :attr:`active` is the one flag
    the per-tick callbacks read: an inactive node answers with its safe output.
    """

    node_name = ""      # the node's default name (also its main()'s message prefix)
    schema_name: str | None = None  # key of params.NODE_SPECS
    safe_output = "its safe output"   # what an inactive node answers every tick with
    guard: "InputGuard"   # its input checks and /diagnostics, made by configure

    def __init__(self, name: str, extra_schema: Mapping[str, P.Spec] | None = None,
                 **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        try:
            self._set_up(extra_schema)
        except BaseException:
            # refused parameters: the half-built node goes before the context is shut down
            # (left to the garbage collector, its DDS entities outlive the context)
            self.destroy_node()
            raise

    def _set_up(self, extra_schema: Mapping[str, P.Spec] | None) -> None:
        self.exit_code = 0
        self.finished = False
        self.configured = False
        self.active = False
        self.activations = 0        # successful activations so far (re-activation: bumpless)
        self.transition_error: str | None = None  # why the latest transition failed
        self.inactive_ticks = 0     # ticks answered with the safe output (the run under way)
        self.run_transitions: list[Any] = []   # transitions during the run: all from outside
        self.log_transition_errors = True   # False while a launcher reports them itself
        self.schema = dict(P.node_schema(self.schema_name)) if self.schema_name else {}
        self.schema.update(extra_schema or {})
        self.schema.setdefault("autostart", AUTOSTART_SPEC)
        if self.schema_name in DERIVED:
            for key, spec in DERIVE_FROM.items():
                self.schema.setdefault(key, spec)
        if self.schema_name != "plant":   # the plant's run end is its own exit
            self.schema.setdefault("exit_on_run_end", EXIT_ON_RUN_END_SPEC)
        self.values: dict[str, Any] = {}
        where = f"node {self.get_fully_qualified_name()} parameters"
        self._check_overrides(where)
        self._derive_missing()
        for key, spec in self.schema.items():
            self.declare_parameter(key, spec.default, descriptor(key, spec))
        raw = {key: self.get_parameter(key).value for key in self.schema}
        for key, value in raw.items():
            self.values[key] = P.check_value(key, self.schema[key], value, where)
        if "current_loop_rate" in self.values:
            P.check_rates(self.values, where)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.steady_clock = Clock(clock_type=STEADY)
        self.done: rclpy.task.Future[int] = rclpy.task.Future()
        self.failure: str | None = None
        self.run_end_watch = (run_end.RunEndWatch(self, self.stop)
                              if self.values.get("exit_on_run_end") else None)
        self._base_entities = self._entities()   # the watch's timer outlives a cleanup

    def declare_parameter(self, name: str, value: Any = None,
                          descriptor: ParameterDescriptor | None = None,
                          ignore_override: bool = False) -> Parameter:
        if name.startswith(ROS_OWN_PREFIXES) and self.has_parameter(name):
            # a QoS override declared by an event publisher of an earlier configure
            return self.get_parameter(name)
        fit_override(self, name, value)
        return super().declare_parameter(name, value, descriptor, ignore_override)

    # ---- lifecycle ----------------------------------------------------------------------
    def configure(self) -> None:
        """Build the node's run from ``self.values`` (raise ConfigError to refuse)."""

    def warm_up(self) -> None:
        """Compile (or load) the kernels the node's ticks call, on copies of its state, so no
        first-call compile stalls a lockstep tick (called once :meth:`configure` built them)."""

    def activate(self) -> None:
        """Checks before the node goes active (raise TransitionError to refuse)."""

    def deactivate(self) -> None:
        """The node goes inactive (its outputs are the safe ones from now on)."""

    def _entities(self) -> tuple[list[Any], ...]:
        return (list(self._publishers), list(self._subscriptions), list(self._timers),
                list(self._clients), list(self._services))

    def _destroy_configured(self) -> None:
        """Destroy what :meth:`configure` created (the lifecycle services stay)."""
        destroyers: tuple[Callable[[Any], Any], ...] = (
            self.destroy_publisher, self.destroy_subscription, self.destroy_timer,
            self.destroy_client, self.destroy_service)
        kinds = zip(self._entities(), self._base_entities, destroyers, strict=False)
        for now, base, destroy in kinds:
            for entity in now:
                if entity not in base:
                    destroy(entity)
        self.configured = False

    def _refused(self, what: str, exc: object) -> None:
        self.transition_error = str(exc)
        if self.log_transition_errors:
            self.get_logger().error(f"{what} failed: {exc}")

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.transition_error = None
        try:
            self.configure()
            self.warm_up()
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

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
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

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.deactivate()
        self._note_transition("deactivate", f"from now on every tick is answered with "
                              f"{self.safe_output}")
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        during = self._note_transition("cleanup", "its publishers and subscriptions are gone")
        self._destroy_configured()
        if during:
            # the graph cannot go on without this node's outputs: end the run now, saying why,
            # rather than leave its partners to time out waiting
            self.fail(f"node {self.get_fully_qualified_name()} was cleaned up during the run "
                      f"(from outside): its outputs are gone, the run ends (deactivate "
                      f"pauses a node; activate resumes it)")
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        if self._note_transition("shutdown", "the node's run ends"):
            self.fail(f"node {self.get_fully_qualified_name()} was shut down during the run "
                      f"(from outside, {self.where_in_run()}): the run ends")
        else:
            self.get_logger().info("finalized: the node's run ends")
            self.stop(self.exit_code)
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self._destroy_configured()
        return SUCCESS

    def destroy_node(self) -> None:
        """Destroy the node and its lifecycle state machine: rclpy's LifecycleNode leaves the
        machine alive, and with it the node and its lifecycle services in the ROS graph (a
        later graph in the same namespace would find a node of that name twice)."""
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()

    def bring_up(self) -> None:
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

    def _check_overrides(self, where: str) -> None:
        """Validate the start-up values against the schema; integers become doubles where
        needed."""
        overrides = start_up_overrides(self)
        if overrides is None:
            return  # another rclpy layout: rclpy's own type and range checks apply
        for key, spec in self.schema.items():
            given = overrides.get(key)
            if given is None:
                continue
            value = P.check_value(key, spec, given.value, where)
            if spec.type is float and given.type_ == Parameter.Type.INTEGER:
                overrides[key] = Parameter(key, value=value)

    def _derive_missing(self) -> None:
        """Start-up values of the :data:`DERIVED` parameters not given (``feedforward_gain``
        also when 0), from the scenario and the vehicle as ``halfev-launch`` computes them;
        they are declared as if given, so the parameter service shows what the node runs."""
        overrides = start_up_overrides(self)
        if overrides is None:
            return  # another rclpy layout: the schema's defaults apply
        given = {key: p.value for key, p in overrides.items() if key in self.schema}
        missing = [key for key in DERIVED.get(self.schema_name or "", ())
                   if given.get(key) is None or (key == "feedforward_gain" and not given[key])]
        if not missing:
            return
        values = {key: given.get(key, spec.default) for key, spec in self.schema.items()}
        assert self.schema_name is not None   # set by every node class before its schema
        derived = node_derived_values(self.schema_name, values, self.get_namespace(),
                                      STARTUP_PARAMS_FILES)
        for key in missing:
            overrides[key] = Parameter(key, value=derived[key])

    def _on_set_parameters(self, changes: list[Parameter]) -> SetParametersResult:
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

    def validate_values(self, values: Mapping[str, Any]) -> None:
        """Cross-checks of a node; raise ConfigError to refuse a change."""

    def on_values_changed(self, values: Mapping[str, Any]) -> None:
        """Apply accepted run-time changes (take effect at the next tick)."""

    def fail(self, message: str) -> None:
        """Stop with an error (the process exits non-zero)."""
        self.get_logger().error(message)
        self.failure = message
        self.stop(1)

    def stop(self, code: int = 0) -> None:
        """Finish the node's run; spinning returns and main() exits with ``code``."""
        self.exit_code = max(self.exit_code, code)
        self.finished = True
        if not self.done.done():
            self.done.set_result(code)

    @staticmethod
    def now_steady() -> float:
        """Monotonic wall time [s] (cheap: called on every message)."""
        return time.monotonic()

# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""The plant node: the model plant, the sim time, the lockstep or paced run (see the package).

Per lockstep tick the node receives the ``gates`` of tick k, advances the
plant to k+1 in one compiled call and publishes the sensors of k+1; the
speed-loop ticks also check the state, update the faults and the
environment and publish the speed-loop topics.

Details: docs/nodes.md.
"""

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from std_msgs.msg import Float64, Float64MultiArray

from halfev_ros.config.params import TIMEOUT_MAX, TIMEOUT_MIN, Spec, loop_ratio
from halfev_ros.config.scenario import Scenario
from halfev_ros.io.cdr.topics import gates_from_bytes
from halfev_ros.model.faults import FaultSchedule
from halfev_ros.model.offline import check_state
from halfev_ros.model.plant import kernel as K
from halfev_ros.model.plant.inverter import N_GATES, gates_problem
from halfev_ros.model.plant.system import Plant, initial_conditions
from halfev_ros.nodes.base import HalfevNode
from halfev_ros.nodes.decode import float64_array_data
from halfev_ros.nodes.guard import InputGuard
from halfev_ros.nodes.parameters import mode_spec
from halfev_ros.nodes.pinning import ProducerPins, tick_io_schema
from halfev_ros.nodes.plant.faults import FAULT_PARAMS, FaultParameters
from halfev_ros.nodes.plant.paced import PacedLoop
from halfev_ros.nodes.plant.publishing import SensorPublishers
from halfev_ros.nodes.plant.start import (
    StartHandshake,
    declare_external_roles,
    declare_wait_for_ready,
)
from halfev_ros.nodes.process import main_for

PLANT_NODE_PARAMS = {
    "mode": mode_spec(),
    "scenario": Spec(str, "paper_2022", "", "Scenario name in config/scenarios or a YAML path "
                     "(road, slope, wind, initial state)", read_only=True),
    "duration": Spec(float, 0.0, "s", "Sim time to run; 0 means the scenario's duration",
                     min=0.0, read_only=True),
    "rate": Spec(float, 1.0, "", "Paced mode: sim seconds per wall second", positive=True,
                 max=1000.0),
    "extra_subscribers": Spec(int, 0, "", "Lockstep start: subscribers expected on every topic "
                              "beyond the graph's own (1 with a recorder)", min=0, max=16,
                              read_only=True),
    "commutation_overlap": Spec(bool, False, "", "Lockstep start: the commutation node reads "
                                "phase_currents too (its overlap law, commutation.overlap; "
                                "halfev-launch sets it)", read_only=True),
    "traction": Spec(bool, False, "", "Lockstep start: the traction node reads wheel_speed and "
                     "vehicle_speed too (traction.enabled; halfev-launch sets it)",
                     read_only=True),
    "start_timeout": Spec(float, 60.0, "s", "Longest wait for the graph to connect (lockstep: "
                          "then fail; paced: then start anyway, fail-safe until commands "
                          "arrive)", positive=True, min=TIMEOUT_MIN, max=TIMEOUT_MAX),
    "start_delay": Spec(float, 0.0, "s", "Settle time after the graph is connected", min=0.0,
                        max=60.0),
    "command_timeout": Spec(float, 10.0, "s", "Lockstep: longest wall-time wait for a tick's "
                            "gates", positive=True, min=TIMEOUT_MIN, max=TIMEOUT_MAX),
    "publish_clock": Spec(bool, True, "", "Publish /clock (one plant per graph should)",
                          read_only=True),
    "steady_start": Spec(str, "wheel", "", "The speed that runs at the scenario's initial "
                         "speed in the steady start: the speed loop's feedback (not given: "
                         "speed_pi.feedback of the vehicle, see config.derived)",
                         choices=("wheel", "vehicle"), read_only=True),
    **{k: v for k, v in tick_io_schema().items() if k != "rate"},   # the plant has its rate
    "failsafe_error_share": Spec(float, 0.05, "", "Paced: the run fails (exit 1) when more than "
                                 "this share of its ticks after the start-up ran fail-safe "
                                 "(any: a warning)", min=0.0, max=1.0),
    # run-time fault injection; each takes effect at the next speed-loop tick
    **FAULT_PARAMS,
}
WATCH_PERIOD = 0.25               # s, lockstep command watchdog
WATCH_LATE = 1.0                  # s, a watchdog check later than this restarts the wait


class PlantNode(HalfevNode):
    node_name = "plant"
    schema_name = "plant"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("plant", PLANT_NODE_PARAMS, **kwargs)
        self.wait_for_ready = declare_wait_for_ready(self)
        self.external_roles = declare_external_roles(self)
        self.started = False
        self.paused = False
        self.start: StartHandshake | None = None
        # called with the plant after each speed-loop tick's topics went out (a re-run's
        # recorded parameter changes, graph.changes); sim time [ns] of that tick's /clock
        self.on_speed_tick = None
        self.speed_tick_ns = 0

    def configure(self) -> None:
        v = self.values
        self.scenario = Scenario.load(v["scenario"])
        self.plant = Plant(v)
        y0, _, _ = initial_conditions(v, self.scenario, v["steady_start"])
        self.plant.y[:] = y0
        self.ratio = loop_ratio(v)
        duration = v["duration"] or self.scenario.duration
        self.n_ticks = int(round(duration / (self.ratio * self.plant.dt))) * self.ratio
        self.lockstep = v["mode"] == "lockstep"
        self.guard = InputGuard(self)
        self.guard.extra = self._diagnostics_extra
        self.faults = FaultSchedule(self.scenario.events, v["dc_voltage"])
        self.sensor = None            # faults.SensorFault while a sensor fault is active
        self.sensors = SensorPublishers(self, self.plant, v["publish_clock"])
        self.pub = self.sensors.pub
        self.fault_params = FaultParameters(self, self.faults)
        self.fault_params.apply(v)
        self.limits = (v["wheel_radius"], v["divergence_current"], v["divergence_speed"])
        self.tick = 0
        self.gates_in = np.zeros(N_GATES)
        self.open_gates = np.zeros(N_GATES)
        self.paced = None if self.lockstep else PacedLoop(self)
        self.started = False
        self.paused = False
        self._held: tuple[int] | None = None   # lockstep pause: the held tick's (Hall code,)
        self.wall_start: float | None = None
        self.pins = ProducerPins(self, self.lockstep, self.guard)
        # {topic: subscription} of the commands read here (the start waits for their matches)
        self.sub = {"gates": self.pins.subscribe(Float64MultiArray, "gates", self.on_gates)}
        # a user's commutation node: duty (its tick's input, from current_pi) is read here
        # too, only for its source times (no gates of tick n is older than the n-th duty)
        self.duty_floor = self.lockstep and "commutation" in self.external_roles
        if self.duty_floor:
            self.sub["duty"] = self.pins.subscribe(Float64, "duty", lambda _data: None)
        self.start = None

    def activate(self) -> None:
        """First time: the start handshake, then the run; later: resume the paused run."""
        self.paused = False
        if not self.started:
            self.start = StartHandshake(self, self._begin)
            return
        self.get_logger().info(f"run resumed at tick {self.tick}")
        if self.paced is not None:
            self.paced.resume(self.now_steady())
        elif self._held is not None:
            code, = self._held
            self._held = None
            self.publish_tick(code)

    def answers_allowed(self, topic: str) -> int | None:
        """Conformance of a user's commutation node (:class:`halfev_ros.nodes.pinning.
        ProducerPins`): ``gates`` allowed so far, one per tick published."""
        return self.tick + 1 if topic == "gates" else None

    def answer_output(self, topic: str) -> str | None:
        """The method that begins a tick (publishes its sensors): a gates message sent before
        it cannot answer that tick (the second-answer time rule without ``duty``)."""
        return "publish_tick" if topic == "gates" else None

    def answer_floor(self, topic: str) -> str | None:
        """With a user's commutation node: no gates of tick n is older than the n-th duty."""
        return "duty" if topic == "gates" and self.duty_floor else None

    def deactivate(self) -> None:
        """Pause: no further tick (a start handshake still waiting is dropped)."""
        self.paused = True
        if not self.started:
            if self.start is not None:
                self.start.cancel()
                self.start = None
            return
        self.get_logger().info(f"run paused at tick {self.tick}")
        if self.paced is not None:
            self.paced.pause()

    def warm_up(self) -> None:
        """Compile (or load) the kernel before the run, on a copy of the state."""
        p = self.plant
        K.advance(p.y.copy(), p.p, p.env, self.open_gates, 0.0, p.dt)
        K.evaluate(p.y.copy(), p.p, p.env, np.zeros_like(p.aux))
        p.hall()

    @property
    def gates(self) -> npt.NDArray[np.float64]:
        """Paced: the latest accepted six switch duties (applied from the next tick on)."""
        return self.paced.gates if self.paced is not None else self.open_gates

    @property
    def gates_tick(self) -> int:
        """Paced: the tick of the latest gates (-1: none yet)."""
        return self.paced.gates_tick if self.paced is not None else -1

    @property
    def failsafe_ticks(self) -> int:
        """Paced: ticks run with all switches open for want of gates."""
        return self.paced.failsafe_ticks if self.paced is not None else 0

    @property
    def sim_time(self) -> float:
        """The sim time of the current tick [s]."""
        return self.plant.time

    def sim_stamp(self) -> Any:
        """The sim time of the current tick as a ``builtin_interfaces/Time`` (the stamp of
        the plant's ``/diagnostics``, the clock of ``/clock``)."""
        from builtin_interfaces.msg import Time
        ns = int(self.plant.time_ns)
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    # ---- one tick's sensors ------------------------------------------------------------
    def publish_tick(self, code: int | None = None) -> bool:
        """Publish the sensors of the current tick (and the speed-loop topics on its ticks);
        False if the state diverged (the run is stopped, nothing published).

        ``code`` is the Hall code at the current state when the caller has it already.
        """
        if self.tick % self.ratio == 0 and not self._speed_loop_tick():
            return False
        if self.sensor is None:
            self.sensors.current_loop(self.plant.hall_code() if code is None else code)
        else:
            self.sensors.faulted_current_loop(self.sensor)
        return True

    def _speed_loop_tick(self):
        """Check the state, update faults and environment, publish the speed-loop topics."""
        p, k = self.plant, self.tick
        t = p.time_ns / 1e9
        bad = check_state(p.y, *self.limits)
        if bad is not None:
            self.fail(f"numerical divergence at tick {k} (t = {t:.6f} s, integration_step "
                      f"{self.values['integration_step']:g} s): {bad}; state [ia, ib, ic, theta, "
                      f"w, V, x] = {p.y[:K.Y_X + 1].tolist()}; nothing published for this tick "
                      "(try a smaller integration_step)")
            return False
        road, slope, wind, load = self.scenario.environment(t)
        vdc = None
        if not self.faults.idle:
            changes = self.faults.update(t, p.y[K.Y_X], p.hall_code)
            if changes:
                # the active faults go out on /diagnostics too, now: a fault shorter than
                # the status period would otherwise never show there
                self.guard.publish_diagnostics(force=True)
                self.fault_params.announce(changes)
            road = self.faults.road or road
            vdc = self.faults.vdc
            self.sensor = self.faults.sensor
        p.set_environment(road, slope, wind, load, vdc)
        values = p.state_values()
        if self.paced is not None:
            self.paced.round_trip.probe(k)
        self.speed_tick_ns = p.time_ns
        self.sensors.speed_loop(values)
        if self.on_speed_tick is not None:
            self.on_speed_tick(self)
        return True

    # ---- parameters and diagnostics -----------------------------------------------------
    def on_values_changed(self, values: Mapping[str, Any]) -> None:
        self.pins.update_validity()
        if self.paced is not None:
            self.paced.set_rate(values["rate"], self.started)
        self.fault_params.apply(values)

    def _diagnostics_extra(self):
        """Plant fields of ``/diagnostics``: the tick, sim time [s] and real-time factor of
        the run so far, the active faults (every one, in start order: names, and each one's
        kind), paced round-trip latency, overruns, fail-safe ticks."""
        active = self.faults.active()
        out = {"tick": self.tick, "sim_time": self.plant.time,
               "active_fault_count": len(active),
               "active_faults": [lv.event.name for lv in active],
               "active_fault_kinds": [lv.event.kind for lv in active]}
        if self.started and self.wall_start is not None:
            wall = self.now_steady() - self.wall_start
            out["real_time_factor"] = self.plant.time / wall if wall > 0 else 0.0
        if self.paced is not None and self.started:
            out.update(self.paced.diagnostics())
        return out

    # ---- the run ------------------------------------------------------------------------
    def _begin(self, now: float) -> None:
        """The graph is connected: start the run (lockstep: publish tick 0)."""
        self.started = True
        self.wall_start = now
        self.get_logger().info(f"starting {self.values['mode']} run: {self.n_ticks} ticks "
                               f"({self.n_ticks * self.plant.dt:.3f} s of sim time), scenario "
                               f"{self.scenario.name}")
        if self.lockstep:
            self._watch_tick, self._watch_checked, self._last_gates_wall = self.tick, now, now
            self.create_timer(WATCH_PERIOD, self._watch_commands, clock=self.steady_clock)
            self.publish_tick()
        elif self.paced is not None:
            self.paced.start(now)

    def on_gates(self, data: bytes) -> None:
        """A ``gates`` message: the answer of tick k (lockstep), or the latest (paced)."""
        if self.paced is not None:   # paced
            self.paced.on_gates(self._checked_gates(data))
            return
        if self.finished:
            return  # the run ended or was halted: late commands are ignored
        if not self.started:
            self.guard.reject("gates", "received outside a lockstep run")
            return
        if self.paused:   # the one extra check per tick: a pause holds the next tick back
            self._gates_while_paused(data)
            return
        code = self._advance(data)
        if code is not False:
            self.publish_tick(code)

    def _advance(self, data):
        """One tick under the gates ``data``: the new Hall code (None from the checked path),
        or False when that was the run's last tick (finished).

        One compiled call checks the duties, advances and reads the Hall sensors; unsafe or
        differently laid out messages take the checked path (rejected: all switches open)."""
        duties = gates_from_bytes(data)
        code = -3 if duties is None else self.plant.tick_duties(duties)
        if code < 0:
            self.plant.tick(self._checked_gates(data))
            code = None
        self.tick += 1
        if self.tick >= self.n_ticks:
            self.finish()
            return False
        return code

    def _gates_while_paused(self, data):
        """Paused: the gates of the tick in flight advance the plant; the next tick is held
        until the plant is activated again. Gates with no tick out are rejected."""
        if self._held is not None:
            self.guard.reject("gates", "received while the run is paused (no tick out)")
            return
        code = self._advance(data)
        if code is not False:
            self._held = (code,)

    def _checked_gates(self, data):
        """The tick's six duties, or all switches open (counted, reported) if they are unsafe."""
        d = float64_array_data(data, N_GATES)
        problem = "malformed message" if d is None else gates_problem(d)
        if problem is not None:
            self.guard.reject("gates", problem + ": all switches opened")
            return self.open_gates
        g = self.gates_in
        g[:] = d
        return g

    def _watch_commands(self):
        if self.finished:
            return
        # no per-tick clock reading: a changed tick count since the last check is progress, and a
        # late check (the executor was busy elsewhere) restarts the wait
        now = self.now_steady()
        late = now - self._watch_checked > WATCH_LATE
        self._watch_checked = now
        if self.tick != self._watch_tick or late or self._held is not None:   # or paused
            self._watch_tick = self.tick
            self._last_gates_wall = now
            return
        if now - self._last_gates_wall > self.values["command_timeout"]:
            self.fail(f"lockstep: no 'gates' message from node 'commutation' for tick {self.tick} "
                      f"within {self.values['command_timeout']:g} s (upstream: duty from "
                      "current_pi, current_ref from speed_pi, speed_ref from driver)")

    def finish(self) -> None:
        """The last tick ran: publish the end's plant_state, log the run's figures and stop."""
        # the environment stays the last tick's (as the offline runner's final row)
        self.sensors.final_state(self.plant.state_values())
        wall = self.now_steady() - (self.wall_start or self.now_steady())
        sim = self.tick * self.plant.dt
        extra = ""
        if self.paced is not None:
            extra = (f", {self.paced.overruns} overrun ticks, {self.paced.failsafe_ticks} "
                     "fail-safe ticks")
        rtf = sim / wall if wall > 0 else float("inf")
        self.get_logger().info(f"run complete: {sim:.3f} s of sim time in {wall:.2f} s wall "
                               f"(real-time factor {rtf:.3f}){extra}")
        level, text = self.paced.failsafe_verdict(self.tick) if self.paced else (0, "")
        if level == 2:
            self.fail("paced: " + text)
            return
        if level == 1:
            self.get_logger().warning("paced: " + text)
        self.stop(0)


def main(args: Sequence[str] | None = None) -> int:
    return main_for(PlantNode, args)

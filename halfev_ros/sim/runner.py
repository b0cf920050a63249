# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Offline runner: the plant and the cascade closed in one process, no middleware.

The same model and controllers at the same rates as the node graph (current
loop 10 kHz, speed loop 1 kHz by default): per speed-loop tick it samples the
scenario's environment, evaluates the plant outputs, the driver's speed
reference and the speed PI, then runs the current-loop ticks in compiled code
(see :mod:`halfev_ros.model.offline`). ``halfev-sim`` (:mod:`halfev_ros.tools.sim`)
is its command line; the node graph is checked against it.
"""

import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from halfev_ros.config.params import Config, ConfigError, loop_ratio
from halfev_ros.config.scenario import Scenario
from halfev_ros.contract import PLANT_STATE_LABELS
from halfev_ros.laws import hall_of_code, laws_of, new_law, role_law_params
from halfev_ros.model.control.commutation import (
    N_OVERLAP_STATE,
    decode_gates,
    overlap_gates,
    overlap_parameters,
)
from halfev_ros.model.control.pi import current_controller, current_pi_sample
from halfev_ros.model.control.speed import SpeedLoop, feedforward_gain
from halfev_ros.model.control.traction import TractionControl
from halfev_ros.model.faults import DivergenceError, FaultSchedule
from halfev_ros.model.offline import (
    N_GATES,
    Bounds,
    CurrentRecord,
    PiArrays,
    SpeedArrays,
    SpeedRecord,
    TractionArrays,
    check_state,
    plant_arrays,
    run_current_ticks,
    run_speed_ticks,
)
from halfev_ros.model.plant import kernel as K
from halfev_ros.model.plant.layout import AUX_FZ_FRONT, AUX_SLIP, AUX_TIRE_FORCE, N_PHASES
from halfev_ros.model.plant.system import Plant, initial_conditions

COL = {name: i for i, name in enumerate(PLANT_STATE_LABELS)}
F64 = npt.NDArray[np.float64]


class CurrentSignals(NamedTuple):
    """A run's current-loop signals, one row per current tick."""
    t: F64                          # s
    hall: npt.NDArray[np.int64]     # packed Hall codes
    currents: F64                   # A, [ia, ib, ic]
    duty: F64
    gates: F64                      # [S1, S2, S3, S1', S2', S3']


@dataclass
class Result:
    """Trajectory of one run. Speed-loop arrays have one row per speed tick (time ``t``)."""
    scenario: Scenario
    config: Config
    t: F64                              # s, speed-loop tick times
    state: F64                          # plant_state values per speed tick
    speed_ref: F64                      # m/s
    current_ref: F64                    # A, the speed PI's
    energy: dict[str, float]            # J, integrals at the end of the run
    y_final: F64
    current_t: F64 | None = None        # s, current-loop tick times
    hall: npt.NDArray[np.int64] | None = None   # packed Hall codes
    currents: F64 | None = None         # A, [ia, ib, ic] per current tick
    duty: F64 | None = None
    gates: F64 | None = None
    wall_time: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)
    labels: tuple[str, ...] = PLANT_STATE_LABELS  # names of the state columns
    traction_ref: F64 | None = None     # A, the traction control's (when enabled)
    # plant_state values at the end of the run (time ``duration``): the last speed-loop
    # period's means (dc_power, ...), which no tick row holds; the plant publishes it last
    final_state: F64 | None = None

    def current_signals(self) -> CurrentSignals | None:
        """(current_t, hall, currents, duty, gates) when the run kept the current-loop
        signals (``record_current``), else None."""
        if (self.current_t is None or self.hall is None or self.currents is None
                or self.duty is None or self.gates is None):
            return None
        return CurrentSignals(self.current_t, self.hall, self.currents, self.duty, self.gates)

    @property
    def published_state(self) -> F64:
        """The plant_state rows the plant publishes (and a bag holds): every speed tick's and,
        when the run has one, the end-of-run row."""
        if self.final_state is None:
            return self.state
        return np.vstack([self.state, self.final_state[None, :]])

    def column(self, name: str) -> F64:
        """The plant_state column ``name`` (one value per speed tick)."""
        if self.labels is PLANT_STATE_LABELS:
            return self.state[:, COL[name]]
        return self.state[:, self.labels.index(name)]

    @property
    def duration(self) -> float:
        """Sim time [s] the run covers (its speed ticks' span plus one period)."""
        return self.t[-1] + (self.t[1] - self.t[0] if len(self.t) > 1 else 0.0)


def speed_pi_values(config: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The speed_pi parameters of ``config`` with the feedforward gain resolved
    (``speed.feedforward_gain``), as the graph passes them to the node."""
    values = dict(config["speed_pi"])
    values["feedforward_gain"] = feedforward_gain(values, config["plant"])
    return values


def traction_values(config: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The traction parameters of ``config`` with the plant's tire model (the estimated
    target's curve), as the graph passes them to the node."""
    values = dict(config["traction"])
    values["tire_model"] = config["plant"]["tire_model"]
    return values


class _Recording:
    """The arrays a run fills: one row per speed tick, and per current tick when ``record``."""

    def __init__(self, n_speed, n_ratio, n_labels, record):
        n_cur = n_speed * n_ratio if record else 1
        self.record = record
        self.state = np.zeros((n_speed, n_labels))
        self.speed_ref = np.zeros(n_speed)
        self.current_ref = np.zeros(n_speed)
        self.traction_ref = np.zeros(n_speed)
        self.hall = np.zeros(n_cur, dtype=np.int64)
        self.currents = np.zeros((n_cur, N_PHASES))
        self.duty = np.zeros(n_cur)
        self.gates = np.zeros((n_cur, N_GATES))
        # the compiled calls' views of the same arrays
        self.current = CurrentRecord(self.hall, self.currents, self.duty, self.gates, record)
        self.speed = SpeedRecord(self.speed_ref, self.state, self.current_ref, self.traction_ref)


class _Loop:
    """The plant and the cascade of one run, advanced speed tick by speed tick."""

    def __init__(self, config, scenario, controller=None):
        vals = config["plant"]
        self.config, self.vals = config, vals
        self.scenario = scenario
        self.n_ratio = loop_ratio(vals)
        self.plant = Plant(vals)
        self.period_ns = self.plant.period_ns
        self.speed_dt = self.n_ratio * self.period_ns / 1e9
        self.y0, self.i0, self.u0 = initial_conditions(vals, scenario,
                                                        config["speed_pi"]["feedback"])
        self.plant.y[:] = self.y0
        self.speed = SpeedLoop(speed_pi_values(config), self.speed_dt, vals["wheel_radius"])
        self.spi = self.speed.pi
        tc = traction_values(config)
        self.traction = (TractionControl(tc, self.speed_dt, vals["wheel_radius"])
                         if tc["enabled"] else None)
        # disabled: unused vectors of the compiled call
        self._tc = self.traction or TractionControl(tc, self.speed_dt, vals["wheel_radius"])
        self.cpi = current_controller(config["current_pi"], self.period_ns / 1e9)
        # the integrators start at the steady state of the scenario's start (as halfev-launch
        # sets them)
        self.spi.reset(self.i0)
        self.cpi.reset(self.u0)
        # laws of the user's (halfev_ros.laws) in place of the built-in ones
        self.laws = self._new_laws(laws_of(controller))
        self.speed_law = self.laws.get("speed_pi")
        self.traction_law = self.laws.get("traction")
        self.driver_law = self.laws.get("driver")
        self.current_law = self.laws.get("current_pi")
        self.commutation_law = self.laws.get("commutation")
        self.radius = vals["wheel_radius"]
        # scheduled faults (scenario events), sampled per speed tick exactly as the plant node
        self.faults = FaultSchedule(scenario.events, vals["dc_voltage"])
        self.max_current, self.max_speed = vals["divergence_current"], vals["divergence_speed"]
        self.sensor = None
        self.vdc = None
        # overlapping commutation (commutation.overlap) on the plant's machine constants, its
        # state zero at the first tick as in the commutation node
        # (op, os) of the compiled calls, or (None, None): the six-step decoder, compiled
        # without the law
        self.law: tuple[F64, F64] | tuple[None, None] = (None, None)
        if config["commutation"]["overlap"]:
            self.law = (overlap_parameters(vals["emf_constant"], vals["phase_resistance"],
                                           vals["phase_inductance"], vals["pole_pairs"],
                                           self.period_ns / 1e9, vals["dc_voltage"]),
                        np.zeros(N_OVERLAP_STATE))
        # the argument groups of the compiled calls (views of the arrays above; the plant's
        # are taken at each call: its environment vector changes)
        self.cpi_arrays = PiArrays(self.cpi.state, self.cpi.p)
        self.speed_arrays = SpeedArrays(PiArrays(self.spi.state, self.spi.p), self.speed.sp,
                                        self.speed.state)
        self.traction_arrays = TractionArrays(self.traction is not None,
                                              PiArrays(self._tc.pi.state, self._tc.pi.p),
                                              self._tc.tp)
        self.bounds = Bounds(self.radius, self.max_current, self.max_speed)

    def _new_laws(self, classes):
        """{role: laws.Law} of the user's law classes, reset with their params."""
        if "traction" in classes and self.traction is None:
            raise ConfigError("controller traction=...: traction is off in this run "
                              "(set traction.enabled=true)")
        return {role: new_law(cls, role_law_params(role, self.config, self.scenario), role)
                for role, cls in classes.items()}

    def tick_time(self, j):
        """Sim time [s] of speed tick ``j``."""
        return (j * self.n_ratio * self.period_ns) / 1e9

    def set_environment(self, t_s):
        """The scenario's environment at ``t_s`` [s], with the faults active then."""
        plant, faults = self.plant, self.faults
        road, slope, wind, load = self.scenario.environment(t_s)
        if not faults.idle:
            faults.update(t_s, plant.y[K.Y_X], plant.hall_code)
            road = faults.road or road
            self.vdc = faults.vdc
            self.sensor = faults.sensor
        plant.set_environment(road, slope, wind, load, self.vdc)

    def run_compiled(self, j, j_end, rec):
        """No faults: the speed ticks from ``j`` up to the next segment start (or ``j_end``)
        in one compiled call, the driver's references one scenario call per speed tick;
        returns the next speed tick."""
        plant, scenario = self.plant, self.scenario
        segment = scenario.segment_index(self.tick_time(j))
        jj = j
        while jj < j_end:
            t_j = self.tick_time(jj)
            if jj > j and scenario.segment_index(t_j) != segment:
                break
            rec.speed_ref[jj] = scenario.speed_ref(t_j)
            jj += 1
        bad_at = run_speed_ticks(plant_arrays(plant), self.speed_arrays, self.traction_arrays,
                                 self.cpi_arrays, (j, jj), self.n_ratio, self.period_ns,
                                 rec.speed, rec.current, self.bounds, *self.law)
        if bad_at >= 0:
            jj = bad_at + 1
        plant.tick_index = jj * self.n_ratio
        return jj

    def run_tick(self, j, rec):
        """One speed tick from Python (faults scheduled, or laws of the user's); returns the
        next speed tick."""
        plant, n = self.plant, self.n_ratio
        k0 = j * n
        t_s = self.tick_time(j)
        row = rec.state[j] = plant.state_values()
        if self.driver_law is not None:   # what the graph's driver reads on wheel_state
            pos, vel, eff = plant.wheel_joint_state()
            v_ref = self.driver_law.step({"time": t_s, "position": tuple(pos),
                                          "velocity": tuple(vel), "effort": tuple(eff)})
        else:
            v_ref = self.scenario.speed_ref(t_s)
        rec.speed_ref[j] = v_ref
        w, v = plant.y[K.Y_W], plant.y[K.Y_V]
        limited = self.traction is not None
        if self.speed_law is not None:   # the same values the graph's speed_pi node receives
            i_ref = self.speed_law.step({"speed_ref": v_ref, "vehicle_speed": float(v),
                                         "wheel_speed": float(w)})
        elif limited:   # the speed PI integrates what traction passed
            i_ref = self.speed.demand(v_ref, w, v)
        else:
            i_ref = self.speed.update(v_ref, w, v)
        rec.current_ref[j] = i_ref
        if self.traction_law is not None:
            i_ref = self.traction_law.step({"current_ref": i_ref, "wheel_speed": float(w),
                                            "vehicle_speed": float(v)})
        elif self.traction is not None:
            i_ref = self.traction.update(i_ref, w, v, row[AUX_SLIP], row[AUX_TIRE_FORCE],
                                         row[AUX_FZ_FRONT])
        if limited:
            rec.traction_ref[j] = i_ref
            if self.speed_law is None:
                self.speed.settle(i_ref)
        if self.current_law is not None or self.commutation_law is not None:
            _law_current_ticks(self, i_ref, k0, rec)
        elif self.sensor is None:
            run_current_ticks(plant_arrays(plant), self.cpi_arrays, i_ref, k0, n, self.period_ns,
                              rec.current, k0 if rec.record else 0, *self.law)
        else:
            _faulted_current_ticks(self, i_ref, k0, rec)
        plant.tick_index = (j + 1) * n
        return j + 1

    def check_bounds(self):
        """:class:`DivergenceError` when the plant state left its physical bounds."""
        y = self.plant.y
        bad = check_state(y, self.radius, self.max_current, self.max_speed)
        if bad is not None:
            k = self.plant.tick_index
            raise DivergenceError(
                f"plant state diverged at tick {k} (t = {k * self.period_ns / 1e9:.6f} s, "
                f"integration_step {self.vals['integration_step']:g} s): {bad}; "
                f"state [ia, ib, ic, theta, w, V, x] = {y[K.Y_IA:K.Y_X + 1].tolist()}")


def run(config: Config, scenario: Scenario, duration: float | None = None,
        record_current: bool = True, progress: Callable[[float, int], object] | None = None,
        controller: type | Mapping[str, type] | None = None) -> Result:
    """Simulate ``scenario`` with ``config``; returns a :class:`Result`.

    :param duration: sim time [s], default the scenario's duration
    :param record_current: keep the current-loop signals (hall, currents, duty, gates)
    :param progress: optional callable(t, result_so_far_index) called about 10 times
    :param controller: a speed_pi law class (:mod:`halfev_ros.laws`), or
        {role: class} (any role of contract.ROLES), in place of the built-in laws; such a run
        goes tick by tick from Python (slower: the current loop too with a current_pi or
        commutation law); without one the compiled path is untouched
    """
    loop = _Loop(config, scenario, controller)
    total = scenario.duration if duration is None else duration
    n_speed = int(round(total / loop.speed_dt))
    labels = loop.plant.state_labels
    rec = _Recording(n_speed, loop.n_ratio, len(labels), record_current)
    wall0 = time.perf_counter()
    every = max(n_speed // 10, 1)
    j = 0
    while j < n_speed:
        t_s = loop.tick_time(j)
        if progress is not None and j % every == 0:
            progress(t_s, j)
        loop.set_environment(t_s)
        if loop.faults.idle and not loop.laws:
            j = loop.run_compiled(j, min(n_speed, (j // every + 1) * every), rec)
        else:
            j = loop.run_tick(j, rec)
        loop.check_bounds()
    wall = time.perf_counter() - wall0
    res = _result(loop, rec, n_speed, labels, wall)
    # the environment stays the last tick's, as in the plant node's final plant_state
    res.final_state = loop.plant.state_values().copy()
    return res


def _result(loop, rec, n_speed, labels, wall):
    """The :class:`Result` of a finished run."""
    y, period_ns = loop.plant.y, loop.period_ns
    t = np.arange(n_speed) * (loop.n_ratio * period_ns) / 1e9
    energy = {name: float(y[K.E_DC + i]) for i, name in enumerate(K.ENERGY_NAMES)}
    res = Result(loop.scenario, loop.config, t, rec.state, rec.speed_ref, rec.current_ref, energy,
                 y.copy(), wall_time=wall, labels=labels,
                 traction_ref=rec.traction_ref if loop.traction is not None else None)
    if rec.record:
        res.current_t = np.arange(n_speed * loop.n_ratio) * period_ns / 1e9
        res.hall, res.currents, res.duty, res.gates = rec.hall, rec.currents, rec.duty, rec.gates
    res.meta = {"y0": loop.y0, "speed_integral0": loop.i0, "current_integral0": loop.u0,
                "faults": loop.faults.log}
    return res


def _faulted_current_ticks(loop, i_ref, k0, rec):
    """The current-loop ticks of one speed tick while a sensor fault is active.

    The same compiled functions as :func:`run_current_ticks`, called from
    Python in the node graph's order, on the values the faulted sensors report
    (so a lockstep graph run with the same faults matches bit for bit).
    Recorded Hall codes and currents are the reported ones; with ``op`` and ``os``
    the overlap law commutes on them too, as the commutation node does.
    """
    plant, cpi, sensor, (op, os) = loop.plant, loop.cpi, loop.sensor, loop.law
    hall, cur, duty, gates = rec.hall, rec.currents, rec.duty, rec.gates
    y, p, env = plant.y, plant.p, plant.env
    g = np.empty(N_GATES)
    period_ns = loop.period_ns
    dt = period_ns / 1e9
    for jj in range(loop.n_ratio):
        k = k0 + jj
        code = sensor.code(K.sensor_hall(y, p))
        ia, ib, ic = sensor.currents(y[K.Y_IA], y[K.Y_IB], y[K.Y_IC])
        u = current_pi_sample(cpi.state, cpi.p, code, ia, ib, ic, i_ref)
        if op is None:
            decode_gates(code, u, g)
        else:
            overlap_gates(code, u, ia, ib, ic, g, op, os)
        if rec.record:
            hall[k] = code
            cur[k, 0] = ia
            cur[k, 1] = ib
            cur[k, 2] = ic
            duty[k] = u
            gates[k] = g
        K.advance(y, p, env, g, (k * period_ns) / 1e9, dt)


def _law_current_ticks(loop, i_ref, k0, rec):
    """The current-loop ticks of one speed tick with a current_pi and/or commutation law of
    the user's, from Python: per tick the Hall bits and phase currents the plant publishes
    (the faulted sensors' while a sensor fault is active), the duty, the gates and the plant
    advanced under them, in the node graph's order (so the lockstep graph matches)."""
    plant, cpi, sensor, record = loop.plant, loop.cpi, loop.sensor, rec.record
    current_law, commutation_law = loop.current_law, loop.commutation_law
    op, os = loop.law
    y, p, env = plant.y, plant.p, plant.env
    g = np.empty(N_GATES)
    period_ns = loop.period_ns
    dt = period_ns / 1e9
    for k in range(k0, k0 + loop.n_ratio):
        code = K.sensor_hall(y, p)
        if sensor is None:
            ia, ib, ic = float(y[K.Y_IA]), float(y[K.Y_IB]), float(y[K.Y_IC])
        else:
            code = sensor.code(code)
            ia, ib, ic = (float(x) for x in sensor.currents(y[K.Y_IA], y[K.Y_IB], y[K.Y_IC]))
        bits, code = hall_of_code(code)
        if current_law is not None:
            u = current_law.step({"hall": bits, "hall_code": code,
                                  "phase_currents": (ia, ib, ic), "current_ref": i_ref})
        else:
            u = current_pi_sample(cpi.state, cpi.p, code, ia, ib, ic, i_ref)
        if commutation_law is not None:
            inputs = {"hall": bits, "hall_code": code, "duty": u}
            if op is not None:   # the overlap law's input
                inputs["phase_currents"] = (ia, ib, ic)
            g[:] = commutation_law.step(inputs)
        elif op is None:
            decode_gates(code, u, g)
        else:
            overlap_gates(code, u, ia, ib, ic, g, op, os)
        if record:
            rec.hall[k], rec.currents[k] = code, (ia, ib, ic)
            rec.duty[k], rec.gates[k] = u, g
        K.advance(y, p, env, g, (k * period_ns) / 1e9, dt)


def write_npz(res: Result, path: str | os.PathLike[str], *, current_loop: bool = True) -> None:
    """The arrays of ``res`` as an ``.npz`` file at ``path`` (``current_loop`` False: without
    the current-loop signals even when the run kept them).

    Compressed only with the current-loop signals (hall codes and gates shrink several
    times); the speed-loop float64 arrays alone shrink by under 30 % at ten times the write
    time (paper_2022: 15.0 MB in 0.05 s against 10.6 MB in 0.6 s).
    """
    arrays: dict[str, npt.NDArray[Any]] = {
        "t": res.t, "plant_state": res.state, "speed_ref": res.speed_ref,
        "current_ref": res.current_ref, "plant_state_labels": np.array(res.labels)}
    signals = res.current_signals() if current_loop else None
    if signals is not None:
        arrays.update(current_t=signals.t, hall=signals.hall.astype(np.uint8),
                      phase_currents=signals.currents, duty=signals.duty, gates=signals.gates)
        np.savez_compressed(path, **arrays)  # type: ignore[arg-type]  # numpy's stub: allow_pickle
    else:
        np.savez(path, **arrays)  # type: ignore[arg-type]  # numpy's stub: allow_pickle

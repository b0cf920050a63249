"""Offline runner: the plant and the cascade closed in one process, no middleware.

The same model and controllers at the same rates as the node graph (current
loop 10 kHz, speed loop 1 kHz by default): per speed-loop tick it samples the
scenario's environment, evaluates the plant outputs, the driver's speed
reference and the speed PI, then runs the current-loop ticks in compiled code
(see :mod:`halfev_ros.model.offline`). ``halfev-sim`` (:mod:`halfev_ros.tools.sim`)
is its command line; the node graph is checked against it.
"""

from dataclasses import dataclass, field
import time

import numpy as np

from halfev_ros.contract import PLANT_STATE_LABELS
from halfev_ros.config.faults import DivergenceError, FaultSchedule, check_state
from halfev_ros.config.params import loop_ratio
from halfev_ros.config.scenario import Scenario
from halfev_ros.model.plant import kernel as K
from halfev_ros.model.control.commutation import decode_gates
from halfev_ros.model.control.pi import current_controller, current_pi_sample, speed_controller
from halfev_ros.model.offline import run_current_ticks, run_speed_ticks
from halfev_ros.model.plant.system import Plant, steady_state

COL = {name: i for i, name in enumerate(PLANT_STATE_LABELS)}


@dataclass
class Result:
    """Trajectory of one run. Speed-loop arrays have one row per speed tick (time ``t``)."""
    scenario: Scenario
    config: object
    t: np.ndarray                       # s, speed-loop tick times
    state: np.ndarray                   # plant_state values per speed tick
    speed_ref: np.ndarray               # m/s
    current_ref: np.ndarray             # A
    energy: dict                        # J, integrals at the end of the run
    y_final: np.ndarray
    current_t: np.ndarray = None        # s, current-loop tick times
    hall: np.ndarray = None             # packed Hall codes
    currents: np.ndarray = None         # A, [ia, ib, ic] per current tick
    duty: np.ndarray = None
    gates: np.ndarray = None
    wall_time: float = 0.0
    meta: dict = field(default_factory=dict)
    labels: tuple = PLANT_STATE_LABELS  # names of the state columns (Plant.state_labels)

    def column(self, name):
        if self.labels is PLANT_STATE_LABELS:
            return self.state[:, COL[name]]
        return self.state[:, self.labels.index(name)]

    @property
    def duration(self):
        return self.t[-1] + (self.t[1] - self.t[0] if len(self.t) > 1 else 0.0)


def initial_conditions(plant, scenario):
    """(state vector, speed-PI integral, current-PI integral) for the scenario's start.

    "Steady motion at V*" means the cascade's own equilibrium: the speed loop
    holds the wheel at ``w = V*/r``, so the vehicle runs at ``V*(1 - slip)``
    (traction). The vehicle speed is found by a fixed-point iteration on the
    steady state (converges in a few steps: the slip barely changes).

    :param plant: validated ``plant`` parameters
    """
    road, slope, wind, load = scenario.initial_environment()
    v_star = scenario.initial_speed
    if v_star <= 0:
        return np.zeros(K.NY), 0.0, 0.0
    if plant["vehicle_layout"] == "motor_bench":
        return steady_state(plant, v_star, road, slope, wind, load)
    w_target = v_star / plant["wheel_radius"]
    v = v_star
    for _ in range(20):
        y0, i0, u0 = steady_state(plant, v, road, slope, wind, load)
        ratio = w_target / y0[K.Y_W]
        if abs(ratio - 1.0) < 1e-13:
            break
        v *= ratio
    return y0, i0, u0


def run(config, scenario, duration=None, record_current=True, progress=None):
    """Simulate ``scenario`` with ``config``; returns a :class:`Result`.

    :param duration: sim time [s], default the scenario's duration
    :param record_current: keep the current-loop signals (hall, currents, duty, gates)
    :param progress: optional callable(t, result_so_far_index) called about 10 times
    """
    vals = config["plant"]
    n_ratio = loop_ratio(vals)
    plant = Plant(vals)
    period_ns = plant.period_ns
    speed_dt = n_ratio * period_ns / 1e9
    y0, i0, u0 = initial_conditions(vals, scenario)
    plant.y[:] = y0
    spi = speed_controller(config["speed_pi"], speed_dt)
    cpi = current_controller(config["current_pi"], period_ns / 1e9)
    # the integrators start at the steady state of the scenario's start (as halfev-launch sets them)
    spi.reset(i0)
    cpi.reset(u0)
    total = scenario.duration if duration is None else duration
    n_speed = int(round(total / speed_dt))
    n_cur = n_speed * n_ratio
    t = np.arange(n_speed) * (n_ratio * period_ns) / 1e9
    labels = plant.state_labels
    state = np.zeros((n_speed, len(labels)))
    vref = np.zeros(n_speed)
    iref = np.zeros(n_speed)
    rec = record_current
    hall = np.zeros(n_cur if rec else 1, dtype=np.int64)
    cur = np.zeros((n_cur if rec else 1, 3))
    duty = np.zeros(n_cur if rec else 1)
    gates = np.zeros((n_cur if rec else 1, 6))
    r = vals["wheel_radius"]
    # scheduled faults (scenario events), sampled per speed tick exactly as the plant node does
    faults = FaultSchedule(scenario.events, vals["dc_voltage"])
    max_i, max_v = vals["divergence_current"], vals["divergence_speed"]
    sensor = None
    vdc = None
    wall0 = time.perf_counter()
    every = max(n_speed // 10, 1)
    j = 0
    while j < n_speed:
        k0 = j * n_ratio
        t_s = (k0 * period_ns) / 1e9
        if progress is not None and j % every == 0:
            progress(t_s, j)
        road, slope, wind, load = scenario.environment(t_s)
        if not faults.idle:
            faults.update(t_s, plant.y[K.Y_X], plant.hall_code)
            road = faults.road or road
            vdc = faults.vdc
            sensor = faults.sensor
        plant.set_environment(road, slope, wind, load, vdc)
        if faults.idle:
            # no faults: the speed ticks up to the next segment (or progress report) in one compiled
            # call; the references are the driver's, one scenario call per speed tick
            segment = scenario.segment_index(t_s)
            j1 = min(n_speed, (j // every + 1) * every)
            jj = j
            while jj < j1:
                t_j = (jj * n_ratio * period_ns) / 1e9
                if jj > j and scenario.segment_index(t_j) != segment:
                    break
                vref[jj] = scenario.speed_ref(t_j)
                jj += 1
            bad_at = run_speed_ticks(plant.y, plant.p, plant.env, plant.aux, plant.dc_mark_ns, plant.dc_mark_energy,
                                     spi.state, spi.p, cpi.state, cpi.p, vref, r, j, jj, n_ratio, period_ns,
                                     state, iref, hall, cur, duty, gates, rec, max_i, max_v)
            if bad_at >= 0:
                jj = bad_at + 1
            plant.tick_index = jj * n_ratio
            j = jj
        else:
            state[j] = plant.state_values()
            v_ref = scenario.speed_ref(t_s)
            vref[j] = v_ref
            i_ref = spi.update(v_ref / r - plant.y[K.Y_W])
            iref[j] = i_ref
            if sensor is None:
                run_current_ticks(plant.y, plant.p, plant.env, cpi.state, cpi.p, i_ref, k0, n_ratio,
                                  period_ns, hall, cur, duty, gates, k0 if rec else 0, rec)
            else:
                _faulted_current_ticks(plant, cpi, sensor, i_ref, k0, n_ratio, period_ns, hall, cur, duty,
                                       gates, rec)
            j += 1
            plant.tick_index = j * n_ratio
        bad = check_state(plant.y, r, max_i, max_v)
        if bad is not None:
            k = plant.tick_index
            raise DivergenceError(f"plant state diverged at tick {k} (t = {k * period_ns / 1e9:.6f} s, "
                                  f"integration_step {vals['integration_step']:g} s): {bad}; "
                                  f"state [ia, ib, ic, theta, w, V, x] = {plant.y[:7].tolist()}")
    wall = time.perf_counter() - wall0
    energy = {name: float(plant.y[K.E_DC + i]) for i, name in enumerate(K.ENERGY_NAMES)}
    res = Result(scenario, config, t, state, vref, iref, energy, plant.y.copy(), wall_time=wall,
                 labels=labels)
    if rec:
        res.current_t = np.arange(n_cur) * period_ns / 1e9
        res.hall, res.currents, res.duty, res.gates = hall, cur, duty, gates
    res.meta = {"y0": y0, "speed_integral0": i0, "current_integral0": u0, "faults": faults.log}
    return res


def _faulted_current_ticks(plant, cpi, sensor, i_ref, k0, n, period_ns, hall, cur, duty, gates, rec):
    """The current-loop ticks of one speed tick while a sensor fault is active.

    The same compiled functions as :func:`run_current_ticks`, called from
    Python in the node graph's order, on the values the faulted sensors report
    (so a lockstep graph run with the same faults matches bit for bit).
    Recorded Hall codes and currents are the reported ones.
    """
    y, p, env = plant.y, plant.p, plant.env
    g = np.empty(6)
    dt = period_ns / 1e9
    for jj in range(n):
        k = k0 + jj
        code = sensor.code(K.sensor_hall(y, p))
        ia, ib, ic = sensor.currents(y[0], y[1], y[2])
        u = current_pi_sample(cpi.state, cpi.p, code, ia, ib, ic, i_ref)
        decode_gates(code, u, g)
        if rec:
            hall[k] = code
            cur[k, 0] = ia
            cur[k, 1] = ib
            cur[k, 2] = ic
            duty[k] = u
            gates[k] = g
        K.advance(y, p, env, g, (k * period_ns) / 1e9, dt)


def write_npz(res, path):
    arrays = {"t": res.t, "plant_state": res.state, "speed_ref": res.speed_ref,
              "current_ref": res.current_ref, "plant_state_labels": np.array(res.labels)}
    if res.currents is not None:
        arrays.update(current_t=res.current_t, hall=res.hall.astype(np.uint8), phase_currents=res.currents,
                      duty=res.duty, gates=res.gates)
    np.savez_compressed(path, **arrays)

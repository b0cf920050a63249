# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Plant assembly: parameter packing, environment vectors, steady state and the Plant object.

The equations are in docs/model.md (sec. 1-4 and 7; the state and outputs in sec. 8).

Sim time is counted in whole current-loop ticks; tick ``k`` starts at
``k*period_ns`` nanoseconds and the plant integrates over exactly one tick per
:meth:`Plant.tick`. The environment (road, slope, wind, DC voltage, load
torque) is sampled from the scenario at every speed-loop tick and held.
"""

import math

import numpy as np

from halfev_ros.model.control.commutation import HIGH_PHASE, LOW_PHASE, hall_bits
from halfev_ros.model.offline import speed_tick_values
from halfev_ros.model.plant import kernel as K
from halfev_ros.model.plant import layout as L
from halfev_ros.model.plant.chassis import aero_forces
from halfev_ros.model.plant.drivetrain import carrier_referred
from halfev_ros.model.plant.layout import PLANT_STATE_LABELS, THREE_WHEELER_STATE
from halfev_ros.model.plant.tire import TIRE_MODELS, peak, slip_for_force, tire_coefficients


def pack_params(vals):
    """Plant parameter vector for the kernel from the validated ``plant`` parameters.

    Layout three_wheeler: the motor constants, inertia and friction are packed
    referred to the differential carrier (:func:`.drivetrain.carrier_referred`),
    ``P_JW`` is the inertia of each wheel and ``P_GEAR`` the gear ratio.
    """
    p = np.zeros(L.NP)
    p[L.P_RS] = vals["phase_resistance"]
    p[L.P_LC] = vals["phase_inductance"]
    p[L.P_KE] = vals["emf_constant"]
    p[L.P_KT] = vals["torque_constant"] or vals["emf_constant"]
    p[L.P_POLES] = vals["pole_pairs"]
    p[L.P_J] = vals["wheel_inertia"]
    p[L.P_B] = vals["viscous_friction"]
    p[L.P_R] = vals["wheel_radius"]
    p[L.P_MASS] = vals["mass"]
    p[L.P_G] = vals["gravity"]
    p[L.P_LF] = vals["cog_to_front"]
    p[L.P_LR] = vals["cog_to_rear"]
    p[L.P_H] = vals["cog_height"]
    p[L.P_CX] = vals["drag_coefficient"]
    p[L.P_CZ] = vals["lift_coefficient"]
    p[L.P_AREA] = vals["frontal_area"]
    p[L.P_RHO] = vals["air_density"]
    p[L.P_MURR] = vals["rolling_resistance"]
    p[L.P_VEPS] = vals["slip_velocity_eps"]
    p[L.P_VRR] = vals["rolling_velocity_eps"]
    p[L.P_TIRE] = TIRE_MODELS[vals["tire_model"]]
    p[L.P_HALL_OFFSET] = vals["hall_offset"]
    p[L.P_INVERTER] = L.INVERTER_MODES[vals["inverter_mode"]]
    p[L.P_FPWM] = vals["pwm_frequency"]
    p[L.P_STEP] = vals["integration_step"]
    p[L.P_LAYOUT] = L.LAYOUTS[vals["vehicle_layout"]]
    p[L.P_SCHEME] = L.SCHEMES[vals["integration_scheme"]]
    p[L.P_GEAR] = 1.0
    if vals["vehicle_layout"] == "three_wheeler":
        c = carrier_referred(vals["gear_ratio"], p[L.P_KE], p[L.P_KT], p[L.P_POLES],
                             vals["motor_inertia"], vals["driveshaft_inertia"],
                             vals["viscous_friction"])
        p[L.P_KE] = c["ke"]
        p[L.P_KT] = c["kt"]
        p[L.P_POLES] = c["poles"]
        p[L.P_J] = c["inertia"]
        p[L.P_B] = c["friction"]
        p[L.P_GEAR] = vals["gear_ratio"]
        p[L.P_JW] = vals["wheel_inertia"]
    return p


class EnvironmentCache:
    """Environment vectors per (road, slope, wind, vdc, load) so repeated samples allocate
    nothing."""

    def __init__(self, vals):
        self.model = vals["tire_model"]
        self.vdc = vals["dc_voltage"]
        self._coeffs = {}
        self._peak = {}
        self._cache = {}
        # static load of the driven wheel: the front one, or each rear one of the three-wheeler
        three_wheeler = vals["vehicle_layout"] == "three_wheeler"
        arm = vals["cog_to_front"] / 2.0 if three_wheeler else vals["cog_to_rear"]
        wheelbase = vals["cog_to_front"] + vals["cog_to_rear"]
        self.fz_ref = vals["mass"] * vals["gravity"] * arm / wheelbase

    def peak(self, road):
        if road not in self._peak:
            self._peak[road] = peak(self.model, road, self.fz_ref)
        return self._peak[road]

    def get(self, road, slope, wind, load_torque=0.0, vdc=None):
        vdc = self.vdc if vdc is None else vdc
        key = (road, slope, wind, load_torque, vdc)
        env = self._cache.get(key)
        if env is None:
            env = np.zeros(L.NENV)
            env[L.ENV_SLOPE] = slope
            env[L.ENV_COS_SLOPE] = math.cos(slope)
            env[L.ENV_SIN_SLOPE] = math.sin(slope)
            env[L.ENV_WIND] = wind
            env[L.ENV_VDC] = vdc
            env[L.ENV_LOAD_TORQUE] = load_torque
            env[L.ENV_PEAK_MU] = self.peak(road)[0]
            env[L.ENV_TIRE:L.ENV_TIRE + L.N_ENV_TIRE] = tire_coefficients(self.model, road)
            if len(self._cache) > 4096:
                self._cache.clear()
            self._cache[key] = env
        return env


def steady_state(vals, speed, road="dry", slope=0.0, wind=0.0, load_torque=0.0,
                 theta_e=math.pi / 6):
    """Equilibrium at constant vehicle speed ``speed`` [m/s].

    Returns (state vector, pair current [A], command u). The tire force
    balances drag + rear rolling + grade; the slip follows from inverting the
    Magic Formula at the transferred front load; the pair current gives the
    wheel torque ``Te = 2*Kt*I`` on the flat tops of F, and
    ``u*Vdc = 2*Rs*I + 2*Ke*w`` across the conducting pair (docs/model.md sec. 1-4).
    The electrical angle starts mid-sector (``theta_e``, default 30 deg) so no
    commutation is pending. Layout three_wheeler: the same with the carrier-referred
    motor constants (``w`` the carrier speed, ``Te`` = G*Te at the carrier).
    """
    p = pack_params(vals)
    y = np.zeros(L.NY)
    ke = p[L.P_KE]
    kt = p[L.P_KT]
    r = p[L.P_R]
    y[L.Y_THETA] = theta_e / p[L.P_POLES]
    if vals["vehicle_layout"] == "motor_bench":
        w = speed / r
        te = load_torque + p[L.P_B] * w
    elif vals["vehicle_layout"] == "three_wheeler":
        w, te = _three_wheeler_steady(vals, p, y, speed, road, slope, wind)
    else:
        w, te = _half_ev_steady(vals, p, y, speed, road, slope, wind)
    y[L.Y_W] = w
    i_pair = te / (2.0 * kt)
    code = K.sensor_hall(y, p)
    y[L.Y_IA + HIGH_PHASE[code]] = i_pair
    y[L.Y_IA + LOW_PHASE[code]] = -i_pair
    u = (2.0 * p[L.P_RS] * i_pair + 2.0 * ke * w) / vals["dc_voltage"]
    return y, i_pair, u


def _half_ev_steady(vals, p, y, speed, road, slope, wind):
    """Fill ``y`` with the half vehicle's steady motion at ``speed`` [m/s]; returns
    (wheel speed [rad/s], motor torque [N m]). The load transfer is linear in the tire
    force at dV/dt = 0, so (Ftx, Fvf) solve a 2 x 2 system."""
    r = p[L.P_R]
    mass, g = p[L.P_MASS], p[L.P_G]
    lf, lr, h = p[L.P_LF], p[L.P_LR], p[L.P_H]
    wheelbase = lf + lr
    drag, lift = aero_forces(p[L.P_RHO], p[L.P_CX], p[L.P_CZ], p[L.P_AREA], speed, wind)
    c_rr = p[L.P_MURR] * math.tanh(speed / p[L.P_VRR])
    n_total = mass * g * math.cos(slope) - lift
    grade = mass * g * math.sin(slope)
    # unknowns (Ftx, Fvf) at dV/dt = 0:  Ftx = drag + c_rr*(N - Fvf) + grade,
    # Fvf = N*lr/l - (h/l)*(Ftx - c_rr*(N - Fvf))
    a = np.array([[1.0, c_rr], [h / wheelbase, 1.0 + (h / wheelbase) * c_rr]])
    b = np.array([drag + c_rr * n_total + grade,
                  n_total * lr / wheelbase + (h / wheelbase) * c_rr * n_total])
    ftx, fvf = np.linalg.solve(a, b)
    if abs(ftx) > peak(vals["tire_model"], road, fvf)[0] * fvf:
        raise ValueError(f"no steady state at {speed:.2f} m/s: the road cannot carry {ftx:.0f} N")
    lam = slip_for_force(vals["tire_model"], road, fvf, ftx)
    vw = _wheel_speed_for_slip(speed, lam)
    w = vw / r
    mrr = p[L.P_MURR] * fvf * r * math.tanh(vw / p[L.P_VRR])
    te = r * ftx + mrr + p[L.P_B] * w
    y[L.Y_V] = speed
    return w, te


def _wheel_speed_for_slip(speed, lam):
    """Wheel circumferential speed [m/s] at vehicle speed ``speed`` [m/s] and slip ``lam``
    (lambda = (Vw - V)/max(Vw, V): traction Vw = V/(1 - lambda), braking Vw = V*(1 + lambda))."""
    return speed / (1.0 - lam) if lam >= 0 else speed * (1.0 + lam)


def _three_wheeler_steady(vals, p, y, speed, road, slope, wind):
    """Fill ``y`` with the three-wheeler's steady motion at ``speed`` [m/s]; returns
    (carrier speed [rad/s], carrier-referred motor torque G*Te [N m]).

    At dV/dt = 0 the tire forces sum to drag + grade, which fixes the loads
    explicitly (:mod:`.drivetrain`). The free front wheel's tire force
    balances its rolling torque, ``r*Fxf = -Mrf``; the rear wheels share the rest.
    """
    r = p[L.P_R]
    mass, g = p[L.P_MASS], p[L.P_G]
    wheelbase = p[L.P_LF] + p[L.P_LR]
    drag, lift = aero_forces(p[L.P_RHO], p[L.P_CX], p[L.P_CZ], p[L.P_AREA], speed, wind)
    n_total = mass * g * math.cos(slope) - lift
    ground = drag + mass * g * math.sin(slope)
    fzf = n_total * p[L.P_LR] / wheelbase - p[L.P_H] / wheelbase * ground
    fzr = 0.5 * (n_total - fzf)
    mu, vrr = p[L.P_MURR], p[L.P_VRR]
    # the front force depends on the front wheel speed through tanh: iterate to a fixed point
    fxf = -mu * fzf * math.tanh(speed / vrr)
    for _ in range(50):
        vf = _wheel_speed_for_slip(speed, slip_for_force(vals["tire_model"], road, fzf, fxf))
        new = -mu * fzf * math.tanh(vf / vrr)
        if abs(new - fxf) <= 1e-13 * max(fzf, 1.0):
            break
        fxf = new
    fxr = 0.5 * (ground - fxf)
    vr = _wheel_speed_for_slip(speed, slip_for_force(vals["tire_model"], road, fzr, fxr))
    w = vr / r
    mrr = mu * fzr * r * math.tanh(vr / vrr)
    te = 2.0 * (r * fxr + mrr) + p[L.P_B] * w
    y[L.Y_V] = speed
    y[L.Y_WF] = vf / r
    y[L.Y_WD] = 0.0
    y[L.Y_FZ_MEMO] = fzf
    return w, te


THREE_WHEELER_WHEELS = ("front_wheel", "rear_left_wheel", "rear_right_wheel")


def initial_conditions(vals, scenario, feedback="wheel"):
    """(state vector, speed-PI integral [A], current-PI integral [duty]) for the scenario's
    start.

    "Steady motion at V*" means the cascade's own equilibrium, which depends on
    the speed the loop regulates (``speed_pi.feedback``): with ``vehicle`` the
    vehicle runs at ``V*`` and the driven wheel leads it by the traction slip;
    with ``wheel`` the loop holds the wheel at ``w = V*/r``, so the vehicle runs
    at ``V*(1 - slip)``, found by a fixed-point iteration on the steady state
    (converges in a few steps: the slip barely changes).

    :param vals: validated ``plant`` parameters
    :param scenario: its ``initial_speed`` [m/s] and ``initial_environment()`` (road, slope
        [rad], wind [m/s], load torque [N m]) give the start (``config.scenario.Scenario``)
    :param feedback: ``wheel`` or ``vehicle``, the speed loop's feedback
    """
    road, slope, wind, load = scenario.initial_environment()
    v_star = scenario.initial_speed
    if v_star <= 0:
        return np.zeros(K.NY), 0.0, 0.0
    if vals["vehicle_layout"] == "motor_bench" or feedback == "vehicle":
        return steady_state(vals, v_star, road, slope, wind, load)
    w_target = v_star / vals["wheel_radius"]
    v = v_star
    for _ in range(20):
        y0, i0, u0 = steady_state(vals, v, road, slope, wind, load)
        ratio = w_target / y0[K.Y_W]
        if abs(ratio - 1.0) < 1e-13:
            break
        v *= ratio
    return y0, i0, u0


class Plant:
    """Inverter + motor + wheel + chassis, advanced one current-loop tick at a time.

    :param vals: validated ``plant`` parameters (see :mod:`halfev_ros.config.params`)
    :param y0: initial state vector (default: at rest)

    Outputs per layout: :attr:`wheel_names` (the joints of ``wheel_state``),
    :attr:`state_labels` (``plant_state`` labels: layout.PLANT_STATE_LABELS,
    for three_wheeler followed by :data:`THREE_WHEELER_STATE`),
    :meth:`state_values` in that order and :meth:`wheel_joint_state`.
    """

    def __init__(self, vals, y0=None):
        self.vals = vals
        self.p = pack_params(vals)
        self.y = np.zeros(L.NY) if y0 is None else np.array(y0, dtype=float)
        if self.y.shape != (L.NY,):
            raise ValueError(f"y0: expected a state vector of {L.NY} values, "
                             f"got shape {self.y.shape}")
        self.period_ns = int(round(1e9 / vals["current_loop_rate"]))
        self.dt = self.period_ns / 1e9
        self.tick_index = 0
        self.envs = EnvironmentCache(vals)
        self.env = self.envs.get("dry", 0.0, 0.0)
        self.three_wheeler = vals["vehicle_layout"] == "three_wheeler"
        self.aux = np.zeros(L.NAUX_3W if self.three_wheeler else L.NAUX)
        self._hall = np.zeros(3, dtype=np.int64)
        self._gates = np.zeros(6)
        # time [ns] and DC energy [J] of the last state_values
        self.dc_mark_ns = np.zeros(1, dtype=np.int64)
        self.dc_mark_energy = np.zeros(1)

    @property
    def time_ns(self):
        return self.tick_index * self.period_ns

    @property
    def time(self):
        return self.time_ns / 1e9

    def set_environment(self, road, slope, wind, load_torque=0.0, vdc=None):
        self.env = self.envs.get(road, slope, wind, load_torque, vdc)

    def hall_code(self):
        return K.sensor_hall(self.y, self.p)

    def hall(self):
        """[HA, HB, HC] of the sensors now."""
        hall_bits(self.hall_code(), self._hall)
        return self._hall

    def currents(self):
        return self.y[L.Y_IA:L.Y_IA + L.N_PHASES]

    @property
    def wheel_names(self):
        """Names of the wheels in ``wheel_state`` for this layout (tuple of str)."""
        return THREE_WHEELER_WHEELS if self.three_wheeler else ("front_wheel",)

    @property
    def state_labels(self):
        """Labels of :meth:`state_values` (tuple of str)."""
        if self.three_wheeler:
            return PLANT_STATE_LABELS + tuple(name for name, _ in THREE_WHEELER_STATE)
        return PLANT_STATE_LABELS

    def wheel_joint_state(self):
        """(positions [rad], velocities [rad/s], efforts [N m]) of ``wheel_names``.

        The effort of a driven wheel is its drive torque: the motor torque
        (half_ev), half the differential carrier torque G*Te (motor_torque) on
        each rear wheel and 0 on the free front wheel (three_wheeler); from the last
        :meth:`state_values` evaluation: an instantaneous sample (plant_state
        motor_torque_mean is the period's mean).
        """
        y = self.y
        if self.three_wheeler:
            half = 0.5 * float(self.aux[L.AUX_MOTOR_TORQUE])
            return ([float(y[L.Y_THETA_F]), float(y[L.Y_THETA] - y[L.Y_THETA_D]),
                     float(y[L.Y_THETA] + y[L.Y_THETA_D])],
                    [float(y[L.Y_WF]), float(y[L.Y_W] - y[L.Y_WD]), float(y[L.Y_W] + y[L.Y_WD])],
                    [0.0, half, half])
        return ([float(y[L.Y_THETA])], [float(y[L.Y_W])], [float(self.aux[L.AUX_MOTOR_TORQUE])])

    def tick(self, gates):
        """Advance one current-loop tick under the six switch duties ``gates``."""
        K.advance(self.y, self.p, self.env, gates, self.time_ns / 1e9, self.dt)
        self.tick_index += 1

    def tick_duties(self, duties):
        """Advance one tick under the six duties (a sequence) if they are safe
        (:func:`.kernel.advance_checked`).

        :returns: the Hall code after the tick, or -1 (a duty outside [0, 1] or not finite) or -2
            (shoot-through) with the state and time unchanged.
        """
        code = K.advance_checked(self.y, self.p, self.env, self._gates,
                                 (self.tick_index * self.period_ns) / 1e9, self.dt, *duties)
        if code >= 0:
            self.tick_index += 1
        return code

    def state_values(self):
        """plant_state values (layout.PLANT_STATE order) at the current time.

        dc_current, dc_power and motor_torque_mean are averages since the previous call
        (one speed-loop period in the graph), from the integrated DC energy and motor
        torque (:func:`.offline.speed_tick_values`).
        """
        speed_tick_values(self.y, self.p, self.env, self.aux, self.time_ns, self.dc_mark_ns,
                          self.dc_mark_energy)
        return self.aux

# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Named slots of the plant kernel's vectors: state ``y``, parameters ``p``, environment ``env``,
the mechanical work vector, the step work array and the ``plant_state`` outputs.

The compiled kernel (:mod:`.kernel`, :mod:`.inverter`, the mechanics in :mod:`.chassis` and
:mod:`.drivetrain`) indexes its arrays only through these constants; numba freezes them into
the machine code as integer literals. The state vector's slots (SI units) are listed in
docs/model.md sec. 8 and docs/modules.md, "layout.py"; the equations behind each slot
are in docs/model.md.
"""

# ---- parameter vector p ---------------------------------------------------------------------
(P_RS, P_LC, P_KE, P_KT, P_POLES, P_J, P_B, P_R, P_MASS, P_G, P_LF, P_LR, P_H,
 P_CX, P_CZ, P_AREA, P_RHO, P_MURR, P_VEPS, P_VRR, P_TIRE, P_HALL_OFFSET,
 P_INVERTER, P_FPWM, P_STEP, P_LAYOUT, P_SCHEME, P_GEAR, P_JW) = range(29)
NP = 29               # P_GEAR: gear ratio G; P_JW: inertia of each wheel (three_wheeler)

SCHEME_RK4 = 0
SCHEME_STEP_FORCES = 1
SCHEME_MIDPOINT_FORCES = 2
SCHEMES = {"rk4": SCHEME_RK4, "rk4_step_forces": SCHEME_STEP_FORCES,
           "rk4_midpoint_forces": SCHEME_MIDPOINT_FORCES}

LAYOUT_HALF_EV = 0
LAYOUT_MOTOR_BENCH = 1
LAYOUT_THREE_WHEELER = 2
LAYOUTS = {"half_ev": LAYOUT_HALF_EV, "motor_bench": LAYOUT_MOTOR_BENCH,
           "three_wheeler": LAYOUT_THREE_WHEELER}
INVERTER_AVERAGED = 0
INVERTER_SWITCHING = 1
INVERTER_MODES = {"averaged": INVERTER_AVERAGED, "switching": INVERTER_SWITCHING}

# ---- environment vector env (sampled by the caller, constant over a tick) ---------------------
ENV_SLOPE, ENV_WIND, ENV_VDC, ENV_LOAD_TORQUE, ENV_PEAK_MU, ENV_COS_SLOPE, ENV_SIN_SLOPE = range(7)
ENV_TIRE = 7          # start of the tire coefficients
N_ENV_TIRE = 9        # their number (tire.N_TIRE_COEFFS)
NENV = ENV_TIRE + N_ENV_TIRE

# ---- state vector y ---------------------------------------------------------------------------
Y_IA, Y_IB, Y_IC, Y_THETA, Y_W, Y_V, Y_X = range(7)
N_PHASES = 3
N_PHYSICAL = 7
(E_DC, E_COPPER, E_VISCOUS, E_AERO, E_ROLL_FRONT, E_ROLL_REAR, E_SLIP, E_POTENTIAL,
 E_LOAD, E_REGEN, E_DRAWN) = range(7, 18)
Y_FZ_MEMO = 18        # last front load [N]: only the start value of the load iteration
Y_WD, Y_THETA_D, Y_WF, Y_THETA_F = range(19, 23)   # three_wheeler only (module docstring)
Y_EXTRA = 19
N_EXTRA = 4
Y_TORQUE_INT = 23     # int Te dt [N m s]: integrated in every layout
Y_TORQUE_MARK = 24    # Y_TORQUE_INT at the last plant_state row (not integrated)
Y_HELD_VALID = 25     # 1.0 once Y_HELD.. hold a step's midpoint forces (not integrated)
Y_HELD = 26           # start of the held road forces, NMECH values (not integrated)
ENERGY_NAMES = ("dc", "copper", "viscous", "aero", "rolling_front", "rolling_rear",
                "tire_slip", "potential", "load", "regenerated", "drawn")

# ---- mechanical work vector (filled by the layout's mechanics, held over a step) --------------
(M_DW, M_DV, M_SLIP, M_FTX, M_FZF, M_FZR, M_DRAG, M_LIFT, M_FRR, M_MRR,
 M_DWD, M_DWF, M_TROAD, M_FXF, M_FXL, M_FXR, M_SLIPF, M_SLIPL, M_SLIPR,
 M_MRRF, M_MRRL, M_MRRR) = range(22)
NMECH = 22            # half_ev and motor_bench use the first N_MECH_HALF_EV
N_MECH_HALF_EV = 10
NY = Y_HELD + NMECH

# ---- step work array ws (7 rows of NWORK) -----------------------------------------------------
WS_Y1, WS_K1, WS_K2, WS_K3, WS_K4, WS_TMP, WS_STEP = range(7)
N_WS_ROWS = 7
WS_MECH = N_PHASES    # row WS_STEP: the conduction fractions a[0:3], then the work vector
NWORK = max(NY, WS_MECH + NMECH)   # length of each row (a state vector fits)

# ---- plant_state outputs (``evaluate`` fills aux in this order) -------------------------------
# Labels of ``plant_state`` (layout.dim[i].label, data[i]) with their units.
PLANT_STATE = (
    ("slip", "1"),                 # longitudinal slip ratio of the driven wheel
    ("tire_force", "N"),           # longitudinal tire force Ftx of the driven wheel
    ("normal_load_front", "N"),
    ("normal_load_rear", "N"),
    ("emf_a", "V"),
    ("emf_b", "V"),
    ("emf_c", "V"),
    ("emf_ab", "V"),               # line back-EMF ea - eb
    ("drag_force", "N"),
    ("lift_force", "N"),
    ("rolling_force_rear", "N"),
    ("slope", "rad"),
    ("motor_torque", "N m"),
    ("pair_current", "A"),
    ("wheel_speed", "rad/s"),
    ("vehicle_speed", "m/s"),
    ("position", "m"),
    ("dc_current", "A"),
    ("dc_power", "W"),
    ("wind_speed", "m/s"),         # head wind, positive against the motion
    ("road_peak_mu", "1"),         # peak friction coefficient of the road under the driven wheel
    ("acceleration", "m/s^2"),
    ("motor_torque_mean", "N m"),  # mean motor torque over the speed-loop period to this row
)
PLANT_STATE_LABELS = tuple(name for name, _ in PLANT_STATE)
NAUX = len(PLANT_STATE)

AUX_SLIP = PLANT_STATE_LABELS.index("slip")
AUX_TIRE_FORCE = PLANT_STATE_LABELS.index("tire_force")
AUX_FZ_FRONT = PLANT_STATE_LABELS.index("normal_load_front")
AUX_FZ_REAR = PLANT_STATE_LABELS.index("normal_load_rear")
AUX_EMF_A = PLANT_STATE_LABELS.index("emf_a")
AUX_EMF_B = PLANT_STATE_LABELS.index("emf_b")
AUX_EMF_C = PLANT_STATE_LABELS.index("emf_c")
AUX_EMF_AB = PLANT_STATE_LABELS.index("emf_ab")
AUX_DRAG = PLANT_STATE_LABELS.index("drag_force")
AUX_LIFT = PLANT_STATE_LABELS.index("lift_force")
AUX_ROLLING_REAR = PLANT_STATE_LABELS.index("rolling_force_rear")
AUX_SLOPE = PLANT_STATE_LABELS.index("slope")
AUX_MOTOR_TORQUE = PLANT_STATE_LABELS.index("motor_torque")
AUX_PAIR_CURRENT = PLANT_STATE_LABELS.index("pair_current")
AUX_WHEEL_SPEED = PLANT_STATE_LABELS.index("wheel_speed")
AUX_VEHICLE_SPEED = PLANT_STATE_LABELS.index("vehicle_speed")
AUX_POSITION = PLANT_STATE_LABELS.index("position")
AUX_DC_CURRENT = PLANT_STATE_LABELS.index("dc_current")
AUX_DC_POWER = PLANT_STATE_LABELS.index("dc_power")
AUX_WIND = PLANT_STATE_LABELS.index("wind_speed")
AUX_PEAK_MU = PLANT_STATE_LABELS.index("road_peak_mu")
AUX_ACCELERATION = PLANT_STATE_LABELS.index("acceleration")
AUX_MOTOR_TORQUE_MEAN = PLANT_STATE_LABELS.index("motor_torque_mean")

# three_wheeler appends these, in this order; the front wheel's normal load is the common
# normal_load_front, so each wheel after the first has N_AUX_PER_WHEEL values, the front one less.
WHEELS_3W = ("front", "rear_left", "rear_right")
WHEEL_QUANTITIES_3W = ("normal_load", "tire_force", "slip", "wheel_speed", "wheel_rpm",
                       "rolling_force")
N_AUX_PER_WHEEL = len(WHEEL_QUANTITIES_3W)
THREE_WHEELER_AUX = (("motor_speed", "motor_shaft_torque")
                     + tuple(f"{q}_{w}" for w in WHEELS_3W for q in WHEEL_QUANTITIES_3W
                             if (q, w) != ("normal_load", "front")))
NAUX_3W = NAUX + len(THREE_WHEELER_AUX)
AUX_MOTOR_SPEED = NAUX
AUX_MOTOR_SHAFT_TORQUE = NAUX + 1
AUX_WHEELS_3W = NAUX + 2   # first per-wheel value (tire_force_front)

# Units of the three_wheeler's extra plant_state values.
_AUX_UNITS_3W = {"motor_speed": "rad/s", "motor_shaft_torque": "N m", "normal_load": "N",
                 "tire_force": "N", "slip": "1", "wheel_speed": "rad/s", "wheel_rpm": "rpm",
                 "rolling_force": "N"}
THREE_WHEELER_STATE = tuple(
    (name, next(unit for q, unit in _AUX_UNITS_3W.items()
                if name == q or name.startswith(q + "_")))
    for name in THREE_WHEELER_AUX)

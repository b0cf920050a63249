# The reference half vehicle (config/half_ev.yaml, docs/model.md sec. 6) driven at its
# in-wheel motor's peak rating, for the traction-at-the-limit scenarios (launch_limit,
# brake_limit). Only the current limits and the slip PI's gains differ from half_ev.yaml
# (test/sim/test_traction_scenarios.py checks it).
# Why 600 A: the front tire's largest force, Fx_peak = mu_peak*Fz, takes the pair current
# Fx_peak*r/(2*Kt) (Te = 2*Kt*I with two phases on their flat tops). On dry asphalt that
# is 2.75 kN at the 2.5 kN front load of a launch (296 A, 306 A with the wheel's own
# inertia) and 4.6 kN at the 4.4 kN load of hard braking (load transfer onto the front;
# 493 A, 509 A); wet needs 260 and 395 A, snow 107 and 124 A, ice below 40 A. So the
# default 120 A (312 N m) saturates the tire on snow and ice only. 600 A is 1560 N m at
# the wheel, the peak-torque class of direct-drive in-wheel motors (about 1000-1500 N m),
# and the 300 V bus drives it: 2*Rs*I = 120 V at standstill plus the back-EMF 2*Ke*w of
# at most 155 V at 60 km/h. The copper loss at 600 A is 72 kW: a peak of seconds (the
# model has no thermal limit).
/**/plant:
  ros__parameters:
    vehicle_layout: half_ev
    mass: 600.0                  # kg
    cog_to_front: 1.0            # m, lf
    cog_to_rear: 1.2             # m, lr
    cog_height: 0.55             # m, h
    drag_coefficient: 0.35       # Cx
    lift_coefficient: 0.10       # Cz
    frontal_area: 1.8            # m^2
    air_density: 1.225           # kg/m^3
    rolling_resistance: 0.012    # mu_rr
    gravity: 9.81                # m/s^2
    wheel_inertia: 1.5           # kg m^2, wheel + rotor
    phase_resistance: 0.1        # ohm
    phase_inductance: 0.0003     # H, Lc = L - M
    emf_constant: 1.3            # V s/rad per phase (Ke = Kt)
    pole_pairs: 12
    viscous_friction: 0.01       # N m s/rad
    dc_voltage: 300.0            # V
    hall_offset: 0.0             # rad, electrical
    inverter_mode: averaged      # averaged | switching
    pwm_frequency: 10000.0       # Hz (switching inverter)
    tire_model: pacejka89        # pacejka89 | bcde
    slip_velocity_eps: 0.5       # m/s
    integration_step: 0.00005    # s (RK4, 2 steps per current-loop tick, split at the back-EMF kinks; see docs/configuration.md "Integration")

/**/speed_pi:
  ros__parameters:
    kp: 60.0                     # A s/rad
    ki: 400.0                    # A/rad
    current_limit: 600.0         # A, peak rating (half_ev: 120 A)
    # the vehicle speed (the free rear wheel's): no slip offset, no overshoot after the
    # paper_2022 ramps (docs/model.md sec. 5); wheel regulates r*w as paper 1 does
    feedback: vehicle
    anti_windup: clamping

/**/current_pi:
  ros__parameters:
    kp: 0.01                     # 1/A
    ki: 8.0                      # 1/(A s)
    duty_limit: 1.0
    anti_windup: clamping

/**/traction:
  ros__parameters:
    current_limit: 600.0         # A, the limiter passes the peak rating (half_ev: 120 A)
    # the limit must fall from 600 A to the road's (ice: below 40 A) before the wheel has
    # spun up or locked: at 600 A the wheel gains about 1000 rad/s^2 once the tire lets go
    kp: 2000.0                   # A (half_ev: 1000)
    ki: 100000.0                 # A/s (half_ev: 20000)

# /** last: rcl keeps -p values in its /** entry, so a -p given after this file
# overrides the node sections too.
/**:
  ros__parameters:
    current_loop_rate: 10000.0   # Hz
    speed_loop_rate: 1000.0      # Hz
    wheel_radius: 0.28           # m, r_eff

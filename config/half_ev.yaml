# Reference half vehicle of docs/model.md sec. 6 (paper 1's Table 3 is missing from the
# source; these values were checked by a prototype on the paper-1 scenario).
# ROS 2 params-file shape: usable as `--ros-args --params-file config/half_ev.yaml`; the
# sections are keyed /**/<node> so they apply in any namespace.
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
    current_limit: 120.0         # A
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

/**/commutation:
  ros__parameters:
    # overlapping commutation (the outgoing leg PWM-ed while its current lasts, from the
    # measured phase currents): about halves the torque ripple of the 3 degree slope hold
    # at 80 km/h, but the step onto the slope dips and swings a few thousandths of a km/h
    # further (docs/model.md sec. 5); true turns it on
    overlap: false

# /** last: rcl keeps -p values in its /** entry, so a -p given after this file
# overrides the node sections too.
/**:
  ros__parameters:
    current_loop_rate: 10000.0   # Hz
    speed_loop_rate: 1000.0      # Hz
    wheel_radius: 0.28           # m, r_eff

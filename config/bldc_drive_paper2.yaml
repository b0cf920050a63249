# BLDC drive of Sateesh et al. 2017 (paper 2, its Table 1 and Fig. 5), on a test
# bench (layout motor_bench): J*dw/dt = Te - T_load - B*w, the load torque from the
# scenario segments. Parameter choices are explained in docs/three_wheeler.md.
# The speed reference topic carries a vehicle speed in m/s converted to a wheel
# speed with wheel_radius; on the bench wheel_radius is 1 m, so 1 m/s on the
# speed_ref topic (and hold/ramp speeds in the scenario) means 1 rad/s of the rotor.
/**/plant:
  ros__parameters:
    vehicle_layout: motor_bench
    dc_voltage: 220.0            # V
    inverter_mode: switching     # 10 kHz carrier-based PWM
    pwm_frequency: 10000.0       # Hz
    phase_resistance: 0.2        # ohm, Rs
    phase_inductance: 0.0085     # H, Ls taken as Lc = L - M
    emf_constant: 0.2564         # V s/rad per phase = Kb/2 (Kb 0.5128 V s/rad line to line)
    torque_constant: 0.0         # 0: Kt = Ke per phase, pair torque = Kb * I
    pole_pairs: 1                # not given by paper 2 (assumed)
    wheel_inertia: 0.089         # kg m^2, J (rotor + load on the bench)
    viscous_friction: 0.005      # N m s/rad, B
    hall_offset: 0.0             # rad, electrical
    load_torque: 0.0             # N m, overridden by the scenario segments
    integration_step: 0.000025   # s (RK4; the switching inverter steps at most 5 us)
    divergence_speed: 1000.0     # m/s = rad/s on the bench (no-load speed 220 V / Kb = 429 rad/s)

/**/speed_pi:
  ros__parameters:
    kp: 5.0                      # A s/rad, on the rotor speed
    ki: 40.0                     # A/rad
    current_limit: 30.0          # A, pair current (Te <= Kb * 30 A = 15.4 N m)
    anti_windup: clamping

/**/current_pi:
  ros__parameters:
    kp: 0.1                      # 1/A
    ki: 20.0                     # 1/(A s)
    duty_limit: 1.0
    anti_windup: clamping

# /** last: rcl keeps -p values in its /** entry, so a -p given after this file
# overrides the node sections too.
/**:
  ros__parameters:
    current_loop_rate: 10000.0   # Hz, one current-loop tick per PWM period
    speed_loop_rate: 1000.0      # Hz
    wheel_radius: 1.0            # m: speed references in m/s are rotor speeds in rad/s

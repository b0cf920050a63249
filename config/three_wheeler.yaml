# Three-wheeler of Sateesh et al., "Development of three wheeler electric vehicle
# with BLDC motor", IJPAM 114(7) 2017 (docs/model.md sec. 7): one free front wheel, two
# rear wheels driven by one BLDC motor through a reduction gear and an open
# differential (layout three_wheeler, equations in halfev_ros/model/drivetrain.py;
# choices explained in docs/three_wheeler.md).
# ROS 2 params-file shape: usable as `--ros-args --params-file config/three_wheeler.yaml`; the
# sections are keyed /**/<node> so they apply in any namespace.
/**/plant:
  ros__parameters:
    vehicle_layout: three_wheeler
    # vehicle (paper 2)
    mass: 300.0                  # kg, m
    cog_to_front: 1.6            # m, l1 (CoG to front axle)
    cog_to_rear: 1.0             # m, l2 = L - l1, wheelbase L 2.6 m
    cog_height: 0.8              # m, h
    gravity: 9.81                # m/s^2
    drag_coefficient: 0.3        # Cd
    lift_coefficient: 0.0        # not given by paper 2: no lift
    frontal_area: 2.43           # m^2, A
    air_density: 1.225           # kg/m^3, rho
    rolling_resistance: 0.02     # f_r, on every wheel
    wheel_inertia: 0.3           # kg m^2, J of EACH wheel
    # drivetrain (assumed, see docs/three_wheeler.md)
    gear_ratio: 4.0              # motor speed / differential carrier speed
    motor_inertia: 0.089         # kg m^2, paper 2 Table 1 J, on the motor shaft
    driveshaft_inertia: 0.05     # kg m^2, drive shaft + carrier at carrier speed
    # motor and inverter (paper 2 Table 1)
    dc_voltage: 220.0            # V
    phase_resistance: 0.2        # ohm, Rs
    phase_inductance: 0.0085     # H, Ls taken as Lc = L - M
    emf_constant: 0.2564         # V s/rad per phase = Kb/2 (Kb 0.5128 line to line)
    torque_constant: 0.0         # 0: Kt = Ke per phase (pair torque = Kb * I)
    pole_pairs: 1                # not given by paper 2 (assumed, docs/three_wheeler.md)
    viscous_friction: 0.005      # N m s/rad, B on the motor shaft
    hall_offset: 0.0             # rad, electrical
    inverter_mode: averaged      # averaged | switching
    pwm_frequency: 10000.0       # Hz (switching inverter)
    # tire and integration
    tire_model: pacejka89        # pacejka89 | bcde
    slip_velocity_eps: 0.5       # m/s
    rolling_velocity_eps: 0.05   # m/s
    integration_step: 0.000025   # s (RK4)

/**/speed_pi:
  ros__parameters:
    kp: 150.0                    # A s/rad, on the carrier (mean rear wheel) speed
    ki: 750.0                    # A/rad
    current_limit: 60.0          # A, pair current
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
    current_loop_rate: 10000.0   # Hz
    speed_loop_rate: 1000.0      # Hz
    wheel_radius: 0.25           # m, R (paper 2), all three wheels

rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 71990000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 112908
  topics_with_message_count:
  - topic_metadata:
      name: /clock
      type: rosgraph_msgs/msg/Clock
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_all
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
    message_count: 8100
  - topic_metadata:
      name: /wheel_speed
      type: std_msgs/msg/Float64
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_all
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
    message_count: 8100
  - topic_metadata:
      name: /vehicle_speed
      type: std_msgs/msg/Float64
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_all
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
    message_count: 8100
  - topic_metadata:
      name: /wheel_state
      type: sensor_msgs/msg/JointState
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_all
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
    message_count: 8100
  - topic_metadata:
      name: /dc_bus
      type: sensor_msgs/msg/BatteryState
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_all
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_4bee5dfce981c98faa6828b868307a0a73f992ed0789f374ee96c8f840e69741
    message_count: 8100
  - topic_metadata:
      name: /odom
      type: nav_msgs/msg/Odometry
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_all
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
    message_count: 8100
  - topic_metadata:
      name: /plant_state
      type: std_msgs/msg/Float64MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_all
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
    message_count: 8100
  - topic_metadata:
      name: /speed_ref
      type: std_msgs/msg/Float64
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_all
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
    message_count: 8100
  - topic_metadata:
      name: /current_ref
      type: std_msgs/msg/Float64
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_all
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
    message_count: 8100
  - topic_metadata:
      name: /hall
      type: std_msgs/msg/UInt8MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_all
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_5687e861b8d307a5e48b7515467ae7a5fc2daf805bd0ce6d8e9e604bade9f385
    message_count: 10002
  - topic_metadata:
      name: /phase_currents
      type: std_msgs/msg/Float64MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_all
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
    message_count: 10002
  - topic_metadata:
      name: /duty
      type: std_msgs/msg/Float64
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_all
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a
    message_count: 10002
  - topic_metadata:
      name: /gates
      type: std_msgs/msg/Float64MultiArray
      serialization_format: cdr
      offered_qos_profiles:
      - history: keep_all
        depth: 0
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false
      type_description_hash: RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
    message_count: 10002
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - paper_2022_sample_0.mcap
  files:
  - path: paper_2022_sample_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 71990000000
    message_count: 112908
  custom_data:
    halfev.scenario: paper_2022
    halfev.scenario_yaml: "# The driving conditions of Ammari, El Majdoub, Giri (IFAC PapersOnLine 55-12,\n# 2022, sec. 3): head wind 10 km/h throughout, starting in steady motion at\n# 60 km/h. The paper gives no times; 12 s segments with an 8 s ramp and a\n# 3 degree slope in the last segment (docs/model.md sec. 4).\n# Run with the defaults of config/half_ev.yaml (docs/model.md sec. 5): speed_pi\n# regulates the vehicle speed (feedback: vehicle) with the ramp's inertial\n# feedforward (feedforward: ramp, no lag with vehicle feedback), current_pi measures\n# the incoming phase (measurement: incoming), the plant integrates with\n# rk4_midpoint_forces at 25 us. The paper's claims (no overshoot after the ramps,\n# zero steady-state error) then hold for the vehicle speed: at most +0.012 km/h past\n# each ramp's end, below 0.001 km/h steady. With `--set speed_pi.feedback=wheel`\n# (paper 1's loop on the driven wheel) they hold for the wheel speed r*w (+0.03 km/h,\n# settled in 0.2 s) and the vehicle runs the tire slip below the reference.\nscenario:\n  name: paper_2022\n  description: Paper-1 scenario, six driving conditions on dry and wet roads\n  vehicle: half_ev\n  initial:\n    speed_kmh: 60.0\n  wind_kmh: 10.0\n  road: dry\n  slope_deg: 0.0\n  segments:\n    - {name: accelerate dry, duration: 12.0, road: dry, ramp_kmh: [60.0, 80.0], ramp_time: 8.0}\n    - {name: decelerate dry, duration: 12.0, road: dry, ramp_kmh: [80.0, 60.0], ramp_time: 8.0}\n    - {name: accelerate wet, duration: 12.0, road: wet, ramp_kmh: [60.0, 80.0], ramp_time: 8.0}\n    - {name: decelerate wet, duration: 12.0, road: wet, ramp_kmh: [80.0, 60.0], ramp_time: 8.0}\n    - {name: accelerate wet 2, duration: 12.0, road: wet, ramp_kmh: [60.0, 80.0], ramp_time: 8.0}\n    - {name: slope wet, duration: 12.0, road: wet, hold_kmh: 80.0, slope_deg: 3.0}\n"
    halfev.params_yaml: "plant:\n  ros__parameters:\n    current_loop_rate: 10000.0\n    speed_loop_rate: 1000.0\n    wheel_radius: 0.28\n    vehicle_layout: half_ev\n    mass: 600.0\n    cog_to_front: 1.0\n    cog_to_rear: 1.2\n    cog_height: 0.55\n    drag_coefficient: 0.35\n    lift_coefficient: 0.1\n    frontal_area: 1.8\n    air_density: 1.225\n    rolling_resistance: 0.012\n    gravity: 9.81\n    wheel_inertia: 1.5\n    phase_resistance: 0.1\n    phase_inductance: 0.0003\n    emf_constant: 1.3\n    torque_constant: 0.0\n    pole_pairs: 12\n    viscous_friction: 0.01\n    dc_voltage: 300.0\n    hall_offset: 0.0\n    inverter_mode: averaged\n    pwm_frequency: 10000.0\n    tire_model: pacejka89\n    slip_velocity_eps: 0.5\n    rolling_velocity_eps: 0.05\n    integration_step: 2.5e-05\n    integration_scheme: rk4_midpoint_forces\n    load_torque: 0.0\n    gear_ratio: 1.0\n    motor_inertia: 0.0\n    driveshaft_inertia: 0.0\n    divergence_current: 6000.0\n    divergence_speed: 150.0\nspeed_pi:\n  ros__parameters:\n    current_loop_rate: 10000.0\n    speed_loop_rate: 1000.0\n    wheel_radius: 0.28\n    kp: 60.0\n    ki: 400.0\n    current_limit: 120.0\n    feedback: vehicle\n    feedforward: ramp\n    feedforward_gain: 0.0\n    feedforward_lag: 0.08\n    anti_windup: clamping\n    back_calculation_gain: 0.0\n    initial_integral: 0.0\ncurrent_pi:\n  ros__parameters:\n    current_loop_rate: 10000.0\n    speed_loop_rate: 1000.0\n    wheel_radius: 0.28\n    kp: 0.01\n    ki: 8.0\n    duty_limit: 1.0\n    measurement: incoming\n    reference_topic: current_ref\n    anti_windup: clamping\n    back_calculation_gain: 0.0\n    initial_integral: 0.0\ntraction:\n  ros__parameters:\n    current_loop_rate: 10000.0\n    speed_loop_rate: 1000.0\n    wheel_radius: 0.28\n    enabled: false\n    target_slip: 0.01\n    kp: 1000.0\n    ki: 20000.0\n    current_limit: 120.0\n    slip_speed_min: 0.5\ncommutation:\n  ros__parameters:\n    current_loop_rate: 10000.0\n    speed_loop_rate: 1000.0\n    wheel_radius: 0.28\n    overlap: false\n    emf_constant: 1.3\n    phase_resistance: 0.1\n    phase_inductance: 0.0003\n    pole_pairs: 12\n    dc_voltage: 300.0\ndriver:\n  ros__parameters:\n    current_loop_rate: 10000.0\n    speed_loop_rate: 1000.0\n    wheel_radius: 0.28\n"
    halfev.source: halfev-sim
    halfev.current_loop_rate: '10000.0'
    halfev.speed_loop_rate: '1000.0'
    halfev.start_time: '0.0'
    halfev.namespace: /
    halfev.log_time: 'sim time: tick topics by tick count, /clock by its time'
    halfev.full_rate_windows: 0:0.5, 11.75:12.25
    halfev.speed_decimation: '10'
  ros_distro: kilted

# Traction at the limit, launch: from standstill the speed reference steps to 40 km/h, so
# the speed PI asks for its current limit on each road in turn: dry, wet, snow, ice (one
# launch segment per road). Between launches a gentle stop on dry brings the car back to
# rest. The car is half_ev_peak: the reference car with its in-wheel motor's peak current,
# 600 A pair current (1560 N m at the wheel), where the front tire's peak force on dry
# takes about 306 A (config/half_ev_peak.yaml gives the arithmetic): the tire saturates
# (slip past the road's peak slip) on every road. With the default 120 A of half_ev
# (`--vehicle half_ev`) only snow and ice saturate.
scenario:
  name: launch_limit
  description: Full-current launches from standstill on dry, wet, snow and ice
  vehicle: half_ev_peak
  initial:
    speed_kmh: 0.0
  wind_kmh: 0.0
  road: dry
  slope_deg: 0.0
  segments:
    - {name: launch dry, duration: 3.0, road: dry, ramp_kmh: [0.0, 40.0], ramp_time: 0.1}
    - {name: stop after dry, duration: 10.0, road: dry, ramp_kmh: [40.0, 0.0], ramp_time: 8.0}
    - {name: launch wet, duration: 3.0, road: wet, ramp_kmh: [0.0, 40.0], ramp_time: 0.1}
    - {name: stop after wet, duration: 10.0, road: dry, ramp_kmh: [40.0, 0.0], ramp_time: 8.0}
    - {name: launch snow, duration: 3.0, road: snow, ramp_kmh: [0.0, 40.0], ramp_time: 0.1}
    - {name: stop after snow, duration: 10.0, road: dry, ramp_kmh: [40.0, 0.0], ramp_time: 8.0}
    - {name: launch ice, duration: 3.0, road: ice, ramp_kmh: [0.0, 40.0], ramp_time: 0.1}

# Traction at the limit, launch: from standstill the speed reference steps to 40 km/h, so
# the speed PI asks for its current limit (120 A pair current, 312 N m at the wheel) on
# each road in turn: dry, wet, snow, ice (one launch segment per road). Between launches
# a gentle stop on dry brings the car back to rest. At 120 A the tire force wants about
# 1.1 kN; the front tire carries about 2.9 kN on dry, 2.4 kN on wet, 0.9 kN on snow and
# 0.3 kN on ice: the tire saturates (slip past the road's peak) on snow and ice; on dry
# and wet it does with `--set speed_pi.current_limit=400` (docs/model.md sec. 4, 8).
scenario:
  name: launch_limit
  description: Full-current launches from standstill on dry, wet, snow and ice
  vehicle: half_ev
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

# Traction at the limit, braking: in steady motion at 60 km/h the speed reference steps
# down to 20 km/h, so the speed PI asks for its regenerative current limit on each road in
# turn: dry, wet, snow, ice (one brake segment per road). Between brakings a gentle ramp on
# dry brings the car back to 60 km/h. Braking moves load onto the driven front wheel (up to
# 4.4 kN on dry), so the front tire's peak force on dry takes about 509 A; the car is
# half_ev_peak (600 A, 1560 N m, config/half_ev_peak.yaml) and the tire saturates (the
# wheel locks; the motor then drives it backwards, slip below -1) on every road. With the
# default 120 A of half_ev (`--vehicle half_ev`) only snow and ice saturate.
scenario:
  name: brake_limit
  description: Hard regenerative braking from 60 km/h on dry, wet, snow and ice
  vehicle: half_ev_peak
  initial:
    speed_kmh: 60.0
  wind_kmh: 0.0
  road: dry
  slope_deg: 0.0
  segments:
    - {name: brake dry, duration: 3.0, road: dry, ramp_kmh: [60.0, 20.0], ramp_time: 0.1}
    - {name: recover after dry, duration: 10.0, road: dry, ramp_kmh: [20.0, 60.0], ramp_time: 8.0}
    - {name: brake wet, duration: 3.0, road: wet, ramp_kmh: [60.0, 20.0], ramp_time: 0.1}
    - {name: recover after wet, duration: 10.0, road: dry, ramp_kmh: [20.0, 60.0], ramp_time: 8.0}
    - {name: brake snow, duration: 3.0, road: snow, ramp_kmh: [60.0, 20.0], ramp_time: 0.1}
    - {name: recover after snow, duration: 10.0, road: dry, ramp_kmh: [20.0, 60.0], ramp_time: 8.0}
    - {name: brake ice, duration: 3.0, road: ice, ramp_kmh: [60.0, 20.0], ramp_time: 0.1}

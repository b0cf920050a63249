# The driving conditions of Ammari, El Majdoub, Giri (IFAC PapersOnLine 55-12,
# 2022, sec. 3): head wind 10 km/h throughout, starting in steady motion at
# 60 km/h. The paper gives no times; 12 s segments with an 8 s ramp and a
# 3 degree slope in the last segment (docs/model.md sec. 4).
scenario:
  name: paper_2022
  description: Paper-1 scenario, six driving conditions on dry and wet roads
  vehicle: half_ev
  initial:
    speed_kmh: 60.0
  wind_kmh: 10.0
  road: dry
  slope_deg: 0.0
  segments:
    - {name: accelerate dry, duration: 12.0, road: dry, ramp_kmh: [60.0, 80.0], ramp_time: 8.0}
    - {name: decelerate dry, duration: 12.0, road: dry, ramp_kmh: [80.0, 60.0], ramp_time: 8.0}
    - {name: accelerate wet, duration: 12.0, road: wet, ramp_kmh: [60.0, 80.0], ramp_time: 8.0}
    - {name: decelerate wet, duration: 12.0, road: wet, ramp_kmh: [80.0, 60.0], ramp_time: 8.0}
    - {name: accelerate wet 2, duration: 12.0, road: wet, ramp_kmh: [60.0, 80.0], ramp_time: 8.0}
    - {name: slope wet, duration: 12.0, road: wet, hold_kmh: 80.0, slope_deg: 3.0}

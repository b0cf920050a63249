# The driving conditions of Ammari, El Majdoub, Giri (IFAC PapersOnLine 55-12,
# 2022, sec. 3): head wind 10 km/h throughout, starting in steady motion at
# 60 km/h. The paper gives no times; 12 s segments with an 8 s ramp and a
# 3 degree slope in the last segment (docs/model.md sec. 4).
# Run with the defaults of config/half_ev.yaml (docs/model.md sec. 5): speed_pi
# regulates the vehicle speed (feedback: vehicle) with the ramp's inertial
# feedforward (feedforward: ramp, no lag with vehicle feedback), current_pi measures
# the incoming phase (measurement: incoming), the plant integrates with
# rk4_midpoint_forces at 25 us. The paper's claims (no overshoot after the ramps,
# zero steady-state error) then hold for the vehicle speed: at most +0.012 km/h past
# each ramp's end, below 0.001 km/h steady. With `--set speed_pi.feedback=wheel`
# (paper 1's loop on the driven wheel) they hold for the wheel speed r*w (+0.03 km/h,
# settled in 0.2 s) and the vehicle runs the tire slip below the reference.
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

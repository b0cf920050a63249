# Monte Carlo of the vehicle within +-10 % tolerances on mass, phase resistance Rs and
# back-EMF constant Ke (the torque constant follows Ke, plant.torque_constant = 0), on the
# paper's scenario with the default controller: 200 runs, uniform in each band.
#   halfev-sweep config/sweeps/half_ev_monte_carlo.yaml --out sweep_mc
#   halfev-sweep report sweep_mc --metric max_abs_speed_error_kmh
name: half_ev_monte_carlo
description: half_ev at +-10 % mass, Rs, Ke on paper_2022, 200 runs
base:
  scenario: paper_2022
monte_carlo:
  seed: 2022
  n: 200
  distribution: uniform
  tolerance_pct:
    plant.mass: 10
    plant.phase_resistance: 10
    plant.emf_constant: 10

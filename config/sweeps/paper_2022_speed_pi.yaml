# The speed PI gains on the paper's six driving conditions: a 6 x 6 grid around the
# defaults (kp 60 A s/rad, ki 400 A/rad). 36 points of 72 s of sim time each.
#   halfev-sweep config/sweeps/paper_2022_speed_pi.yaml --out sweep_speed_pi
#   halfev-sweep report sweep_speed_pi --pareto mean_abs_speed_error_kmh peak_pair_current_A
name: paper_2022_speed_pi
description: Speed PI gains on paper_2022, 6 x 6 grid
base:
  scenario: paper_2022
grid:
  speed_pi.kp: [20, 40, 60, 80, 100, 120]
  speed_pi.ki: [100, 200, 300, 400, 500, 600]

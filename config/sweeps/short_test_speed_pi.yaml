# The smallest sweep: the speed PI gains on short_test, a 2 x 2 grid (4 runs of 1.5 s).
#   halfev-sweep config/sweeps/short_test_speed_pi.yaml --out sweeps/short_test_speed_pi
base: {scenario: short_test}
grid:
  speed_pi.kp: [40, 60]
  speed_pi.ki: [300, 400]

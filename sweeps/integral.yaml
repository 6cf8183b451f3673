# The outer integral of Eq. 22 (controller.integral, k_I) on Table 1's sigma = 10 row: the five
# targets, 10 s each, for three gains below the stable bound 41 k / (12 mu) = 4.1 1/s at the
# smallest plant gain surf shows (k = 6 1/s^2, studies/plant_gain.py). The baseline is the
# row without it:
#   surfview sweep sweeps/sigma10.yaml --no-record
#   surfview sweep sweeps/integral.yaml --no-record
# 15 runs, about 20 min on two cores.
scene: surf
name: integral
baseline: sweeps-out/sigma10
set:
  controller.sigma: 10
grid:
  controller.integral: [0.5, 1, 2]
  controller.z_target: [-0.6, -0.5, -0.4, -0.3, -0.2]

# Table 1's sigma = 10 row alone (the paper's best sigma): the five targets, 10 s each.
#   surfview sweep sweeps/sigma10.yaml --no-record
# 5 runs, about 6.5 min on two cores.
scene: surf
name: sigma10
grid:
  controller.sigma: [10]
  controller.z_target: [-0.6, -0.5, -0.4, -0.3, -0.2]

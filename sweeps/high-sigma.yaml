# Table 1's high-sigma side, the cap theta_m out of the way: sigma = 10 (the reference), 20, 50
# and 100 at the far targets and the middle one, with the scene's theta_m = 0.05 and with
# 0.35, 5 s each (docs/high-sigma.md):
#   surfview sweep sweeps/high-sigma.yaml --out sweeps-out/high-sigma --workers 2 --no-record
# 24 runs, 16 min on two cores.
scene: surf
name: high-sigma
set:
  run.duration: 5
grid:
  controller.theta_max: [0.05, 0.35]
  controller.sigma: [10, 20, 50, 100]
  controller.z_target: [-0.6, -0.4, -0.2]

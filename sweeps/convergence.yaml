# Resolution study on the dam break: h = 0.04, 0.03, 0.02 (the scene's Martin & Moyce figures
# are in each run's summary.json, scene_figures).
#   surfview sweep sweeps/convergence.yaml --out sweeps-out/convergence
scene: dambreak
runs:
  - {physics.h: 0.04}
  - {physics.h: 0.03}
  - {physics.h: 0.02}

# Resolution study on the dam break against Martin & Moyce: h = 0.04, 0.03, 0.02 (runs.csv and
# error_vs_runtime.png give the surge front's largest relative error against run time).
#   surfview sweep sweeps/convergence.yaml --out sweeps-out/convergence
scene: dambreak
runs:
  - {physics.h: 0.04}
  - {physics.h: 0.03}
  - {physics.h: 0.02}

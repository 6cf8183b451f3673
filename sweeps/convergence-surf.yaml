# Resolution study on the surf scene at sigma = 10, Z~ = -0.4: h = 0.04, 0.03, 0.02.
#   surfview sweep sweeps/convergence-surf.yaml --out sweeps-out/convergence-surf
scene: surf
runs:
  - {physics.h: 0.04}
  - {physics.h: 0.03}
  - {physics.h: 0.02}

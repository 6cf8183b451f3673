# SPHERIC Test 2, the first 2 s, at 20 and 30 particles over the 0.55-m column (dx = 0.55/20 and
# 0.55/30 m, the latter the spec's), h = dx and h = 1.6 dx, with the present scheme (Monaghan's
# artificial viscosity and Fourtakas' density diffusion) and with the Riemann solver's
# (physics.scheme: riemann, Zhang, Hu & Adams 2017): P1's arrival, 5-ms peak and 0.5-2 s mean,
# H1-H4, the front and the wall time of each (docs/smoothing-ratio.md, docs/validation.md).
#   surfview sweep sweeps/scheme-spheric2.yaml --out sweeps-out/scheme-spheric2 --workers 1 --no-record
#   python studies/smoothing_ratio.py sweeps-out/scheme-spheric2
scene: spheric2
name: scheme-spheric2
set:
  run.duration: 2.0
runs:
  - {physics.h: 0.0275, physics.smoothing_ratio: 1.0}
  - {physics.h: 0.044, physics.smoothing_ratio: 1.6}
  - {physics.h: 0.0183333333, physics.smoothing_ratio: 1.0}
  - {physics.h: 0.0293333333, physics.smoothing_ratio: 1.6}
  - {physics.scheme: riemann, physics.h: 0.0275, physics.smoothing_ratio: 1.0}
  - {physics.scheme: riemann, physics.h: 0.044, physics.smoothing_ratio: 1.6}
  - {physics.scheme: riemann, physics.h: 0.0183333333, physics.smoothing_ratio: 1.0}
  - {physics.scheme: riemann, physics.h: 0.0293333333, physics.smoothing_ratio: 1.6}

# SPHERIC Test 2 at the scene's h = 1.6 dx, finer: 25 and 30 (the spec's) particles over the
# column, the first 0.7 s, P1's arrival and 5-ms peak (docs/smoothing-ratio.md).
#   surfview sweep sweeps/smoothing-spheric2-fine.yaml --out sweeps-out/smoothing-spheric2-fine --workers 1 --no-record
scene: spheric2
name: smoothing-spheric2-fine
set:
  run.duration: 0.7
runs:
  - {physics.h: 0.0352, physics.smoothing_ratio: 1.6}
  - {physics.h: 0.0293333333, physics.smoothing_ratio: 1.6}

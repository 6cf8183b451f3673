# SPHERIC Test 2 at h/dx = 1.6 and 2.0, the first 2 s: P1's mean over 0.5-2.0 s beside its
# arrival and 5-ms peak, at 15 and 20 particles over the column (dx = 0.55/15, 0.55/20 m); and at
# 15 with P1 sampled 0.625 h out from the box (one spacing dx, as at h/dx = 1) instead of one h
# (docs/smoothing-ratio.md).
#   surfview sweep sweeps/smoothing-spheric2-mean.yaml --out sweeps-out/smoothing-spheric2-mean --workers 1 --no-record
scene: spheric2
name: smoothing-spheric2-mean
set:
  run.duration: 2.0
runs:
  - {physics.h: 0.05866666667, physics.smoothing_ratio: 1.6}
  - {physics.h: 0.05866666667, physics.smoothing_ratio: 1.6, observe.pressure_probes.0.standoff: 0.625}
  - {physics.h: 0.044, physics.smoothing_ratio: 1.6}
  - {physics.h: 0.07333333333, physics.smoothing_ratio: 2.0}

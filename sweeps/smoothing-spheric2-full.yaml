# SPHERIC Test 2 at h/dx = 1.6, 20 particles over the column (dx = 0.0275 m, h = 0.044 m), the
# whole 6 s: P1's arrival, 5-ms peak and mean and H1-H4 against the experiment
# (docs/smoothing-ratio.md).
#   surfview sweep sweeps/smoothing-spheric2-full.yaml --out sweeps-out/smoothing-spheric2-full --workers 1 --no-record
scene: spheric2
name: smoothing-spheric2-full
runs:
  - {physics.h: 0.044, physics.smoothing_ratio: 1.6}

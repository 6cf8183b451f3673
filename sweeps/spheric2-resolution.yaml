# SPHERIC Test 2 at three resolutions: 15, 20 and 30 particles over the 0.55-m column (the last
# is the spec's discretisation), at h = dx (the scene's own is h = 1.6 dx, docs/smoothing-ratio.md).
# spheric2.md gives P1's arrival, 5-ms peak and 0.5-2.0 s mean and H1-H4's mean |H - H_exp|
# against Kleefsman et al. (2005) with the wall time of each run;
# spheric2-pressure.png and spheric2-heights.png plot the probes against the experiment.
#   surfview sweep sweeps/spheric2-resolution.yaml --out sweeps-out/spheric2 --workers 1 --no-record
scene: spheric2
set:
  physics.smoothing_ratio: 1.0
runs:
  - {physics.h: 0.0366666667}
  - {physics.h: 0.0275}
  - {physics.h: 0.0183333333}

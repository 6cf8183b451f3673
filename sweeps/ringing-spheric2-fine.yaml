# SPHERIC Test 2 at the spec's 30 particles over the column and the scene's h = 1.6 dx: a
# stiffer fluid against the impact's ringing (docs/smoothing-ratio.md). At c = 45 m/s the
# ringing's period is about 12 ms, longer than the benchmark's 5-ms window; c = 90 m/s halves
# it (the adaptive step halves with c), the first 0.7 s.
#   surfview sweep sweeps/ringing-spheric2-fine.yaml --out sweeps-out/ringing-spheric2-fine --workers 1 --no-record
scene: spheric2
name: ringing-spheric2-fine
set:
  run.duration: 0.7
runs:
  - {physics.sound_speed: 90.0}

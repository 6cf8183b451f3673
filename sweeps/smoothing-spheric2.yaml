# SPHERIC Test 2's impact at h/dx = 1.0 (the paper's), 1.3 and 1.6, at 15 and 20 particles
# over the 0.55-m column (dx = 0.55/15 and 0.55/20 m), h = ratio x dx: the first 0.7 s, which
# hold P1's arrival (0.394 s in the experiment) and its 5-ms peak (docs/smoothing-ratio.md):
#   surfview sweep sweeps/smoothing-spheric2.yaml --out sweeps-out/smoothing-spheric2 --workers 1 --no-record
#   python studies/smoothing_ratio.py sweeps-out/smoothing-dambreak sweeps-out/smoothing-spheric2
scene: spheric2
name: smoothing-spheric2
set:
  run.duration: 0.7
runs:
  - {physics.h: 0.03666666667, physics.smoothing_ratio: 1.0}
  - {physics.h: 0.04766666667, physics.smoothing_ratio: 1.3}
  - {physics.h: 0.05866666667, physics.smoothing_ratio: 1.6}
  - {physics.h: 0.0275, physics.smoothing_ratio: 1.0}
  - {physics.h: 0.03575, physics.smoothing_ratio: 1.3}
  - {physics.h: 0.044, physics.smoothing_ratio: 1.6}

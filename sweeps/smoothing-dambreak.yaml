# The dam break against Martin & Moyce at h/dx = 1.0 (the paper's), 1.3 and 1.6, at two
# resolutions: 10 and 20 particles over the column's width a = 0.2 m (dx = 0.02 and 0.01 m),
# h = ratio x dx (docs/smoothing-ratio.md):
#   surfview sweep sweeps/smoothing-dambreak.yaml --out sweeps-out/smoothing-dambreak --workers 1 --no-record
#   python studies/smoothing_ratio.py sweeps-out/smoothing-dambreak sweeps-out/smoothing-spheric2
scene: dambreak
name: smoothing-dambreak
runs:
  - {physics.h: 0.02, physics.smoothing_ratio: 1.0}
  - {physics.h: 0.026, physics.smoothing_ratio: 1.3}
  - {physics.h: 0.032, physics.smoothing_ratio: 1.6}
  - {physics.h: 0.01, physics.smoothing_ratio: 1.0}
  - {physics.h: 0.013, physics.smoothing_ratio: 1.3}
  - {physics.h: 0.016, physics.smoothing_ratio: 1.6}

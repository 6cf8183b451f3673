# The dam break against Martin & Moyce with each option of sweeps/scheme-spheric2.yaml: the
# present scheme with its wall friction (the scene's) and free slip (spheric2's), and the
# Riemann scheme (free slip by its walls), at h = dx and h = 1.6 dx, 10 and 20 particles over
# the column's width a = 0.2 m (dx = 0.02 and 0.01 m); the front's largest error as it runs,
# before the gate's delay is fitted, and after (docs/smoothing-ratio.md):
#   surfview sweep sweeps/scheme-dambreak.yaml --out sweeps-out/scheme-dambreak --workers 1 --no-record
#   python studies/smoothing_ratio.py sweeps-out/scheme-dambreak
scene: dambreak
name: scheme-dambreak
runs:
  - {physics.h: 0.02, physics.smoothing_ratio: 1.0}
  - {physics.h: 0.02, physics.smoothing_ratio: 1.0, physics.wall_viscosity: 0.0}
  - {physics.h: 0.02, physics.smoothing_ratio: 1.0, physics.scheme: riemann}
  - {physics.h: 0.032, physics.smoothing_ratio: 1.6}
  - {physics.h: 0.032, physics.smoothing_ratio: 1.6, physics.wall_viscosity: 0.0}
  - {physics.h: 0.032, physics.smoothing_ratio: 1.6, physics.scheme: riemann}
  - {physics.h: 0.01, physics.smoothing_ratio: 1.0}
  - {physics.h: 0.01, physics.smoothing_ratio: 1.0, physics.wall_viscosity: 0.0}
  - {physics.h: 0.01, physics.smoothing_ratio: 1.0, physics.scheme: riemann}
  - {physics.h: 0.016, physics.smoothing_ratio: 1.6}
  - {physics.h: 0.016, physics.smoothing_ratio: 1.6, physics.wall_viscosity: 0.0}
  - {physics.h: 0.016, physics.smoothing_ratio: 1.6, physics.scheme: riemann}

# Table 1's sigma = 10 row on `surf` at h/dx = 1.0 (the paper's) and 1.6 (SPHERIC Test 2's
# choice), the paper's particles (dx = 0.02 m) either way, h = ratio x dx (the step follows h),
# 10 s each (docs/smoothing-ratio.md):
#   surfview sweep sweeps/smoothing-surf.yaml --out sweeps-out/smoothing-surf --workers 2 --no-record
#   python studies/smoothing_ratio.py sweeps-out/smoothing-surf
scene: surf
name: smoothing-surf
runs:
  - {physics.h: 0.02, physics.smoothing_ratio: 1.0, controller.z_target: -0.6}
  - {physics.h: 0.02, physics.smoothing_ratio: 1.0, controller.z_target: -0.5}
  - {physics.h: 0.02, physics.smoothing_ratio: 1.0, controller.z_target: -0.4}
  - {physics.h: 0.02, physics.smoothing_ratio: 1.0, controller.z_target: -0.3}
  - {physics.h: 0.02, physics.smoothing_ratio: 1.0, controller.z_target: -0.2}
  - {physics.h: 0.032, physics.smoothing_ratio: 1.6, controller.z_target: -0.6}
  - {physics.h: 0.032, physics.smoothing_ratio: 1.6, controller.z_target: -0.5}
  - {physics.h: 0.032, physics.smoothing_ratio: 1.6, controller.z_target: -0.4}
  - {physics.h: 0.032, physics.smoothing_ratio: 1.6, controller.z_target: -0.3}
  - {physics.h: 0.032, physics.smoothing_ratio: 1.6, controller.z_target: -0.2}

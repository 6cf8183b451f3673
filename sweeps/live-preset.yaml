# The viewer's live preset (surfview run surf --preset live: its overrides, as
# surfview/scene/presets.py defines them) at Table 1's five targets, sigma = 10, 10 s each:
# the point of docs/resolution.md the preset was chosen on.
#   surfview sweep sweeps/live-preset.yaml --no-record
# 5 runs, about 1 min on two cores.
scene: surf
name: live-preset
set:
  physics.h: 0.035
  physics.sound_speed: 15.0
  time.dt: 0.0011
grid:
  controller.sigma: [10]
  controller.z_target: [-0.6, -0.5, -0.4, -0.3, -0.2]

# Stability map of the fixed time step on the dam break: sound speed c x time step dt, 0.5 s each.
#   surfview sweep sweeps/stability-dambreak.yaml --no-record
# Each run is completed (stable) or stops with its status at the step where it failed;
# stability_map.png draws them against the Courant limit the check predicts. 28 short runs,
# about 3 min on two cores.
scene: dambreak
name: stability-dambreak
set:
  run.duration: 0.5
  time.allow_unstable: true
grid:
  physics.sound_speed: [10, 20, 40, 80]
  time.dt: [0.000125, 0.00025, 0.0005, 0.001, 0.0015, 0.002, 0.003]

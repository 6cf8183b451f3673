# Stability map of the fixed time step on the surf scene: sound speed c x time step dt, 0.3 s of
# relaxation and 1 s after release each (the controller on, sigma = 10, Z~ = -0.4).
#   surfview sweep sweeps/stability-surf.yaml --no-record
# 16 runs, about 6 min on two cores.
scene: surf
name: stability-surf
set:
  run.duration: 1.0
  relaxation.duration: 0.3
  time.allow_unstable: true
grid:
  physics.sound_speed: [10, 20, 40, 80]
  time.dt: [0.00025, 0.0005, 0.001, 0.0015]

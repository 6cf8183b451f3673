# surf with the paper's literal choice for the surfer: the weight W as two forces T W and
# (1 - T) W at the board's ends, and no mass of the surfer's riding on the board
# (surfer.carried: false), so the board's mass and pitch inertia are its own (0.115 kg; the
# surfer's 8 N / g would be 19.7 times its pitch inertia). Everything else, and why, is
# surf.yaml's. Table 1's high-sigma side on it: docs/table1-surf-paper.md
# (sweeps/table1-literal.yaml); at sigma = 10 it holds every target as surf does.
scene:
  name: surf-paper
  description: "surf as the paper states it: the surfer's weight as forces only, no carried mass"
physics:
  h: 0.02
  sound_speed: 20.0
  viscosity_alpha: 0.05
  wall_viscosity: 0.2
  density_diffusion: fourtakas
time:
  stepping: fixed
  dt: 0.0005
run:
  duration: 10.0
watchdog:
  # splashes off the pitching board stretch single particles: those leaving DualSPHysics'
  # RhopOut band (0.3) are removed as there, and so is one thrown alone into the air faster
  # than 0.5 c; a run losing more than 1 % of its fluid that way within one second (the
  # removal_window: the inflow renews the water, so the splash is a rate) stops as diverged
  density_band: 0.3
  out_of_band: remove
  too_fast: remove
domain:
  min: [-0.1, -0.3, -1.3]
  max: [0.4, 1.0, 0.55]
fluid:
  - min: [0.0, 0.0, -1.1]
    max: [0.3, 0.08, 0.1]
    velocity: [0.0, 0.0, 2.5]
walls:
  - kind: ramp
    min: [0.0, 0.0, -1.2]
    max: [0.3, 0.0, 0.25]
    rise_start: -0.9
    rise_end: 0.05
    slope: 0.155
  - kind: slab
    min: [-0.04, -0.04, -1.2]
    max: [0.0, 0.4, 0.25]
  - kind: slab
    min: [0.3, -0.04, -1.2]
    max: [0.34, 0.4, 0.25]
inflow:
  z: -1.1
  x: [0.0, 0.3]
  y: [0.0, 0.08]
  speed: 2.5
free_boundary:
  min: [0.0, -0.1, -1.1]
  max: [0.3, 0.8, 0.1]
board:
  size: [0.12, 0.04, 0.24]
  center: [0.15, 0.24, -0.4]
  pitch: -0.05
  density: 100.0
  coupling: momentum
  motion: planar
surfer:
  weight: 8.0
  contact_inset: 0.0
  carried: false
controller:
  sigma: 10.0
  z_target: -0.4
  mu: 5.0
  theta_target: -0.04
  theta_max: 0.05
relaxation:
  duration: 1.0
observe:
  sample_interval: 0.01

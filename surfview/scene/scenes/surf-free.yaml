# surf without the controller (the paper's Fig. 6): the same sheet wave, board and surfer,
# who stands still (T = 0.5, the weight split evenly). See surf.yaml for the geometry.
scene:
  name: surf-free
  description: "The same sheet wave and board without the controller (the paper's Fig. 6)"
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
  carried: true
relaxation:
  duration: 1.0
observe:
  sample_interval: 0.01

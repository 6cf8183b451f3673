# A free board in still water: it must settle at its Archimedes draft.
# 0.2 m of water in a 0.3 m (x) by 0.6 m (z) tank; the board (0.12 x 0.04 x 0.24 m, 144
# particles) starts with its bottom at the free surface and is released after 0.3 s of
# settling. At rho_b = 100 its draft is rho_b/rho0 x thickness = 4 mm, a fifth of a particle
# spacing; --set board.density=500 gives half its thickness, 20 mm.
# At h = 0.02 m: about 4,300 fluid particles. Cost: about 15 s of CPU on 2 cores.
scene:
  name: floating-board
  description: "A free board in still water settling at its Archimedes draft"
physics:
  h: 0.02
  sound_speed: 20.0
  viscosity_alpha: 0.05
  density_diffusion: fourtakas
time:
  stepping: fixed
  dt: 0.0005
run:
  duration: 2.0
domain:
  min: [-0.1, -0.1, -0.1]
  max: [0.4, 0.6, 0.7]
fluid:
  - min: [0.0, 0.0, 0.0]
    max: [0.3, 0.2, 0.6]
walls:
  - kind: tank
    min: [0.0, 0.0, 0.0]
    max: [0.3, 0.4, 0.6]
board:
  size: [0.12, 0.04, 0.24]
  center: [0.15, 0.22, 0.3]
  pitch: 0.0
  density: 100.0
  coupling: momentum
  motion: planar
relaxation:
  duration: 0.3
observe:
  sample_interval: 0.01

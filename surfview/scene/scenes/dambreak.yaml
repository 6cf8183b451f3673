# Collapse of a water column (Martin & Moyce 1952, Phil. Trans. R. Soc. A 244), in 3-D.
# Column of width a = 0.2 m and height 2a against the back wall of a 1.0 m long tank, 0.2 m
# deep; the surge front is compared with the experiment in T = t*sqrt(2g/a), Z = x/a.
# At the paper's h = 0.02 m: 2,000 fluid particles. Cost: about 10 s of CPU on 2 cores.
scene:
  name: dambreak
  description: "Martin & Moyce dam break, column a x 2a, front compared with the experiment"
physics:
  h: 0.02
  sound_speed: 20.0
  viscosity_alpha: 0.05
  density_diffusion: fourtakas
time:
  stepping: fixed
  dt: 0.0005
run:
  duration: 0.5
domain:
  min: [-0.1, -0.1, -0.1]
  max: [1.1, 1.0, 0.3]
fluid:
  - min: [0.0, 0.0, 0.0]
    max: [0.2, 0.4, 0.2]
walls:
  - kind: tank
    min: [0.0, 0.0, 0.0]
    max: [1.0, 0.6, 0.2]
observe:
  sample_interval: 0.005
  surge_front: true

# The paper's system on a sheet wave (as in a FlowRider): water enters at z = -1.0 m with
# V_f = 2.5 m/s along +z, 8 cm deep in a channel 0.2 m wide, runs up a ramp that rises at
# 0.2 rad from z = -0.6 to -0.1 m and leaves at the crest through the ghost-point free
# boundary (outlet at z = -0.05; with the outlet farther on, the flow over the flat top chokes
# and water piles up on the ramp). The board (0.12 x 0.04 x 0.24 m, rho_b = 100, nose at +z)
# starts at z = -0.4 m whatever the target; the ODE controller and the surfer's weight shift
# steer it.
#
# Why these values (measured with the board held at z = -0.4 for 1 s, W = 4 N): the net force
# along the flow against the board's inclination is
#     theta  -0.45   -0.35   -0.25   -0.15  rad
#     F_z    +5.8    +1.14   -0.22   -0.84  N
# A nose-up board catches the sheet and is pushed downstream; flattening it lets gravity pull it
# back down the ramp: dF_z/dtheta < 0, the sign of the paper's plant dV/dt = -mu theta. The
# force crosses zero near theta = -0.27, the trim: theta_target = -0.27; theta_max = -0.12
# caps the nose-down target. mu = 15 sets a = 60/mu = 4 and b = 46/mu = 3; W = 4 N;
# wall_viscosity = 0.2 lowers the channel's wall friction so that inflow and outflow balance.
# This does not yet hold the board: the surfer's weight shift cannot hold the inclination
# against the sheet's pitching moment (README, "The surfing system").
# Measured at sigma = 10 (10 s each): see README, "The surfing system".
scene:
  name: surf
  description: "The surfing system: board on a sheet wave, ODE controller and weight shift"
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
  # splashes off the pitching board stretch a few particles; 0.3 is DualSPHysics' RhopOut band
  density_band: 0.3
domain:
  min: [-0.1, -0.3, -1.2]
  max: [0.3, 1.0, 0.5]
fluid:
  - min: [0.0, 0.0, -1.0]
    max: [0.2, 0.08, 0.1]
    velocity: [0.0, 0.0, 2.5]
walls:
  - kind: ramp
    min: [0.0, 0.0, -1.1]
    max: [0.2, 0.0, 0.2]
    rise_start: -0.6
    rise_end: -0.1
    slope: 0.2
  - kind: slab
    min: [-0.04, -0.04, -1.1]
    max: [0.0, 0.4, 0.2]
  - kind: slab
    min: [0.2, -0.04, -1.1]
    max: [0.24, 0.4, 0.2]
inflow:
  z: -1.0
  x: [0.0, 0.2]
  y: [0.0, 0.08]
  speed: 2.5
free_boundary:
  min: [0.0, -0.1, -1.0]
  max: [0.2, 0.6, -0.05]
board:
  size: [0.12, 0.04, 0.24]
  center: [0.1, 0.24, -0.4]
  pitch: -0.27
  density: 100.0
  coupling: momentum
  motion: planar
surfer:
  weight: 4.0
  contact_inset: 0.02
controller:
  sigma: 10.0
  z_target: -0.4
  mu: 15.0
  theta_target: -0.27
  theta_max: -0.12
relaxation:
  duration: 1.0
observe:
  sample_interval: 0.01

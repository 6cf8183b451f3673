# The paper's system on a sheet wave (as in a FlowRider): water enters at z = -1.0 m with
# V_f = 2.5 m/s along +z, 8 cm deep in a channel 0.3 m wide, runs up a ramp that rises at
# 0.2 rad from z = -0.6 to -0.1 m and leaves at the crest through the ghost-point free
# boundary (outlet at z = -0.05; with the outlet farther on, the flow over the flat top chokes
# and water piles up on the ramp). The board (0.12 x 0.04 x 0.24 m, rho_b = 100, nose at +z)
# starts at z = -0.4 m whatever the target; the ODE controller and the surfer's weight shift
# steer it. The surfer (W = 8 N) stands at the board's ends (contact_inset 0) and their mass
# W/g rides on the board (surfer.carried): without it a 0.115-kg board under 8 N of forces
# pitches and surges far faster than any weight shift can follow.
#
# Why these values. With the board held at z = -0.4 (python studies/board_force_vs_pitch.py,
# in the 0.2-m channel this scene first had) the force along the flow against the inclination
# is
#     theta   -0.3   -0.2   -0.1    0.0    0.1   rad
#     F_z     +7.1   +9.2   -1.0   -0.5   +0.4   N
# Flatter than about -0.15 the board planes on the sheet: the pressure on its bottom is normal
# to it, so F_z ~ N sin(theta) with N ~ 9 N the load, and nose-down (theta > 0) pushes it
# downstream: the plant is dV/dt = +(N/M) theta, the opposite sign of the paper's, with
# N/M ~ 9.1 N / 0.93 kg ~ 10. mu = -5 (a = 60/mu = -12, b = -9.2) asks for twice the plant's
# gain, which keeps the paper's loop stable (its polynomial s^3 + 12 s^2 + 46 r s + 60 r is
# stable for any r = plant gain / mu > 0) and halves the steady offset that a trim theta~ away
# from the sheet's own costs: Z - Z~ = 12 (theta_trim - theta~) / a. theta~ = 0.05 is the trim
# near z = -0.4; theta_m = 0.35 caps the nose-down target. More nose-up than about -0.15 (less
# when the board runs downstream) the blunt tail dips into the sheet, the stagnation pressure on
# it pushes the board downstream hard (F_z jumps by 10 N) and the controller, which asks for
# still more nose-up to brake, loses it: the plant's cliff. The 0.3-m channel lets the water
# pass beside the board; in a 0.2-m one the water banked up behind the board until it was swept
# away after 7-9 s. wall_viscosity = 0.2 lowers the channel's wall friction so that inflow and
# outflow balance.
# Measured at sigma = 10: README, "Where the surfing scene stands".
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
  # splashes off the pitching board stretch single particles: those leaving DualSPHysics'
  # RhopOut band (0.3) are removed as there; a run losing more than 1 % of its fluid that way
  # stops as diverged
  density_band: 0.3
  out_of_band: remove
domain:
  min: [-0.1, -0.3, -1.2]
  max: [0.4, 1.0, 0.5]
fluid:
  - min: [0.0, 0.0, -1.0]
    max: [0.3, 0.08, 0.1]
    velocity: [0.0, 0.0, 2.5]
walls:
  - kind: ramp
    min: [0.0, 0.0, -1.1]
    max: [0.3, 0.0, 0.2]
    rise_start: -0.6
    rise_end: -0.1
    slope: 0.2
  - kind: slab
    min: [-0.04, -0.04, -1.1]
    max: [0.0, 0.4, 0.2]
  - kind: slab
    min: [0.3, -0.04, -1.1]
    max: [0.34, 0.4, 0.2]
inflow:
  z: -1.0
  x: [0.0, 0.3]
  y: [0.0, 0.08]
  speed: 2.5
free_boundary:
  min: [0.0, -0.1, -1.0]
  max: [0.3, 0.6, -0.05]
board:
  size: [0.12, 0.04, 0.24]
  center: [0.15, 0.24, -0.4]
  pitch: 0.05
  density: 100.0
  coupling: momentum
  motion: planar
surfer:
  weight: 8.0
  contact_inset: 0.0
  carried: true
controller:
  sigma: 10.0
  z_target: -0.4
  mu: -5.0
  theta_target: 0.05
  theta_max: 0.35
relaxation:
  duration: 1.0
observe:
  sample_interval: 0.01

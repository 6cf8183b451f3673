# The paper's system on a sheet wave (as in a FlowRider): water enters at z = -1.1 m with
# V_f = 2.5 m/s along +z, 8 cm deep in a channel 0.3 m wide, runs up a smooth ramp that rises
# at 0.155 rad from z = -0.9 to +0.05 m (0.148 m in all) and leaves at z = +0.1 through the
# ghost-point free boundary. The board (0.12 x 0.04 x 0.24 m, rho_b = 100, its nose upstream
# at -z) starts at z = -0.4 m whatever the target; the ODE controller and the surfer's weight
# shift steer it. The surfer (W = 8 N) stands at the board's ends (contact_inset 0) and their mass W/g
# rides on the board (surfer.carried): without it a 0.115-kg board under 8 N of forces
# pitches and surges far faster than any weight shift can follow.
#
# Why this ramp. The board must sit on the slope at every target of Table 1: from the nose at
# Z~ = -0.6 (z = -0.72) to the tail at Z~ = -0.2 (z = -0.08), with room on both sides, because
# the sheet bends at the toe and falls away at the crest and the board is not held there. How
# high a ramp the sheet can climb is set by its energy: a sheet of depth d and speed v, with
# q = v d, passes a rise of at most d + v^2/2g - 1.5 (q^2/g)^(1/3) = 0.159 m for d = 0.08 m,
# V_f = 2.5 m/s; past that it chokes, a hydraulic jump runs up the ramp and the water piles up
# behind the board. The rise left for 0.95 m of ramp gives the slope. The bed's particles hang
# from the sloping surface (a lattice cut at the surface would make a staircase of 2-cm steps
# that costs the sheet a fifth of its head, tests/simulation/test_sheet_flow.py).
#
# Why these controller values. The nose is the upstream (-z) end, facing the oncoming water.
# Flatter than about 0.1 rad nose-up the board planes on the sheet and nose-up (theta < 0)
# pushes it downstream: the plant is dV/dt = -k theta with k ~ 10 s^-2, the paper's sign, so
# mu = 5 as in the paper (a = 60/mu = 12, b = 9.2; the loop's polynomial s^3 + 12 s^2 + 46 r s
# + 60 r is stable for any r = k/mu > 0). The controller settles where dtheta/dt = 0,
# Z - Z~ = 12 (theta_trim - theta~)/a with theta_trim the pitch at which the sheet holds the
# board; theta~ = -0.04 is the trim measured over the targets (docs/surfing.md, "Where the surfing
# scene stands", gives the figures and the command). More nose-down than about 0.1 the blunt
# nose digs into the oncoming sheet (it pearls), the stagnation pressure on it pushes the board
# downstream hard, and a controller that asks for more nose-down to brake loses it: the
# plant's cliff. Released 0.2 m from Z~ = -0.6, the controller asks for +0.2 rad at once, over
# that edge; the paper's theta_m, which caps the target at min(theta, theta_m) "to prevent a
# surfing board becomes too inclined that can cause a surfing board sunk", is set to 0.05 so
# that the surfer does not lean forward past it. The 0.3-m channel lets the water pass
# beside the board; wall_viscosity = 0.2 lowers the channel's wall friction.
# Measured at sigma = 10: docs/surfing.md, "Where the surfing scene stands".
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

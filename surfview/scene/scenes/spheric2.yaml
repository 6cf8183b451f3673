# SPHERIC Benchmark Test 2 (Issa & Violeau 2006): the dam break onto a box of Kleefsman et al.
# (2005), J. Comput. Phys. 206, 363-393, against the experiment's pressure P1 and heights H1-H4.
#
# Axes: x along the tank, y up, z across (the spec's x, z, y). A 3.22 x 1.0 x 1.0 m tank with an
# open roof; 1.228 x 0.55 x 1.0 m of water at its far end (x = 1.992 ... 3.22), at rest, the door
# in front of it gone at t = 0 (it was lifted "almost instantaneously"); a 0.161 x 0.161 x 0.403 m
# box at x = 0.6635 ... 0.8245, z = 0.295 ... 0.698, its face at x = 0.8245 looking at the water.
# P1-P4 on that face at heights 0.021, 0.061, 0.101, 0.141 m, P5-P8 on the box's top 0.021 ...
# 0.141 m back from that face's top edge, both on the line 0.176 m from the box's side at
# z = 0.295; H1-H4 vertical lines on the tank's centre line z = 0.5 at x = 0.496, 0.992, 1.488,
# 2.638 (H4 inside the column).
#
# Choices:
# - dx = 0.55/30 m: the spec's discretisation, 30 particles over the column's height (67 x 30 x
#   55 = 110,550 fluid particles here), and h = 1.6 dx (smoothing_ratio; the paper's surfing
#   scenes keep h = dx). At h = dx the first impact rings acoustically and P1's 5-ms peak is
#   +55 % (15 particles over the column) to +108 % (30) over the experiment's; at h = 1.6 dx,
#   20 particles over the column, it is +10 % and P1's 0.5-2 s mean -2 % (+8 % at h = dx),
#   at 2.3 x the wall time; the ringing still sharpens with resolution, +34 % at 25 and +85 %
#   at the spec's 30 (+108 % at h = dx), so 1.6 is better at every resolution measured and in
#   the benchmark's band only up to 20 (docs/smoothing-ratio.md). 1.3 does not damp the
#   ringing, 2.0 overdamps it (-39 % at 15). Coarser: --set physics.h=0.058667 (15 particles)
#   or 0.044 (20), h = 1.6 x 0.55/n; sweeps/spheric2-resolution.yaml runs 15, 20 and 30 at
#   h = dx.
# - density_diffusion = fourtakas, shifting = 0 (the defaults): at 30 particles Antuono's
#   delta-SPH makes the peak worse (+127 %) and particle shifting at A = 2 better (+54 %), still
#   out of band, with its effect on P1's mean unmeasured, and neither runs on the cuda backend
#   (docs/smoothing-ratio.md); --set physics.shifting=2 on the CPU.
# - scheme = monaghan (the default): the Riemann solver's scheme (--set physics.scheme=riemann,
#   Zhang, Hu & Adams 2017) brings P1's arrival 6-10 ms nearer at h = dx and makes the peak,
#   P1's mean and the heights worse; at h = 1.6 dx it is worse on every figure at 30 particles
#   (sweeps/scheme-spheric2.yaml, docs/smoothing-ratio.md).
# - sound_speed = 45 m/s: the fastest water is the surge front, about 2 sqrt(g H) = 4.6 m/s, and
#   c >= 10 u_max keeps the density within about 1 % (Mach^2); each step costs in proportion to c.
# - wall_viscosity = 0 (free slip): at the flow's Reynolds number (3 m/s over 0.1 m in water,
#   about 3e5) the walls' boundary layer is far thinner than a spacing, and the artificial
#   viscosity acting as wall friction held the surge front back: P1's arrival moved 23 ms later
#   with it at 15 particles over the column.
# - time.stepping = adaptive at the project's Courant coefficient: the acoustic limit follows h,
#   about 3.5e-4 s a step at the spec's dx and h = 1.6 dx (2.2e-4 s at h = dx; 5.4e-4 s at 20
#   particles over the column).
# - sample_interval = 1 ms, the experiment's rate: P1's 5-ms running mean then averages five
#   samples, as it does on the experiment's record.
# - watchdog.out_of_band = remove: at the impacts single splash particles are thrown off at
#   densities outside the band; they are removed (as DualSPHysics' RhopOut does) instead of
#   stopping the run. The domain reaches 3 m up so that the sheet climbing the wall at x = 0
#   and falling back stays inside it (the tank's roof is open); out_of_domain = remove takes
#   out the odd particle that still leaves it (at 20 particles over the column one did at
#   t = 1.2 s and, with stop, ended the run). Both count against max_removed_fraction (1 %).
# - the recording keeps a fluid frame every 250 steps (about 11 frames a second at h = 1.6 dx):
#   the full fluid is 1.3 MB a frame.
scene:
  name: spheric2
  description: "SPHERIC Test 2: dam break onto a box, P1-P8 and H1-H4 against Kleefsman et al. (2005)"
physics:
  h: 0.0293333333
  smoothing_ratio: 1.6
  sound_speed: 45.0
  viscosity_alpha: 0.05
  wall_viscosity: 0.0
  density_diffusion: fourtakas
time:
  stepping: adaptive
run:
  duration: 6.0
  record_fluid_every: 250
watchdog:
  out_of_band: remove
  out_of_domain: remove
domain:
  min: [-0.2, -0.2, -0.2]
  max: [3.45, 3.0, 1.2]
fluid:
  - min: [1.992, 0.0, 0.0]
    max: [3.22, 0.55, 1.0]
walls:
  - kind: tank
    min: [0.0, 0.0, 0.0]
    max: [3.22, 1.0, 1.0]
  - kind: solid
    min: [0.6635, 0.0, 0.295]
    max: [0.8245, 0.161, 0.698]
observe:
  sample_interval: 0.001
  experiment: spheric2
  pressure_probes:
    - {name: P1, point: [0.8245, 0.021, 0.471], normal: [1, 0, 0]}
    - {name: P2, point: [0.8245, 0.061, 0.471], normal: [1, 0, 0]}
    - {name: P3, point: [0.8245, 0.101, 0.471], normal: [1, 0, 0]}
    - {name: P4, point: [0.8245, 0.141, 0.471], normal: [1, 0, 0]}
    - {name: P5, point: [0.8035, 0.161, 0.471], normal: [0, 1, 0]}
    - {name: P6, point: [0.7635, 0.161, 0.471], normal: [0, 1, 0]}
    - {name: P7, point: [0.7235, 0.161, 0.471], normal: [0, 1, 0]}
    - {name: P8, point: [0.6835, 0.161, 0.471], normal: [0, 1, 0]}
  height_probes:
    - {name: H1, x: 0.496, z: 0.5, bottom: 0.0, top: 1.0}
    - {name: H2, x: 0.992, z: 0.5, bottom: 0.0, top: 1.0}
    - {name: H3, x: 1.488, z: 0.5, bottom: 0.0, top: 1.0}
    - {name: H4, x: 2.638, z: 0.5, bottom: 0.0, top: 1.0}

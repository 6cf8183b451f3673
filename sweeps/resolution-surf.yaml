# Error against run time on the surf scene (docs/resolution.md): five resolutions from the
# old preview's h = 0.04 to h = 0.0167, sigma = 10 (the paper's best), the five targets of
# Table 1, 10 s each. The fixed step follows h (the scene's Courant number). The finest run at
# each target is the reference of the discretisation error.
#   surfview sweep sweeps/resolution-surf.yaml --no-record
#   surfview report sweeps-out/resolution-surf      # resolution.png, resolution.csv, index.html
# 25 runs, about 25 min on two cores; the h = 0.02 row is Table 1's sigma = 10 row.
scene: surf
name: resolution-surf
grid:
  physics.h: [0.04, 0.03, 0.025, 0.02, 0.0167]
  controller.sigma: [10]
  controller.z_target: [-0.6, -0.5, -0.4, -0.3, -0.2]

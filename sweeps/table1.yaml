# The paper's Table 1: sigma x Z~ on the surf scene, 10 s each (the scene's run.duration).
# 40 runs of about 4.5 min of wall time each for a held board with one thread; two workers
# share the two cores:
#   surfview sweep sweeps/table1.yaml --out sweeps-out/table1 --workers 2 --no-record
scene: surf
grid:
  controller.sigma: [0.5, 1, 2, 5, 10, 20, 50, 100]
  controller.z_target: [-0.6, -0.5, -0.4, -0.3, -0.2]

# The core of sweeps/pid.yaml: K_p = 20, K_i and K_d around it, on the five targets of Table 1,
# 10 s each (K_i = K_d = 0 is sigma = 20 of the Table 1 sweep, the baseline).
#   surfview sweep sweeps/pid-quick.yaml --no-record
# 20 runs, about 40 min on two cores.
scene: surf
name: pid-quick
baseline: sweeps-out/table1
set:
  controller.law: pid
  controller.sigma: 20
grid:
  controller.ki: [40, 200]
  controller.kd: [0, 0.1]
  controller.z_target: [-0.6, -0.5, -0.4, -0.3, -0.2]

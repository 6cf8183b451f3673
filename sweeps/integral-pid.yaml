# The outer integral (k_I = 1 1/s) with the PID weight shift on top (K_p = 10, K_i = 20, the
# best of sweeps/pid-quick.yaml) on the five targets of Table 1, 10 s each, against the
# sigma = 10 row:
#   surfview sweep sweeps/integral-pid.yaml --no-record
# 5 runs, about 6.5 min on two cores.
scene: surf
name: integral-pid
baseline: sweeps-out/sigma10
set:
  controller.sigma: 10
  controller.integral: 1
  controller.law: pid
  controller.ki: 20
grid:
  controller.z_target: [-0.6, -0.5, -0.4, -0.3, -0.2]

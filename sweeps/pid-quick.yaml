# The core of sweeps/pid.yaml: K_p = 10 (Table 1's best sigma), K_i and K_d around it, on the
# five targets of Table 1, 10 s each (K_i = K_d = 0 is sigma = 10 of the Table 1 sweep, the
# baseline; K_i / K_p = 2 and 10 per second).
#   surfview sweep sweeps/table1.yaml --out sweeps-out/table1 --no-record   # the baseline
#   surfview sweep sweeps/pid-quick.yaml --no-record
# 20 runs, about 40 min on two cores.
scene: surf
name: pid-quick
baseline: sweeps-out/table1
set:
  controller.law: pid
  controller.sigma: 10
grid:
  controller.ki: [20, 100]
  controller.kd: [0, 0.1]
  controller.z_target: [-0.6, -0.5, -0.4, -0.3, -0.2]

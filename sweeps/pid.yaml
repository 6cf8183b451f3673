# Tuning the PID weight shift (controller.law: pid) on the surf scene: K_p (controller.sigma),
# K_i and K_d on the five targets of Table 1, 10 s each; comparison.md sets the best PID beside
# the best proportional sigma of the Table 1 sweep (baseline) and the paper's.
#   surfview sweep sweeps/table1.yaml --out sweeps-out/table1 --no-record   # the baseline
#   surfview sweep sweeps/pid.yaml --no-record
# 3 x 3 x 2 x 5 = 90 runs, about 2.5 h on two cores; sweeps/pid-quick.yaml is its 20-run core.
scene: surf
name: pid
baseline: sweeps-out/table1
set:
  controller.law: pid
grid:
  controller.sigma: [10, 20, 50]
  controller.ki: [0, 40, 200]
  controller.kd: [0, 0.1]
  controller.z_target: [-0.6, -0.5, -0.4, -0.3, -0.2]

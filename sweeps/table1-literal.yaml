# Table 1's high-sigma side with the paper's literal choices: the surfer's weight as forces
# only (surfer.carried: false; the paper has no carried mass), with the default pairwise
# fluid -> board force, at the sigmas where the paper's error grows tenfold. 20 runs of up to
# 10 s (add paper to board.coupling for Eq. 20 read literally as well):
#   surfview sweep sweeps/table1-literal.yaml --out sweeps-out/table1-literal --workers 2 --no-record
scene: surf
set:
  surfer.carried: false
grid:
  board.coupling: [momentum]
  controller.sigma: [10, 20, 50, 100]
  controller.z_target: [-0.6, -0.5, -0.4, -0.3, -0.2]

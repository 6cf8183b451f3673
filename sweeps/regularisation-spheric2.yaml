# SPHERIC Test 2's impact ringing against the two remedies of delta-SPH's family, each alone
# (docs/smoothing-ratio.md): Antuono et al.'s (2010) density diffusion with renormalised
# density gradients, and Lind et al.'s (2012) particle shifting at DualSPHysics' A = 2; at 20
# particles over the column with h = dx (where the ringing table's other remedies were tried)
# and at the spec's 30 with the scene's h = 1.6 dx, shifting there also at A = 4; the first
# 0.7 s.
#   surfview sweep sweeps/regularisation-spheric2.yaml --out sweeps-out/regularisation-spheric2 --workers 1 --no-record
scene: spheric2
name: regularisation-spheric2
set:
  run.duration: 0.7
runs:
  - {physics.h: 0.0275, physics.smoothing_ratio: 1.0, physics.density_diffusion: antuono}
  - {physics.h: 0.0275, physics.smoothing_ratio: 1.0, physics.shifting: 2.0}
  - {physics.density_diffusion: antuono}
  - {physics.shifting: 2.0}
  - {physics.shifting: 4.0}

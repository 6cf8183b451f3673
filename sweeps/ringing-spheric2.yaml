# SPHERIC Test 2's impact rings acoustically (P1's 5-ms peak +104 % at 20 particles over the
# column): what damps it, each alone, at 20 particles (h = dx = 0.0275 m), the first 0.7 s
# (docs/smoothing-ratio.md): the density diffusion's delta at 0.2 and 0.5 instead of 0.1, the
# artificial viscosity's alpha at 0.1 instead of 0.05, and c = 90 m/s instead of 45 (the
# adaptive step halves with it).
#   surfview sweep sweeps/ringing-spheric2.yaml --out sweeps-out/ringing-spheric2 --workers 1 --no-record
#   python studies/smoothing_ratio.py sweeps-out/smoothing-spheric2 sweeps-out/ringing-spheric2
scene: spheric2
name: ringing-spheric2
set:
  run.duration: 0.7
  physics.h: 0.0275
runs:
  - {physics.delta: 0.2}
  - {physics.delta: 0.5}
  - {physics.viscosity_alpha: 0.1}
  - {physics.sound_speed: 90.0}

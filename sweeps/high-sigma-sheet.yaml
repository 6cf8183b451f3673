# Table 1's high-sigma side against the sheet's pitch stiffness, with the scene's
# theta_m = 0.05: a thinner sheet (6 cm deep instead of 8; a slower one chokes on this ramp:
# a 2 m/s sheet 8 cm deep climbs at most 0.077 m of the ramp's 0.148) and the surfer's
# contacts moved in to 6 cm from the board's ends, the torque arm and the carried mass's
# pitch inertia halved. sigma = 10 (the reference), 20, 50, 100 at the far targets and the
# middle one, 5 s each (docs/high-sigma.md):
#   surfview sweep sweeps/high-sigma-sheet.yaml --out sweeps-out/high-sigma-sheet --workers 2 --no-record
# 24 runs, about 12 min on two cores.
scene: surf
name: high-sigma-sheet
set:
  run.duration: 5
runs:
  - {fluid.0.max: [0.3, 0.06, 0.1], inflow.y: [0.0, 0.06], controller.sigma: 10, controller.z_target: -0.6}
  - {fluid.0.max: [0.3, 0.06, 0.1], inflow.y: [0.0, 0.06], controller.sigma: 10, controller.z_target: -0.4}
  - {fluid.0.max: [0.3, 0.06, 0.1], inflow.y: [0.0, 0.06], controller.sigma: 10, controller.z_target: -0.2}
  - {fluid.0.max: [0.3, 0.06, 0.1], inflow.y: [0.0, 0.06], controller.sigma: 20, controller.z_target: -0.6}
  - {fluid.0.max: [0.3, 0.06, 0.1], inflow.y: [0.0, 0.06], controller.sigma: 20, controller.z_target: -0.4}
  - {fluid.0.max: [0.3, 0.06, 0.1], inflow.y: [0.0, 0.06], controller.sigma: 20, controller.z_target: -0.2}
  - {fluid.0.max: [0.3, 0.06, 0.1], inflow.y: [0.0, 0.06], controller.sigma: 50, controller.z_target: -0.6}
  - {fluid.0.max: [0.3, 0.06, 0.1], inflow.y: [0.0, 0.06], controller.sigma: 50, controller.z_target: -0.4}
  - {fluid.0.max: [0.3, 0.06, 0.1], inflow.y: [0.0, 0.06], controller.sigma: 50, controller.z_target: -0.2}
  - {fluid.0.max: [0.3, 0.06, 0.1], inflow.y: [0.0, 0.06], controller.sigma: 100, controller.z_target: -0.6}
  - {fluid.0.max: [0.3, 0.06, 0.1], inflow.y: [0.0, 0.06], controller.sigma: 100, controller.z_target: -0.4}
  - {fluid.0.max: [0.3, 0.06, 0.1], inflow.y: [0.0, 0.06], controller.sigma: 100, controller.z_target: -0.2}
  - {surfer.contact_inset: 0.06, controller.sigma: 10, controller.z_target: -0.6}
  - {surfer.contact_inset: 0.06, controller.sigma: 10, controller.z_target: -0.4}
  - {surfer.contact_inset: 0.06, controller.sigma: 10, controller.z_target: -0.2}
  - {surfer.contact_inset: 0.06, controller.sigma: 20, controller.z_target: -0.6}
  - {surfer.contact_inset: 0.06, controller.sigma: 20, controller.z_target: -0.4}
  - {surfer.contact_inset: 0.06, controller.sigma: 20, controller.z_target: -0.2}
  - {surfer.contact_inset: 0.06, controller.sigma: 50, controller.z_target: -0.6}
  - {surfer.contact_inset: 0.06, controller.sigma: 50, controller.z_target: -0.4}
  - {surfer.contact_inset: 0.06, controller.sigma: 50, controller.z_target: -0.2}
  - {surfer.contact_inset: 0.06, controller.sigma: 100, controller.z_target: -0.6}
  - {surfer.contact_inset: 0.06, controller.sigma: 100, controller.z_target: -0.4}
  - {surfer.contact_inset: 0.06, controller.sigma: 100, controller.z_target: -0.2}

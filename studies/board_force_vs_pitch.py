"""The force along the flow on a held board against its inclination: the plant the controller
steers.

    python studies/board_force_vs_pitch.py [--pitches=-0.3,-0.2,-0.1,0.0,0.1] [--set KEY=VALUE ...]

For each inclination the surf-free scene relaxes for 1 s with the board held (floating: free to
find its height, fixed along the flow and in attitude). Averaged over the last 0.3 s: the net
force along z on it (fluid, weight, surfer, contact), the fluid's pitching moment M_x about the
centre of mass (> 0 pushes the nose down), and the weight ratio T that would balance it,
T = 1/2 - M_x / (2 W L cos theta) with L the contacts' distance from the centre: a T outside
[0, 1] is an inclination the surfer cannot hold.
"""

from __future__ import annotations

import argparse

import numpy as np

from surfview.scene.loader import load_scene
from surfview.simulation.simulation import Simulation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pitches", default="-0.3,-0.2,-0.1,0.0,0.1")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    args = parser.parse_args()
    print(f"{'theta [rad]':>12s} {'F_z [N]':>9s} {'M_x [N m]':>10s} {'T balancing':>12s} "
          f"{'height y [m]':>13s}")
    for pitch in (float(p) for p in args.pitches.split(",")):
        config = load_scene("surf-free", [f"board.pitch={pitch}", "relaxation.duration=1.0",
                                          *args.overrides])
        sim = Simulation(config)
        forces, moments = [], []
        while sim.time < -1e-9:
            sim.step()
            if sim.time > -0.3:
                forces.append(sim.board.force[2])
                moments.append(sim.board.fluid_force()[1][0])
        moment = float(np.mean(moments))
        arm = abs(sim.board.nose_local[2])
        balancing = 0.5 - moment / (2 * config.surfer.weight * arm * np.cos(pitch))
        print(f"{pitch:12.2f} {np.mean(forces):+9.3f} {moment:+10.3f} {balancing:12.2f} "
              f"{sim.board.body.position[1]:13.3f}")


if __name__ == "__main__":
    main()

"""The force along the flow on a held board against its inclination: the plant the controller
steers (the table in surfview/scene/scenes/surf.yaml).

    python studies/board_force_vs_pitch.py [--pitches=-0.45,-0.35,-0.25,-0.15] [--set KEY=VALUE ...]

For each inclination the surf-free scene relaxes for 1 s with the board held (floating: free to
find its height, fixed along the flow and in attitude) and the net force along z on it (fluid,
weight, surfer, contact) is averaged over the last 0.3 s.
"""

from __future__ import annotations

import argparse

import numpy as np

from surfview.run.loop import Simulation
from surfview.scene.loader import load_scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pitches", default="-0.45,-0.35,-0.25,-0.15")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    args = parser.parse_args()
    print(f"{'theta [rad]':>12s} {'F_z [N]':>9s} {'height y [m]':>13s}")
    for pitch in (float(p) for p in args.pitches.split(",")):
        sim = Simulation(load_scene("surf-free", [f"board.pitch={pitch}", "relaxation.duration=1.0",
                                                  *args.overrides]))
        forces = []
        while sim.time < -1e-9:
            sim.step()
            if sim.time > -0.3:
                forces.append(sim.board.force[2])
        print(f"{pitch:12.2f} {np.mean(forces):+9.3f} {sim.board.body.position[1]:13.3f}")


if __name__ == "__main__":
    main()

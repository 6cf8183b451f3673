"""The sheet along the ramp of a surf scene, the board held out of the water's way: depth, speed,
Froude number and head (bed + depth + v^2/2g) in 5-cm bins along the flow, averaged over the
last 0.3 s of the relaxation. A head that falls along the ramp is lost energy; a Froude number
under 1 is a choked, subcritical sheet.

    python studies/sheet_profile.py [--scene surf] [--seconds 1.5] [--set KEY=VALUE ...]

The depth is the water volume of a bin beside the board (|x - board x| > 7 cm, particles x h^3)
over that strip's plan area, so that the board's own wake does not count.
"""

from __future__ import annotations

import argparse

import numpy as np

from surfview.physics.particles import FLUID
from surfview.scene.build import ramp_surface
from surfview.scene.loader import load_scene
from surfview.simulation.simulation import Simulation

G = 9.81


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="surf")
    parser.add_argument("--seconds", type=float, default=1.5)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    args = parser.parse_args()
    config = load_scene(args.scene, [f"relaxation.duration={args.seconds}",
                                     "relaxation.hold=fixed", *args.overrides])
    ramp = next(w for w in config.walls if w.kind == "ramp")
    dx = config.physics.h
    x_board = config.board.center[0]
    x_lo, x_hi = config.inflow.x
    board_strip = max(0.0, min(x_hi, x_board + 0.07) - max(x_lo, x_board - 0.07))
    strip_width = (x_hi - x_lo) - board_strip
    edges = np.arange(config.inflow.z, config.free_boundary.max[2] + 1e-9, 0.05)
    sim = Simulation(config)
    depth, speed = [], []
    while sim.time < -1e-9:
        sim.step()
        if sim.time < -0.3:
            continue
        s = sim.stepper.state
        beside = (s.kind == FLUID) & (np.abs(s.pos[:, 0] - x_board) > 0.07)
        cell = np.digitize(s.pos[beside, 2], edges) - 1
        inside = (cell >= 0) & (cell < len(edges) - 1)
        counts = np.bincount(cell[inside], minlength=len(edges) - 1)
        vz = np.bincount(cell[inside], weights=s.vel[beside, 2][inside], minlength=len(edges) - 1)
        depth.append(counts * dx**3 / (strip_width * np.diff(edges)))
        speed.append(np.where(counts > 0, vz / np.maximum(counts, 1), np.nan))
    centres = 0.5 * (edges[1:] + edges[:-1])
    bed = ramp_surface(ramp, centres)
    d, v = np.mean(depth, axis=0), np.nanmean(speed, axis=0)
    print(f"{'z [m]':>7} {'bed':>6} {'depth':>6} {'v_z':>5} {'Froude':>6} {'head':>6}")
    for z, b, di, vi in zip(centres, bed, d, v, strict=True):
        if di <= 0:
            continue
        print(f"{z:7.3f} {b:6.3f} {di:6.3f} {vi:5.2f} {vi / np.sqrt(G * di):6.2f} "
              f"{b + di + vi**2 / (2 * G):6.3f}")


if __name__ == "__main__":
    main()

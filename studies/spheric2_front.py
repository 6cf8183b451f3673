"""Where SPHERIC Test 2's surge front is, against time, for a choice of settings.

    python studies/spheric2_front.py [--until 0.42] [--set KEY=VALUE ...]

Runs the `spheric2` scene (its probes off) and prints, every 0.05 s, the front's position (the
21st-smallest x of the fluid, so that a single spray particle does not count), how far it has
run from the door at x = 1.992 m, and that distance in the column's height, X = d/H at
T' = t sqrt(g/H). docs/validation.md's "SPHERIC Test 2" quotes it: the experiment's front reaches H3
(x = 1.488 m, d = 0.504 m) at about 0.20 s, which this prints beside the run's. Settings tried
there (at 15 particles over the column and h = dx, `--set physics.h=0.036667 --set
physics.smoothing_ratio=1`): `physics.wall_viscosity=1`, `physics.viscosity_alpha=0.01`,
`physics.sound_speed=20` or `30`, `physics.density_diffusion=none`. The scene's own h is 1.6 dx
(`--set physics.h=0.058667` for 15 particles); the sweeps' runs report the same front as
``front_X_at_T085`` (docs/smoothing-ratio.md).

``--tongue`` also prints the surge's leading 0.1 m: its particles, depth, mean pressure (Tait,
from each particle's density) against the hydrostatic rho0 g depth at its bed, the share of its
particles in tension (p < 0) and the spread of rho - rho0.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from surfview.physics.particles import FLUID
from surfview.scene.loader import load_scene
from surfview.simulation.simulation import Simulation
from surfview.validation.spheric2 import COLUMN_HEIGHT as COLUMN_H
from surfview.validation.spheric2 import DOOR_X, H3_X


def tongue(sim: Simulation, front: float, g: float) -> str:
    """The leading 0.1 m of the surge, from the front back: one line."""
    s, p = sim.state, sim.config.physics
    fluid = s.kind[:s.n] == FLUID
    x, y, rho = s.pos[:s.n][fluid, 0], s.pos[:s.n][fluid, 1], s.rho[:s.n][fluid]
    near = (x >= front) & (x < front + 0.1)
    if not near.any():
        return "tongue: no particles"
    pressure = p.sound_speed**2 * p.rho0 / p.gamma * ((rho[near] / p.rho0) ** p.gamma - 1.0)
    depth = float(y[near].max())
    spread = rho[near] - p.rho0
    return (f"tongue: {int(near.sum())} particles, {depth:.3f} m deep, mean p "
            f"{pressure.mean():+.0f} Pa (rho0 g depth {p.rho0 * g * depth:.0f} Pa), "
            f"{(pressure < 0).mean():.0%} in tension, rho - rho0 {spread.min():+.2f} .. "
            f"{spread.max():+.2f} kg/m^3")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--until", type=float, default=0.42)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--tongue", action="store_true",
                        help="also the pressure and density of the front's leading 0.1 m")
    args = parser.parse_args()
    config = load_scene("spheric2", ["observe.pressure_probes=[]", "observe.height_probes=[]",
                                     "observe.experiment=none", *args.overrides])
    sim = Simulation(config)
    g = float(np.linalg.norm(config.physics.gravity))
    print("t [s]   front x [m]   run d [m]   X = d/H   T' = t sqrt(g/H)")
    next_print = 0.0
    while sim.time < args.until:
        sim.step()
        if sim.time >= next_print:
            x = np.sort(sim.state.pos[sim.state.kind == FLUID, 0])
            front = float(x[min(20, len(x) - 1)])
            run = DOOR_X - front
            print(f"{sim.time:5.3f}   {front:11.3f}   {run:9.3f}   {run / COLUMN_H:7.2f}   "
                  f"{sim.time * math.sqrt(g / COLUMN_H):6.2f}")
            if args.tongue:
                print("        " + tongue(sim, front, g))
            next_print += 0.05
    print(f"experiment: d = {DOOR_X - H3_X:.3f} m (X = {(DOOR_X - H3_X) / COLUMN_H:.2f}) "
          f"at t = 0.20 s (T' = {0.20 * math.sqrt(g / COLUMN_H):.2f}), when H3 first gets water")


if __name__ == "__main__":
    main()

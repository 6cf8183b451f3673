"""Why the stepper evaluates the density rate with the kicked velocities.

    python studies/forward_euler.py [SCENE] [--set KEY=VALUE ...]

Steps a scene with forward Euler on the pressure-velocity coupling (density and velocity rates
both from the old state) and prints the step at which the fluid density leaves the watchdog's
band; the semi-implicit Euler of surfview.physics.stepper runs the same scene to the end.
"""

from __future__ import annotations

import argparse

from surfview.physics import fluid
from surfview.scene.loader import load_scene
from surfview.simulation.simulation import Simulation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene", nargs="?", default="still-tank")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args()
    sim = Simulation(load_scene(args.scene, args.overrides))
    fs, s, k = sim.stepper, sim.state, sim.stepper.constants
    dt = sim.config.time.dt
    band = sim.config.watchdog.density_band
    for step in range(1, args.steps + 1):
        sim.compiled_steps.compute_forces()  # the step's first half, as the step takes it
        g = fs.grid
        # the density rate from the old velocities, *then* the kick: forward Euler
        m = fs.active  # the particles in the step (far walls are parked after them)
        pos, vel, rho, kind = s.pos[:m], s.vel[:m], s.rho[:m], s.kind[:m]
        fluid.continuity(pos, vel, rho, fs.volume, fs.density_gradient, kind, g.order, g.pairs,
                         g.count, g.chunk_len, fs.constants, fs.drho)
        fluid.kick(vel, fs.acc, kind, dt)
        raw = fluid.drift_and_update(pos, vel, fs.acc, rho, fs.drho, kind, dt, fs.lower,
                                     fs.upper, 8)
        fs.steps += 1
        lo, hi = raw[:, fluid.STAT_MIN_RHO].min(), raw[:, fluid.STAT_MAX_RHO].max()
        if not (k.rho0 * (1 - band) <= lo and hi <= k.rho0 * (1 + band)):
            print(f"{args.scene}: forward Euler leaves the density band at step {step} "
                  f"(t = {step * dt:.4f} s, density {lo:.0f}..{hi:.0f} kg/m^3)")
            return
    print(f"{args.scene}: forward Euler stayed within the band for {args.steps} steps")


if __name__ == "__main__":
    main()

"""A live run as the viewer steps it, for as long as a user watches: the sliders moved, the
controller on, until the duration or a failure.

    python studies/live_endurance.py [--preset live] [--duration 3600] [--every 60]
                                     [--targets Z ...] [--sigmas S ...]
                                     [--set KEY=VALUE ...] [--json FILE]

Every ``--every`` simulated seconds the target Z~ moves to the next of ``--targets`` and sigma
to the next of ``--sigmas``, as a user would drag the sliders (each change goes through
``Simulation.set_parameter``, the sliders' own path); the run has no recorder. The defaults
walk the targets the live preset holds at sigma = 10 (docs/resolution.md: Z~ = -0.2, by the
crest, is lost at every h coarser than the paper's, and so is sigma = 5 there) 0.1 m at a
time, sigma through 10 and 20. Prints the
status, the simulated time reached, the wall time and real-time factor, the particles removed
by cause and the mean |Z - Z~| of each stretch between changes.
"""

from __future__ import annotations

import argparse
import json
import math
import time

from surfview.interrupts import sigterm_as_interrupt
from surfview.scene.loader import load_scene
from surfview.scene.presets import PRESETS, with_preset
from surfview.simulation.loop import run
from surfview.simulation.simulation import Simulation

TARGETS = (-0.4, -0.5, -0.6, -0.5, -0.4, -0.3)  # a slider nudged 0.1 m at a time
SIGMAS = (10.0, 20.0, 10.0)


class SliderMoves:
    """A run control that changes Z~ and sigma every ``every`` simulated seconds after the
    release, and keeps |Z - Z~| per stretch."""

    def __init__(self, every: float, targets=TARGETS, sigmas=SIGMAS):
        self.every, self.targets, self.sigmas = every, targets, sigmas
        self.stretch = -1
        self.errors: list[list[float]] = []
        self.settings: list[tuple[float, float]] = []

    def steps_until_due(self, sim: Simulation) -> int:
        if sim.time < 0:
            return sim.steps_to_reach(0.0)
        return sim.steps_to_reach((self.stretch + 1) * self.every)

    def between_steps(self, sim: Simulation) -> bool:
        if sim.time >= 0 and sim.board is not None:
            due = int(math.floor(sim.time / self.every + 1e-9))
            if due > self.stretch:
                self.stretch = due
                target = self.targets[due % len(self.targets)]
                sigma = self.sigmas[due % len(self.sigmas)]
                sim.set_parameter("controller.z_target", target, "study")
                sim.set_parameter("controller.sigma", sigma, "study")
                self.settings.append((target, sigma))
                self.errors.append([])
            z = float(sim.board.body.position[2])
            self.errors[-1].append(abs(z - sim.parameter("controller.z_target")))
        return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="surf")
    parser.add_argument("--preset", default="live", choices=tuple(PRESETS))
    parser.add_argument("--duration", type=float, default=3600.0)
    parser.add_argument("--every", type=float, default=60.0)
    parser.add_argument("--targets", type=float, nargs="+", default=TARGETS)
    parser.add_argument("--sigmas", type=float, nargs="+", default=SIGMAS)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args()
    sigterm_as_interrupt()  # a run stopped by `timeout` or kill ends interrupted, and says so
    sim = Simulation(load_scene(args.scene, with_preset(args.preset, args.overrides)))
    moves = SliderMoves(args.every, args.targets, args.sigmas)
    start = time.perf_counter()
    result = run(sim, args.duration, [], control=moves)
    wall = time.perf_counter() - start
    out = {"scene": args.scene, "preset": args.preset, "overrides": args.overrides,
           "status": str(result.status), "reason": result.reason, "sim_time": sim.time,
           "wall_s": wall, "realtime": (sim.time - sim.start_time) / wall,
           "removed": sim.removals.total, "fluid_now": sim.counts.get("fluid"),
           "stretches": [{"z_target": t, "sigma": s, "mean_abs_error": sum(e) / len(e)}
                         for (t, s), e in zip(moves.settings, moves.errors, strict=False) if e]}
    print(f"{out['status']} at t = {sim.time:.1f} s in {wall:.0f} s wall "
          f"({out['realtime']:.2f}x real time); removed {out['removed']}"
          + (f"; {result.reason}" if result.reason else ""))
    for k, s in enumerate(out["stretches"]):
        print(f"  {k * args.every:6.0f} s: Z~ = {s['z_target']:+.1f}, sigma = {s['sigma']:g}: "
              f"mean |Z - Z~| {s['mean_abs_error']:.3f} m")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()

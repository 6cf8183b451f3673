"""The neighbour search on ``surf`` at the paper's h: which list costs least per step.

    python studies/neighbour_search.py [--threads 2] [--repeats 30]

Measured on the particles of ``surf`` 0.05 s after its relaxation (the sheet established, the
board released), the walls parked as the stepper parks them:

1. **Cell size.** The pair list built with cells of side 2h/k, k = 1, 2 (the default), 3: fewer,
   fuller cells (k = 1) against more rows of fewer candidates.
2. **A Verlet list** (a list of the pairs within 2h + skin, kept while no pair can have come
   within 2h unlisted): for skins of 0.1h to 0.3h, the pairs listed, the time of the build and
   of the three pair passes (boundary pressure, momentum, continuity) over the longer list, and
   the steps a list lasts. A list lasts while the largest displacement since the build stays
   below skin/2 (two particles approaching each other: the rebuild rule of Allen & Tildesley,
   *Computer Simulation of Liquids*, 1987, Sec. 5.3), measured from the largest speed over
   the next steps. The step's cost of the list is then passes + build / steps lasted, against
   passes + build for a fresh list every step.

The pairs within 2h are the same in every variant (the kernels give a pair beyond 2h exactly 0).
Not counted for the Verlet list: ``surf`` removes outflow particles and converts ghosts to
fluid nearly every step, each of which invalidates the list's indices or its kinds, so a kept
list would need a remap of its indices per removal and the ghosts' pairs listed as well.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from surfview.physics import fluid
from surfview.physics.neighbours import NeighbourGrid
from surfview.scene.loader import load_scene
from surfview.simulation.loop import Simulation, run


def fastest(call, repeats: int) -> float:
    """The fastest of ``repeats`` calls [s] (the others measure the machine's other load)."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    numba.set_num_threads(args.threads)
    sim = Simulation(load_scene("surf", []))
    run(sim, 0.05)
    st, s = sim.stepper, sim.state
    h, m, k = st.params.h, st.active, st.constants
    pos, vel, rho, mass, kind = s.pos[:m], s.vel[:m], s.rho[:m], s.mass[:m], s.kind[:m]
    print(f"surf at h = {h:g} m: {m} particles in the step ({s.n} in all), "
          f"{args.threads} threads, fastest of {args.repeats}")

    print("\n1. cell size (side 2h/k)")
    print(f"{'k':>3} {'cells':>8} {'pairs':>8} {'build ms':>9}")
    for per_support in (1, 2, 3):
        grid = NeighbourGrid(st.lower, st.upper, h, m, cells_per_support=per_support)
        grid.build(pos, kind)
        ms = 1e3 * fastest(lambda g=grid: g.build(pos, kind), args.repeats)
        print(f"{per_support:>3} {int(np.prod(grid.box_dims)):>8} {int(grid.count.sum()):>8} "
              f"{ms:>9.3f}")

    # the largest displacement per step, over the next 40 steps
    speeds = [sim.step().max_speed for _ in range(40)]
    dt = sim.config.time.dt
    per_step = dt * max(speeds)
    m = st.active
    pos, vel, rho, mass, kind = s.pos[:m], s.vel[:m], s.rho[:m], s.mass[:m], s.kind[:m]

    def passes(grid: NeighbourGrid) -> None:
        fluid.boundary_pressure(pos, rho.copy(), kind, grid.order, grid.pairs, grid.count,
                                grid.chunk_len, k, st.body_motion, st._weight, st._p_sum,
                                st._g_sum, st.p_over_rho2, st.volume, mass)
        fluid.momentum(pos, vel, rho, mass, kind, st.p_over_rho2, grid.order, grid.pairs,
                       grid.count, grid.chunk_len, k, st.acc)
        fluid.continuity(pos, vel, rho, st.volume, kind, grid.order, grid.pairs, grid.count,
                         grid.chunk_len, k, st.drho)

    print(f"\n2. Verlet list (largest displacement {1e3 * per_step:.2f} mm per step, "
          f"largest speed {max(speeds):.2f} m/s, dt = {dt:g} s)")
    print(f"{'skin/h':>7} {'pairs':>8} {'build ms':>9} {'passes ms':>10} {'lasts':>6} "
          f"{'list ms/step':>13}")
    fresh = None
    for skin in (0.0, 0.1, 0.2, 0.3):
        # a grid of radius 2h + skin: its "h" is h + skin/2
        grid = NeighbourGrid(st.lower, st.upper, h + 0.5 * skin * h, m)
        grid.build(pos, kind)
        build = 1e3 * fastest(lambda g=grid: g.build(pos, kind), args.repeats)
        work = 1e3 * fastest(lambda g=grid: passes(g), args.repeats)
        lasts = max(int(0.5 * skin * h / per_step), 1) if skin > 0 else 1
        cost = work + build / lasts
        fresh = cost if fresh is None else fresh
        print(f"{skin:>7.1f} {int(grid.count.sum()):>8} {build:>9.3f} {work:>10.3f} "
              f"{lasts:>6} {cost:>9.3f} ({cost / fresh:.2f}x)")


if __name__ == "__main__":
    main()

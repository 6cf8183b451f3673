"""The neighbour search on ``surf`` at the paper's h: which list costs least per step.

    python studies/neighbour_search.py [--threads 2] [--repeats 30] [--set KEY=VALUE ...]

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

3. **A kept list filtered every step** (what the stepper uses, ``VerletPairs``): the
   candidates of radius 2h + skin (ghosts counted as fluid, since they turn to fluid) are built
   again only when a pair may be missing, and each step they are filtered to the pairs within
   2h, so that the three passes see no more pairs than a fresh search gives (the listed
   particles found again by their ids, so removals keep the list). For skins of 0.2h to
   0.5h: the candidates, the time of their build, of the filter and of the displacement
   check, and the builds per step measured over 200 steps of the stepper with that skin
   (inflow layers and the walls' new choice build them too). The step's cost of the list is
   then check + filter + build x builds per step.

The pairs within 2h are the same in every variant (the kernels give a pair beyond 2h exactly 0;
``tests/physics/test_neighbours.py`` checks the kept list against a fresh search at every step).
Variant 2 as measured there lists more pairs for every pass; variant 3 pays one filter pass
instead.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from surfview.physics import fluid
from surfview.physics import stepper as stepper_module
from surfview.physics.kept_pairs import KEPT_BUILT, displacement_bounds, filter_pairs
from surfview.physics.neighbours import NeighbourGrid
from surfview.physics.particles import FLUID, GHOST
from surfview.scene.loader import load_scene
from surfview.simulation.loop import run
from surfview.simulation.simulation import Simulation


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
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        help="KEY=VALUE for the surf scene (a coarser physics.h for a quick try)")
    args = parser.parse_args()
    numba.set_num_threads(args.threads)
    sim = Simulation(load_scene("surf", args.overrides))
    run(sim, 0.05)
    st, s = sim.stepper, sim.state
    h, m, k = st.constants.h, st.active, st.constants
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
        if per_support == 2:
            fresh_search = ms  # the search every step, as without a kept list

    # the largest displacement per step, over the next 40 steps
    speeds = [sim.step().max_speed for _ in range(40)]
    dt = sim.config.time.dt
    per_step = dt * max(speeds)
    m = st.active
    pos, vel, rho, mass, kind = s.pos[:m], s.vel[:m], s.rho[:m], s.mass[:m], s.kind[:m]

    def passes(grid: NeighbourGrid) -> None:
        fluid.boundary_pressure(pos, rho.copy(), kind, grid.order, grid.pairs, grid.count,
                                grid.solid_from, grid.chunk_len, k, st.body_motion,
                                st._weight, st._p_sum, st._g_sum, st.p_over_rho2, st.volume,
                                mass)
        fluid.momentum(pos, vel, rho, mass, kind, st.p_over_rho2, grid.order, grid.pairs,
                       grid.count, grid.solid_from, grid.chunk_len, k, st.acc)
        fluid.continuity(pos, vel, rho, st.volume, st.density_gradient, kind, grid.order,
                         grid.pairs, grid.count, grid.chunk_len, k, st.drho)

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

    print("\n3. kept list filtered every step (builds counted over 200 steps of the stepper)")
    print(f"{'skin/h':>7} {'candidates':>10} {'build ms':>9} {'filter ms':>10} {'check ms':>9} "
          f"{'builds/step':>11} {'list ms/step':>13}")
    for skin in (0.2, 0.3, 0.5):
        candidates, build, filtering, check, builds = _kept_list(skin, h, args.repeats,
                                                                 args.overrides)
        cost = check + filtering + build * builds
        print(f"{skin:>7.1f} {candidates:>10} {build:>9.3f} {filtering:>10.3f} {check:>9.3f} "
              f"{builds:>11.3f} {cost:>9.3f} ({cost / fresh_search:.2f}x of a fresh search, "
              f"{fresh_search:.3f} ms)")


def _kept_list(skin: float, h: float, repeats: int,
               overrides: list[str]) -> tuple[int, float, float, float, float]:
    """On ``surf`` with the stepper keeping its pairs with ``skin`` [h]: the candidates, the
    times of their build, the filter and the displacement check [ms], and the builds per
    step over 200 steps."""
    sim = _surf_with_kept_skin(skin, overrides)
    st, s = sim.stepper, sim.state
    kept = st.kept_pairs
    before = kept.builds
    for _ in range(200):
        sim.step()
    builds = (kept.builds - before) / 200
    m = st.active
    pos, kind = s.pos[:m], s.kind[:m]
    kept.refresh(pos, kind, s.ids[:m], st.grid)
    kinds = np.where(kind == GHOST, FLUID, kind).astype(np.int8)
    probe = NeighbourGrid(st.lower, st.upper, h + 0.5 * skin * h, m)
    probe.build(pos, kinds)
    build = 1e3 * fastest(lambda: probe.build(pos, kinds), repeats)
    built = int(kept.state[KEPT_BUILT])
    c, b = kept.candidates.buffers, kept.buffers
    filtering = 1e3 * fastest(lambda: filter_pairs(
        pos, kind, c["order"][:built], c["pairs"][:built], c["count"][:built],
        c["solid_from"][:built], b["current"][:built], 2.0 * h, st.grid.order, st.grid.pairs,
        st.grid.count, st.grid.solid_from), repeats)
    check = 1e3 * fastest(lambda: displacement_bounds(pos, kind, b["current"], built,
                                                      b["built_pos"]), repeats)
    return int(probe.count.sum()), build, filtering, check, builds


def _surf_with_kept_skin(skin: float, overrides: list[str]) -> Simulation:
    """``surf`` 0.05 s after its release, its stepper keeping its pair list with ``skin``."""
    original = stepper_module.KEPT_SKIN
    stepper_module.KEPT_SKIN = skin
    try:
        sim = Simulation(load_scene("surf", overrides))
    finally:
        stepper_module.KEPT_SKIN = original
    run(sim, 0.05)
    return sim


if __name__ == "__main__":
    main()

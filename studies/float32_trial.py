"""Would float32 pay on ``surf``? The step's compiled kernels timed on the same state in float64
and in float32.

    python studies/float32_trial.py [--threads 2] [--repeats 200] [--set KEY=VALUE ...]

The scene is stepped through its relaxation and 0.05 s after (as ``benchmarks/run.py --cases
surf`` does); then the neighbour build and the five kernels of a step (wall and board pressure,
momentum, kick, continuity, drift and update) are called ``--repeats`` times on copies of that
state: once as the engine holds it (float64), once with every float array and float constant
cast to float32 (positions, velocities, densities, masses, the work arrays, the sorted
positions of the neighbour grid; the accumulators inside the kernels follow their inputs).
Only the kernels are timed, not the open boundary, the board or the Python between them, so
the float32 column is the most a float32 engine could gain on this scene; the last line puts
that gain on the whole step that ``benchmarks/run.py --cases surf`` measures.

The engine keeps float64 unless the step is at least 1.3 times faster in float32. The last
line bounds what float32 could do with the kernels rewritten for it (every literal typed, so
that no pair's arithmetic is promoted back to float64): the neighbour build is the same speed in
both (it is bound by index arithmetic and memory, not by the width of a float), and the other
kernels are granted twice their float64 speed.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from surfview.physics import fluid
from surfview.physics import neighbours as nbr
from surfview.scene.loader import load_scene
from surfview.simulation.loop import run
from surfview.simulation.simulation import Simulation


def constants_as(k: fluid.FluidConstants, f) -> fluid.FluidConstants:
    """The fluid's constants with every float of them of type ``f``."""
    return k._replace(**{name: f(v) for name, v in k._asdict().items()
                         if isinstance(v, float)}, gravity=tuple(f(g) for g in k.gravity))


def kernel_times(sim: Simulation, dtype, repeats: int) -> dict[str, float]:
    """ms per call of each phase, the state cast to ``dtype``."""
    st, g = sim.stepper, sim.stepper.grid
    m = st.active
    f = np.dtype(dtype).type
    cast = lambda a: np.ascontiguousarray(a, dtype=dtype)  # noqa: E731
    s = sim.state
    pos, vel, rho, mass = cast(s.pos[:m]), cast(s.vel[:m]), cast(s.rho[:m]), cast(s.mass[:m])
    kind = s.kind[:m].copy()
    acc = np.zeros((m, 3), dtype)
    still = np.zeros((m, 3), dtype)  # a kick that leaves the velocities as they are
    drho, p_over_rho2, volume = np.zeros(m, dtype), np.zeros(m, dtype), np.zeros(m, dtype)
    weight, p_sum, g_sum = np.zeros(m, dtype), np.zeros(m, dtype), np.zeros(m, dtype)
    density_gradient = np.zeros((1, 3), dtype)  # (read only with Antuono's diffusion)
    body_motion = cast(st.body_motion)
    lower, upper = cast(st.lower), cast(st.upper)
    k = constants_as(st.constants, f)
    dt = f(sim.config.time.dt)
    g.build(s.pos[:m], kind)  # the pair list of this state, for the kernels
    p_over_rho2[:] = k.b * ((rho / k.rho0) ** k.gamma - 1.0) / rho**2  # Tait (paper Eq. 12)
    volume[:] = mass / rho
    sorted_pos = np.zeros((m, 3), dtype)
    sorted_kind = np.zeros(m, dtype=np.int8)
    pairs, count, solid_from = g.pairs.copy(), g.count.copy(), g.solid_from.copy()
    chunks = 4 * numba.get_num_threads()

    def neighbours():
        nbr.cell_indices(pos, cast(g.origin), f(g.cell_size), g.dims, g.cell_of)
        nbr.bin_particles(pos, kind, g.dims, g.cell_of, g.cell_start, g.fluid_before, g.order,
                          sorted_pos, sorted_kind, g.box)
        nbr.list_pairs(g.cell_of, g.cell_start, g.fluid_before, g.order, sorted_pos,
                       sorted_kind, cast(g.box_origin), g.box_dims, f(g.cell_size), g.reach,
                       f(g.radius), pairs, count, solid_from)

    order, chunk_len = g.order, g.chunk_len
    phases = {
        "neighbours": neighbours,
        "boundary": lambda: fluid.boundary_pressure(
            pos, rho, kind, order, pairs, count, solid_from, chunk_len, k, body_motion, weight,
            p_sum, g_sum, p_over_rho2, volume, mass),
        "momentum": lambda: fluid.momentum(
            pos, vel, rho, mass, kind, p_over_rho2, order, pairs, count, solid_from, chunk_len,
            k, acc),
        "kick": lambda: fluid.kick(vel, still, kind, dt),
        "continuity": lambda: fluid.continuity(
            pos, vel, rho, volume, density_gradient, kind, order, pairs, count, chunk_len, k,
            drho),
        # a zero step: the same arithmetic, and the state stays as it was for the next call
        "update": lambda: fluid.drift_and_update(pos, vel, acc, rho, drho, kind, f(0.0), lower,
                                                 upper, chunks),
    }
    out = {}
    for name, call in phases.items():
        call()  # compile this precision
        best = float("inf")
        for _ in range(5):
            start = time.perf_counter()
            for _ in range(repeats // 5):
                call()
            best = min(best, (time.perf_counter() - start) / (repeats // 5))
        out[name] = 1e3 * best
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        help="KEY=VALUE for the surf scene (a coarser physics.h for a quick try)")
    parser.add_argument("--step-ms", type=float, default=None,
                        help="the whole step's ms to put the gain on (default: measured here)")
    args = parser.parse_args()
    numba.set_num_threads(args.threads)
    sim = Simulation(load_scene("surf", args.overrides))
    run(sim, 0.05)
    start = time.perf_counter()
    for _ in range(100):
        sim.step()
    step_ms = args.step_ms or 1e3 * (time.perf_counter() - start) / 100
    f64 = kernel_times(sim, np.float64, args.repeats)
    f32 = kernel_times(sim, np.float32, args.repeats)
    print(f"surf, {sim.stepper.active} particles in the step, {args.threads} threads")
    print(f"{'phase':12s} {'float64 ms':>10s} {'float32 ms':>10s} {'ratio':>6s}")
    for name in f64:
        print(f"{name:12s} {f64[name]:10.3f} {f32[name]:10.3f} {f64[name] / f32[name]:6.2f}")
    t64, t32 = sum(f64.values()), sum(f32.values())
    print(f"{'kernels':12s} {t64:10.3f} {t32:10.3f} {t64 / t32:6.2f}")
    print(f"whole step {step_ms:.3f} ms in float64; with float32 kernels at most "
          f"{step_ms / (step_ms - t64 + t32):.2f} times faster")
    rest = t64 - f64["neighbours"]
    print(f"bound: the neighbour build kept, every other kernel twice as fast in float32: "
          f"{step_ms / (step_ms - 0.5 * rest):.2f} times faster")


if __name__ == "__main__":
    main()

"""The cuda backend against the cpu backend on small scenes, for tests/physics/test_cuda_backend.py.

    NUMBA_ENABLE_CUDASIM=1 python tests/cuda_agreement.py OUT.json [--signatures FILE]

Runs under numba-cuda's simulator (which must be enabled before numba.cuda is first imported,
hence a process of its own). For every case it steps the same scene on both backends and writes
the largest differences of the fluid's positions, velocities and densities (particles matched
by id), of the board's pose and of the step statistics, with the scale of each. With
``--signatures`` it also pickles the argument types of every kernel launched, so that a process
without the simulator can compile each kernel for a real GPU (compile_kernels below).
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time

import numpy as np

DAMBREAK = ("dambreak", [
    "scene.name=dambreak-485",
    "fluid=[{min: [0, 0, 0], max: [0.1, 0.1, 0.1]}]",
    "walls=[{kind: slab, min: [-0.04, -0.04, -0.04], max: [0.24, 0, 0.14]},"
    " {kind: slab, min: [-0.04, 0, -0.04], max: [0, 0.12, 0.14]}]",
    "domain.min=[-0.1, -0.1, -0.1]", "domain.max=[0.3, 0.3, 0.2]",
    "observe.surge_front=false", "physics.density_diffusion=molteni",
    # a band the bottom layer leaves within the 20 steps: removal and compaction on the device
    "watchdog.out_of_band=remove", "watchdog.density_band=0.002",
], 20)

STILL_TANK = ("still-tank", ["physics.h=0.06"], 10)

# surf cut down to 260 particles: the ramp, the inflow and its buffer of ghosts, the free
# boundary, the board with its surfer and controller, released after 5 steps
TINY_SURF = ("surf", [
    "scene.name=surf-260", "physics.h=0.04", "time.dt=0.001", "relaxation.duration=0.005",
    "domain.min=[-0.1, -0.3, -0.7]", "domain.max=[0.3, 0.6, 0.4]",
    "fluid=[{min: [0.0, 0.0, -0.5], max: [0.16, 0.08, 0.1], velocity: [0.0, 0.0, 2.5]}]",
    "walls=[{kind: ramp, min: [0.0, 0.0, -0.6], max: [0.16, 0.0, 0.2], rise_start: -0.4,"
    " rise_end: 0.05, slope: 0.155}]",
    "inflow.z=-0.5", "inflow.x=[0.0, 0.16]", "inflow.y=[0.0, 0.08]",
    # the region ends short of the fluid's end (z = -0.08 over the ramp): its last layers turn
    # to ghosts and are removed beyond h, so the device compacts its arrays
    "free_boundary.min=[0.0, -0.1, -0.5]", "free_boundary.max=[0.16, 0.5, -0.14]",
    "board.size=[0.08, 0.04, 0.24]", "board.center=[0.08, 0.14, -0.2]",
    "surfer.weight=1.0", "controller.z_target=-0.2",
], 20)

# the same with the paper's Eq. 20 coupling (board.coupling: paper): the board's loads from the
# fluid's own pressure terms scaled to the board's density, not the reaction
TINY_SURF_PAPER = (TINY_SURF[0], [*TINY_SURF[1], "scene.name=surf-260-paper",
                                  "board.coupling=paper"], TINY_SURF[2])

CASES = {"dambreak": DAMBREAK, "still_tank": STILL_TANK, "surf": TINY_SURF,
         "surf_paper": TINY_SURF_PAPER}


def _build(case, backend):
    from surfview.scene.loader import load_scene
    from surfview.simulation.simulation import Simulation

    scene, overrides, _ = case
    return Simulation(load_scene(scene, [*overrides, f"physics.backend={backend}"]))


def _record_launches(signatures: dict):
    """Wrap CudaBatch's launches to note each kernel's argument types."""
    from numba import typeof

    from surfview.physics.cuda import CudaBatch

    def types_of(args):
        out = []
        for a in args:
            ary = getattr(a, "_ary", None)  # the simulator's device array wraps a numpy array
            out.append(typeof(ary if ary is not None else a))
        return tuple(out)

    original = CudaBatch._run

    def run(self, kernel, shape, *args):
        name = kernel.fn.__name__ if hasattr(kernel, "fn") else kernel.py_func.__name__
        signatures.setdefault(name, set()).add(types_of(args))
        return original(self, kernel, shape, *args)

    CudaBatch._run = run


def compare(name: str) -> dict:
    case = CASES[name]
    sims = {b: _build(case, b) for b in ("cpu", "cuda")}
    stats = {}
    seconds = {}
    launches = []  # the cuda stepper's launches in each step
    for backend, sim in sims.items():
        start = time.perf_counter()
        for _ in range(case[2]):
            before = getattr(sim.stepper, "launches", 0)
            stats[backend] = sim.step()
            if backend == "cuda":
                launches.append(sim.stepper.launches - before)
        seconds[backend] = time.perf_counter() - start
    out = {"steps": case[2], "seconds": seconds, **_differences(sims, stats)}
    out["launches"] = launches
    if sims["cpu"].board is not None:
        # the loads about another point than the centre of mass: the cuda stepper's reduction
        # out of step, for one run at once, with the scene's coupling
        point = np.array([0.05, 0.5, -0.1])
        cpu_loads, gpu_loads = (sim.stepper.body_resultant(sim.board.paper, 2.0, point)
                                for sim in sims.values())
        out["loads_about_a_point"] = [float(np.abs(cpu_loads - gpu_loads).max()),
                                      float(np.abs(cpu_loads).max())]
    return out


def _differences(sims: dict, stats: dict) -> dict:
    """The largest differences between the "cpu" and "cuda" runs, with each field's scale."""
    cpu, gpu = sims["cpu"].state, sims["cuda"].state
    out = {"particles": [cpu.n, gpu.n],
           "ids_match": bool(np.array_equal(np.sort(cpu.ids), np.sort(gpu.ids)))}
    if out["ids_match"]:
        a, b = np.argsort(cpu.ids), np.argsort(gpu.ids)
        kinds_match = bool(np.array_equal(cpu.kind[a], gpu.kind[b]))
        out["kinds_match"] = kinds_match
        fluid = cpu.kind[a] == 0
        for field in ("pos", "vel", "rho"):
            x, y = getattr(cpu, field)[a][fluid], getattr(gpu, field)[b][fluid]
            out[field] = [float(np.abs(x - y).max()), float(np.abs(x).max())]
    for field in ("max_speed", "max_acceleration", "min_density", "max_density"):
        out[f"stats.{field}"] = [getattr(stats["cpu"], field), getattr(stats["cuda"], field)]
    if sims["cpu"].board is not None:
        bc, bg = sims["cpu"].board, sims["cuda"].board
        out["board.position"] = [float(np.abs(bc.body.position - bg.body.position).max()),
                                 float(np.abs(bc.body.position).max())]
        out["board.force"] = [float(np.abs(bc.force - bg.force).max()),
                              float(np.abs(bc.force).max())]
        out["board.theta"] = [float(bc.controller.theta), float(bg.controller.theta)]
        out["removed"] = [sims["cpu"].open_boundary.removed, sims["cuda"].open_boundary.removed]
        out["added"] = [sims["cpu"].open_boundary.added, sims["cuda"].open_boundary.added]
    out["removed_out_of_band"] = [sims["cpu"].removed_out_of_band,
                                  sims["cuda"].removed_out_of_band]
    return out


# Two runs of the small surf stepped as one batch (physics.backend: cuda), each against the
# same run alone on the cpu backend: a different controller setting and a shorter run (12
# steps, the last of which fails after its forces, as when its board's step raises: it leaves
# the batch in mid-step and the other goes on), and a watchdog that removes the fluid outside
# a narrow density band and a shorter time step in the second run only.
BATCH = [
    ([*TINY_SURF[1], "controller.z_target=-0.1", "controller.sigma=20"], 12),
    ([*TINY_SURF[1], "watchdog.out_of_band=remove", "watchdog.density_band=0.005",
      "time.dt=0.0008"], 20),
]


GROW_AFTER = 6  # steps after which the batch's rows per run grow (between the steps)


def compare_batch() -> dict:
    """The BATCH runs in one batch, each run's thread stepping it (lockstep at every phase)."""
    import threading

    from surfview.physics.cuda import CudaBatch
    from surfview.scene.loader import load_scene
    from surfview.simulation.simulation import Simulation

    batch = CudaBatch()
    gpu = [Simulation(load_scene("surf", [*overrides, "physics.backend=cuda"]), batch=batch)
           for overrides, _ in BATCH]
    batch.seal()
    gpu_stats: list = [None] * len(BATCH)
    failures: list = []

    def run(k: int, steps: range) -> None:
        try:
            for step in steps:
                if k == 0 and step == BATCH[0][1] - 1:  # its forces, then it leaves
                    gpu[k].board.place_particles()
                    gpu[k].stepper.compute_forces()
                    break
                gpu_stats[k] = gpu[k].step()
        except BaseException as err:  # reported, and the test fails on it
            failures.append(repr(err))
        finally:
            if steps.stop == BATCH[k][1]:
                gpu[k].leave_batch()

    def in_threads(part: int) -> None:
        threads = [threading.Thread(target=run, args=(k, range(*(
            (0, GROW_AFTER) if part == 0 else (GROW_AFTER, BATCH[k][1])))))
            for k in range(len(BATCH))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()

    start = time.perf_counter()
    launches = batch.launches
    in_threads(0)
    cap = batch.cap
    batch._grow(cap + 5)  # as when one run's inflow outgrows its share: every share moves
    in_threads(1)
    out = {"seconds": time.perf_counter() - start, "launches": batch.launches - launches,
           "phases": dict(batch.phases), "failures": failures, "cap": [cap, batch.cap],
           "runs": []}
    for k, (overrides, steps) in enumerate(BATCH):
        steps = gpu[k].steps  # (the first run's last step did not finish)
        cpu = Simulation(load_scene("surf", [*overrides, "physics.backend=cpu"]))
        for _ in range(steps):
            cpu_stats = cpu.step()
        out["runs"].append({"steps": [cpu.steps, gpu[k].steps],
                            **_differences({"cpu": cpu, "cuda": gpu[k]},
                                           {"cpu": cpu_stats, "cuda": gpu_stats[k]})})
    return out


# Two runs of the small surf stepped as one batch as a sweep steps them (several steps to a
# meeting of the runs: surfview.simulation.batch_steps), against the same batch stepped one
# step at a time: the PID weight shift in one run, a watchdog that removes the fluid outside a
# narrow density band and a shorter time step in the other (a call cut short after its update),
# the release within a call, inflow layers laid and outflow removed within calls, and runs of
# different lengths.
BATCH_STEPS = [
    ([*TINY_SURF[1], "controller.law=pid", "controller.z_target=-0.1"], 26),
    ([*TINY_SURF[1], "watchdog.out_of_band=remove", "watchdog.density_band=0.005",
      "watchdog.max_removed_fraction=1", "time.dt=0.0008"], 34),
]


def compare_batch_steps() -> dict:
    """The BATCH_STEPS runs in one batch through the run loop's ``advance`` (batched steps),
    and in another batch one step at a time; every difference, which must be none."""
    import threading

    from surfview.physics.cuda import CudaBatch
    from surfview.scene.loader import load_scene
    from surfview.simulation.loop import advance
    from surfview.simulation.simulation import Simulation

    def stepped(batched: bool) -> tuple:
        batch = CudaBatch()
        sims = [Simulation(load_scene("surf", [*overrides, "physics.backend=cuda"]),
                           batch=batch) for overrides, _ in BATCH_STEPS]
        batch.seal()

        def go(k: int) -> None:
            sim, steps = sims[k], BATCH_STEPS[k][1]
            try:
                if batched:
                    advance(sim, sim.start_time + steps * sim.config.time.dt)
                else:
                    for _ in range(steps):
                        sim.step()
            finally:
                sim.leave_batch()

        threads = [threading.Thread(target=go, args=(k,)) for k in range(len(sims))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        return batch, sims

    many_batch, many = stepped(True)
    _, one = stepped(False)
    out = {"phases": dict(many_batch.phases), "runs": []}
    for a, b in zip(one, many, strict=True):
        sa, sb = a.state, b.state
        run = {"steps": [a.steps, b.steps], "times": [a.time, b.time],
               "calls": b.compiled_steps.calls, "particles": [sa.n, sb.n],
               "ids_equal": bool(np.array_equal(sa.ids, sb.ids)),
               "kinds_equal": bool(np.array_equal(sa.kind, sb.kind)),
               "removed": [a.open_boundary.removed, b.open_boundary.removed],
               "added": [a.open_boundary.added, b.open_boundary.added],
               "removed_out_of_band": [a.removed_out_of_band, b.removed_out_of_band],
               "particle_steps": [a.particle_steps, b.particle_steps]}
        if run["ids_equal"]:
            for field in ("pos", "vel", "rho"):
                run[field] = float(np.abs(getattr(sa, field) - getattr(sb, field)).max())
        ba, bb = a.board, b.board
        run["board"] = max(float(np.abs(x - y).max(initial=0.0)) for x, y in (
            (ba.body.center_of_mass, bb.body.center_of_mass),
            (ba.body.com_velocity, bb.body.com_velocity), (ba.body.omega_body, bb.body.omega_body),
            (ba.body.orientation, bb.body.orientation), (ba.tracking, bb.tracking),
            (ba.load_rows, bb.load_rows), (ba.controller.state, bb.controller.state),
            (ba.law_state, bb.law_state), (a.stepper.body_motion, b.stepper.body_motion)))
        out["runs"].append(run)
    return out


def compile_kernels(signatures: dict, cc=(9, 0)) -> dict:
    """Compile every kernel for a GPU of compute capability ``cc`` (PTX, through NVVM; no GPU
    needed): the check the simulator cannot make, that each kernel types on the CUDA target."""
    from numba import cuda

    from surfview.physics.cuda import binning, kernels

    compiled = {}
    for name, variants in sorted(signatures.items()):
        kernel = getattr(kernels, name, None) or getattr(binning, name)
        for types in variants:
            ptx, _ = cuda.compile_ptx(kernel.py_func, types, cc=cc)
            compiled[name] = compiled.get(name, 0) + 1
    return compiled


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("out")
    parser.add_argument("--cases", default=",".join([*CASES, "batch", "batch_steps"]))
    parser.add_argument("--signatures", help="pickle the kernels' argument types here")
    parser.add_argument("--compile", metavar="FILE",
                        help="compile the kernels whose types FILE holds, for a GPU (no "
                        "simulator)")
    args = parser.parse_args(argv)
    if args.compile:
        with open(args.compile, "rb") as f:
            compiled = compile_kernels(pickle.load(f))
        with open(args.out, "w") as f:
            json.dump(compiled, f, indent=1)
        return 0
    signatures: dict = {}
    if args.signatures:
        _record_launches(signatures)
    special = {"batch": compare_batch, "batch_steps": compare_batch_steps}
    results = {name: special[name]() if name in special else compare(name)
               for name in args.cases.split(",")}
    with open(args.out, "w") as f:
        json.dump(results, f, indent=1)
    if args.signatures:
        with open(args.signatures, "wb") as f:
            pickle.dump(signatures, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())

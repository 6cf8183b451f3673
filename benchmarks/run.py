"""Stepping speed of the WCSPH engine: particle-steps per second and real-time factor.

    python benchmarks/run.py [--cases dambreak,block24k,block50k] [--threads 1,2] [--steps 20]
                             [--repeats 8] [--backend cpu|cuda] [--json FILE]

Each case is built from a bundled scene with overrides, stepped a few times to compile (JIT time
is excluded), then timed over ``--repeats`` blocks of ``--steps`` steps at the paper's fixed
dt = 0.0005 s in float64; the fastest block is reported. All cases (and thread counts) are
built first and their blocks alternate, one block of each in turn, so that on a machine whose
speed drifts within minutes the cases' ratios (printed for ``surf`` against ``block50k``) are
of the same moments.
``block24k`` is the 29^3 = 24,389-particle collapsing block of SPlisHSPlasH's peer benchmark
(``../shared/tools/peer-splash/run.sh``); ``block50k`` the same with 37^3 = 50,653 particles.
Particle-steps count fluid particles (the peer has no boundary particles); the wall particles'
work is included in the time and their count is printed beside it.

``surf`` is the scene a user runs, timed as ``surfview run`` steps it: after its 1-s relaxation
(the sheet established, the board released), each step with the open boundary, the board and
the controller, the watchdog's checks and the observers' samples at the scene's cadence, several
steps to a compiled call (:mod:`surfview.simulation.compiled_steps`). Each timed block
alternates with a block of the same steps taken one at a time, whose time is split into every
phase of the step (timed by the step itself, :mod:`surfview.simulation.step`), Python
included (``ms_per_phase``): neighbours, reorder, boundary pressure, momentum, continuity,
update, open boundary, board, observers (watchdog and sampling), and the remainder;
``ms_per_step_one_at_a_time`` is that loop's time per step, for the ratio.

``--backend cuda`` steps the same cases on an NVIDIA GPU (``physics.backend: cuda``; the
``--threads`` then do not apply); ``block1m`` is the block with 100^3 = 1,000,000 particles, the
size at which a GPU is busy rather than waiting on launches:

    python benchmarks/run.py --backend cuda --cases block1m,surf,block50k

``table1`` is a step of the paper's Table 1 as one batch on the GPU: the first ``--runs`` (40)
points of ``sweeps/table1.yaml``, ``surf`` each, stepped together by one
:class:`surfview.physics.cuda.CudaBatch`, each run in its thread as ``surfview sweep
--backend cuda`` runs them, with its watchdog and samples. The steps are timed after the
relaxation (untimed), with the boards free and the controllers working. It prints the batched
step's time, the particle-steps per second of all runs together and the wall time that Table
1's (1 + 10 s) / dt steps would take at that step's time:

    python benchmarks/run.py --backend cuda --cases table1

``--host-only`` times what the host does per batched step, without the GPU's work: the three
device phases return at once (no launch, no copy), so what is left is the boards' steps, each
run's watchdog and samples, and the meetings of the runs' threads. ``table1`` steps the batch
as ``surfview sweep`` does (several steps to a meeting, :mod:`surfview.simulation.batch_steps`),
``table1-stepwise`` one step at a time (three meetings a step), and the time per step is also
given as the average over the timed blocks (``ms_per_step_mean``), from which Table 1's wall
time is estimated.
The boards are released after 2 steps (with no open boundary on the device, the inflow would
otherwise pile up particles over the relaxation). With ``--runs 1`` it also splits the host's
step into its phases (board, open boundary, observers).
No GPU is needed (under the simulator, NUMBA_ENABLE_CUDASIM=1, the arrays are on the host):

    NUMBA_ENABLE_CUDASIM=1 python benchmarks/run.py --backend cuda \
        --cases table1,table1-stepwise --host-only

``--set KEY=VALUE`` changes every case (repeatable), e.g. to try a case small under numba-cuda's
simulator.
"""

from __future__ import annotations

import argparse
import json
import time

import numba
import numpy as np

from surfview.scene.loader import load_scene
from surfview.simulation.loop import Schedule, advance, check_step, run
from surfview.simulation.simulation import Simulation


def _block(edge: float) -> list[str]:
    """A cube of water of side ``edge`` against one corner of a tank twice as long."""
    e = round(edge, 6)
    return [
        "scene.name=block",
        "run.duration=10",
        f"fluid=[{{min: [0, 0, 0], max: [{e}, {e}, {e}]}}]",
        f"walls=[{{kind: tank, min: [0, 0, 0], max: [{2 * e}, {1.2 * e}, {e}]}}]",
        "domain.min=[-0.1, -0.1, -0.1]",
        f"domain.max=[{2 * e + 0.1}, {1.5 * e + 0.1}, {e + 0.1}]",
        "observe.surge_front=false",
    ]


CASES = {
    "dambreak": ("dambreak", []),
    "block24k": ("dambreak", _block(29 * 0.02)),
    "block50k": ("dambreak", _block(37 * 0.02)),
    "block1m": ("dambreak", _block(100 * 0.02)),
    "surf": ("surf", []),
}
SCENE_CASES = {"surf"}  # run through their relaxation first, timed with observers


def _scene_step(sim: Simulation, profile: dict, next_sample: list) -> None:
    """One step as the run loop takes it: the step, the watchdog, a sample when one is due."""
    stats = sim.step()
    start = time.perf_counter()
    if sim.steps % sim.config.watchdog.every == 0:
        check_step(sim, stats)
    if sim.time >= next_sample[0] - 1e-12:
        sim.sample()
        next_sample[0] += sim.config.observe.sample_interval
    profile["observers"] = profile.get("observers", 0.0) + time.perf_counter() - start


def _scene_block(sim: Simulation, steps: int, sampling: Schedule) -> None:
    """``steps`` steps as ``surfview run`` takes them: several to a compiled call where they
    may (:meth:`Simulation.step_many`), the watchdog after each call, a sample when due."""
    advance(sim, sim.time + steps * sim.config.time.dt, schedules=[sampling],
            check_every=sim.config.watchdog.every)


class CaseTimer:
    """One case, built and warmed (JIT excluded), timed one block at a time (:meth:`block`) so
    that the blocks of several cases can alternate in one process: on a shared machine whose
    speed drifts within minutes, cases timed in turn meet the same load, and the ratio of their
    fastest blocks is what the code makes of them, not when each ran.

    A scene case is timed as the run loop steps it, compiled calls included; each of its blocks
    is followed by as many steps one at a time with each phase timed (the step reads the clock
    between its phases, :mod:`surfview.simulation.step`; a timed step is taken alone), so
    ``ms_per_step_one_at_a_time`` is the time of one step per call, timing included, measured
    in the same process, alternating block by block with the other."""

    def __init__(self, case: str, threads: int, steps: int, warmup: int = 5,
                 backend: str = "cpu", extra: list[str] = ()):
        scene, overrides = CASES[case]
        self.case, self.threads, self.steps, self.backend = case, threads, steps, backend
        numba.set_num_threads(threads)
        sim = self.sim = Simulation(load_scene(scene, [*overrides, *extra,
                                                       f"physics.backend={backend}"]))
        if case in SCENE_CASES:
            run(sim, 0.05)  # the relaxation, the release and 0.05 s: compiled and established
        for _ in range(warmup):
            sim.step()
        self.next_sample = [sim.time]
        self.sampling = Schedule(sim.config.observe.sample_interval, lambda s: s.sample(),
                                 sim.time)
        self.elapsed, self.one_by_one, self.phases, self.fluid = float("inf"), float("inf"), {}, 0
        self.calls = [0, 0]  # compiled calls and the steps they took, in the timed blocks
        if case in SCENE_CASES:
            _scene_block(sim, steps, self.sampling)  # (compiles the compiled steps)

    def block(self) -> None:
        """One timed block of ``steps`` steps (and, for a scene, its phases one at a time)."""
        sim, steps, case = self.sim, self.steps, self.case
        numba.set_num_threads(self.threads)
        sim.stepper.profile = None
        fluid_before = int((sim.state.kind == 0).sum())
        driver = sim.compiled_steps
        calls_before = (driver.calls, driver.steps) if driver is not None else (0, 0)
        start = time.perf_counter()
        if case in SCENE_CASES:
            _scene_block(sim, steps, self.sampling)
        else:
            for _ in range(steps):
                sim.step()
        if self.backend == "cuda":
            from numba import cuda

            cuda.synchronize()
        block = time.perf_counter() - start
        if driver is not None:  # (the compiled blocks' calls, not the steps one at a time)
            self.calls[0] += driver.calls - calls_before[0]
            self.calls[1] += driver.steps - calls_before[1]
        if block < self.elapsed:
            self.elapsed = block
            self.fluid = 0.5 * (fluid_before + int((sim.state.kind == 0).sum()))
            if case not in SCENE_CASES:
                self.phases = dict(sim.stepper.profile or {})
        if case in SCENE_CASES:  # the same steps one at a time, each phase timed
            sim.stepper.profile = {}
            self.next_sample[0] = self.sampling.next_time
            start = time.perf_counter()
            for _ in range(steps):
                _scene_step(sim, sim.stepper.profile, self.next_sample)
            block = time.perf_counter() - start
            self.sampling.next_time = self.next_sample[0]
            if block < self.one_by_one:
                self.one_by_one = block
                self.phases = dict(sim.stepper.profile)
                self.phases["remainder"] = block - sum(self.phases.values())
        sim.stepper.profile = None

    def record(self) -> dict:
        """The fastest blocks' figures."""
        sim, case, steps, elapsed, phases = (self.sim, self.case, self.steps, self.elapsed,
                                             dict(self.phases))
        fluid = self.fluid
        if case not in SCENE_CASES:
            fluid = sim.counts["fluid"]
            if phases:
                phases["remainder"] = elapsed - sum(phases.values())
        timed = self.one_by_one if case in SCENE_CASES else elapsed
        driver = sim.compiled_steps
        return dict(
            case=case, backend=self.backend, device=_device(self.backend),
            threads=self.threads, particles=int(fluid), wall_particles=sim.counts["wall"],
            steps=steps, ms_per_step=1e3 * elapsed / steps,
            ms_per_step_one_at_a_time=(1e3 * self.one_by_one / steps if case in SCENE_CASES
                                       else None),
            compiled_calls_per_step=(self.calls[0] / max(self.calls[1], 1)
                                     if case in SCENE_CASES and driver is not None else None),
            particle_steps_per_s=fluid * steps / elapsed,
            all_particle_steps_per_s=sim.state.n * steps / elapsed,
            real_time_factor=sim.config.time.dt * steps / elapsed, precision="float64",
            percent_of_step={k: round(100 * v / timed, 1) for k, v in phases.items()},
            ms_per_phase={k: round(1e3 * v / steps, 3) for k, v in phases.items()},
        )


def measure_interleaved(cases: list[tuple[str, int]], steps: int, repeats: int = 8,
                        backend: str = "cpu", extra: list[str] = ()) -> list[dict]:
    """Every (case, threads) built first, then ``repeats`` rounds of one block of each in turn;
    the fastest block of each counts (:class:`CaseTimer`)."""
    timers = [CaseTimer(case, threads, steps, backend=backend, extra=extra)
              for case, threads in cases]
    for _ in range(repeats):
        for timer in timers:
            timer.block()
    return [timer.record() for timer in timers]


TABLE1_SWEEP = "sweeps/table1.yaml"


def _without_the_device(batch) -> None:
    """Make the batch's three device phases return at once: no fluid force on the boards,
    steady statistics, an open boundary that changes nothing (``--host-only``)."""
    from surfview.physics.fluid import (
        N_STATS,
        STAT_MAX_ACC2,
        STAT_MAX_RHO,
        STAT_MAX_SPEED2,
        STAT_MIN_RHO,
    )

    still = np.zeros((batch.runs, N_STATS))
    still[:, STAT_MAX_SPEED2], still[:, STAT_MAX_ACC2] = 2.5**2, 50.0**2
    still[:, STAT_MIN_RHO] = still[:, STAT_MAX_RHO] = 1000.0
    batch.device_forces = lambda paper: np.zeros((batch.runs, 6)) if batch.body_count else None
    batch.device_advance = lambda: still.copy()
    batch.device_boundary = lambda: np.zeros((batch.runs, 2), dtype=np.int32)
    batch._run = lambda kernel, shape, *args: None  # (a new inflow layer's one launch)


def measure_batch(runs: int, steps: int, repeats: int, backend: str, extra: list[str],
                  warmup: int = 5, host_only: bool = False, one_at_a_time: bool = False
                  ) -> dict:
    """Time ``repeats`` blocks of ``steps`` batched steps of Table 1's first ``runs`` points,
    each run stepping in a thread of its own as ``surfview sweep`` steps it (several steps to
    a meeting of the runs, :mod:`surfview.simulation.batch_steps`; with ``one_at_a_time``
    one step at a time, three meetings a step); the fastest block counts."""
    import threading
    from pathlib import Path

    from surfview.physics.cuda import CudaBatch
    from surfview.scene.loader import as_overrides
    from surfview.sweeps.sweep import load_sweep

    if backend != "cuda":
        raise SystemExit("the table1 case is a batch on the GPU: --backend cuda")
    sweep = load_sweep(Path(__file__).resolve().parent.parent / TABLE1_SWEEP)
    points = sweep.points[:runs]
    if host_only:
        # released after 2 steps: without the device's open boundary nothing leaves, so over a
        # whole relaxation the inflow would pile up particles that a real run does not have
        extra = ["relaxation.duration=0.001", *extra]
    batch = CudaBatch()
    sims = [Simulation(load_scene(sweep.scene, {**sweep.overrides(p), **as_overrides(extra),
                                                "physics.backend": "cuda"}), batch=batch)
            for p in points]
    batch.seal()
    if host_only:
        _without_the_device(batch)
    ends: list[float] = []  # when the first run finished each block (lockstep: all did)
    laps: list[dict] = []  # the phases' times summed over the runs, after each of those blocks
    failures: list[str] = []
    phases: dict[str, float] = {}
    if len(sims) == 1 and one_at_a_time:
        # the phases of one run alone (each of several threads' would hold its waits too);
        # profiling synchronizes the device at every phase, so only then
        batch.profile = phases

    def go(k: int) -> None:
        sim = sims[k]
        next_sample = [sim.time]
        sampling = Schedule(sim.config.observe.sample_interval, lambda s: s.sample(), sim.time)
        try:
            while sim.time < -1e-12:  # the relaxation, untimed: the board is then free
                _scene_step(sim, phases, next_sample)
            sampling.next_time = next_sample[0]
            for _ in range(warmup + repeats):
                if one_at_a_time:
                    for _ in range(steps):
                        _scene_step(sim, phases, next_sample)  # the watchdog and samples too
                else:
                    _scene_block(sim, steps, sampling)
                if k == 0:
                    ends.append(time.perf_counter())
                    laps.append(dict(phases))
        except BaseException as err:
            failures.append(f"run {points[k]}: {err!r}")
        finally:
            sim.leave_batch()

    threads = [threading.Thread(target=go, args=(k,)) for k in range(len(sims))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if failures:
        raise SystemExit("\n".join(failures))
    blocks = [(ends[warmup + b] - ends[warmup + b - 1], b) for b in range(repeats)]
    elapsed, fastest = min(blocks)
    before, after = laps[warmup + fastest - 1], laps[warmup + fastest]
    spent = {k: v - before.get(k, 0.0) for k, v in after.items()}
    fluid = sum(s.counts["fluid"] for s in sims)
    c = load_scene(sweep.scene, sweep.overrides(points[0]))  # (without --host-only's change)
    table1_steps = round(((c.relaxation.duration if c.relaxation else 0.0) + c.run.duration)
                         / c.time.dt)
    per_step = elapsed / steps
    # Table 1's time at the mean step (the fastest block may hold no sample of the runs)
    mean_step = (ends[-1] - ends[warmup - 1]) / (repeats * steps)
    name = "table1-host-only" if host_only else "table1"
    return dict(case=name + ("-stepwise" if one_at_a_time else ""), backend=backend,
                device="none (host only)" if host_only else _device(backend), threads=1,
                runs=len(sims), particles=int(fluid),
                wall_particles=sum(s.counts["wall"] for s in sims), steps=steps,
                ms_per_step=1e3 * per_step, particle_steps_per_s=fluid / per_step,
                all_particle_steps_per_s=sum(s.state.n for s in sims) / per_step,
                real_time_factor=c.time.dt / per_step, precision="float64",
                ms_per_step_mean=1e3 * mean_step, table1_steps=table1_steps,
                table1_minutes=table1_steps * mean_step / 60.0,
                percent_of_step={k: round(100 * v / elapsed, 1) for k, v in spent.items()}
                if len(sims) == 1 and one_at_a_time else {},
                ms_per_phase={k: round(1e3 * v / steps, 3) for k, v in spent.items()}
                if len(sims) == 1 and one_at_a_time else {})


def _device(backend: str) -> str:
    if backend == "cpu":
        return "cpu"
    from numba import cuda

    device = cuda.get_current_device()
    name = getattr(device, "name", "numba-cuda's simulator (NUMBA_ENABLE_CUDASIM=1)")
    return name.decode() if isinstance(name, bytes) else str(name)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="dambreak,block24k,block50k")
    parser.add_argument("--threads", default="1,2")
    parser.add_argument("--steps", type=int, default=20, help="steps per timed block")
    parser.add_argument("--repeats", type=int, default=8, help="timed blocks; the fastest counts")
    parser.add_argument("--backend", choices=("cpu", "cuda"), default="cpu",
                        help="physics.backend of every case (cuda: an NVIDIA GPU)")
    parser.add_argument("--runs", type=int, default=40,
                        help="runs in the table1 case's batch (Table 1 has 40)")
    parser.add_argument("--host-only", action="store_true",
                        help="table1: the host's share of a batched step alone (no GPU work)")
    parser.add_argument("--set", dest="extra", action="append", default=[], metavar="KEY=VALUE",
                        help="an override for every case (repeatable)")
    parser.add_argument("--json", metavar="FILE", help="write the records as a JSON list")
    args = parser.parse_args()
    if args.backend == "cuda":
        args.threads = "1"  # the host thread only launches
        print(f"device: {_device('cuda')}")
    records = []
    header = (f"{'case':10s} {'threads':>7s} {'fluid':>7s} {'walls':>7s} {'ms/step':>8s} "
              f"{'M p-steps/s':>11s} {'(all)':>7s} {'RT factor':>9s}")
    print(header)
    print("-" * len(header))
    cases = args.cases.split(",")
    thread_counts = [int(t) for t in args.threads.split(",")]
    batches = [c for c in cases if c in ("table1", "table1-stepwise")]
    # the single runs' blocks alternate (CaseTimer), so that their ratios are of one moment
    singles = [(c, t) for c in cases if c not in batches for t in thread_counts]
    if singles:
        records += measure_interleaved(singles, args.steps, args.repeats, args.backend,
                                       args.extra)
    for case in batches:
        records.append(measure_batch(args.runs, args.steps, args.repeats, args.backend,
                                     args.extra, host_only=args.host_only,
                                     one_at_a_time=case == "table1-stepwise"))
    for r in records:
        print(f"{r['case']:10s} {r['threads']:7d} {r['particles']:7d} {r['wall_particles']:7d} "
              f"{r['ms_per_step']:8.2f} {r['particle_steps_per_s'] / 1e6:11.2f} "
              f"{r['all_particle_steps_per_s'] / 1e6:7.2f} {r['real_time_factor']:9.3f}",
              flush=True)
    by_case = {(r["case"], r["threads"]): r for r in records}
    for t in thread_counts:
        if ("surf", t) in by_case and ("block50k", t) in by_case:
            surf, block = by_case["surf", t], by_case["block50k", t]
            print(f"\nsurf's fluid particle-steps/s on {t} threads: "
                  f"{surf['particle_steps_per_s'] / block['particle_steps_per_s']:.2f} of "
                  f"block50k's (blocks alternating)")
    for r in records:
        if r["case"].startswith("table1"):
            print(f"\n{r['case']}: {r['runs']} runs in one batch, {r['ms_per_step']:.2f} ms per "
                  f"batched step in the fastest block, {r['ms_per_step_mean']:.2f} ms on "
                  f"average; Table 1's {r['table1_steps']} steps at the average: "
                  f"{r['table1_minutes']:.1f} min")
    for r in records:
        if r.get("ms_per_step_one_at_a_time"):
            print(f"\n{r['case']} {r['threads']} threads: {r['ms_per_step']:.2f} ms per step in "
                  f"compiled calls ({r['compiled_calls_per_step']:.2f} calls a step), "
                  f"{r['ms_per_step_one_at_a_time']:.2f} ms one step at a time (same process, "
                  f"blocks alternating): "
                  f"{r['ms_per_step_one_at_a_time'] / r['ms_per_step']:.2f}x")
    print("\nms per step, by phase, one step at a time (share of the step; table1: with --runs 1 "
          "only):")
    for r in records:
        if not r["percent_of_step"]:
            continue
        print(f"  {r['case']:10s} {r['threads']} threads: "
              + ", ".join(f"{k} {r['ms_per_phase'][k]:.2f} ({v:.0f} %)"
                          for k, v in r["percent_of_step"].items()))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(records, fh, indent=2)


if __name__ == "__main__":
    main()

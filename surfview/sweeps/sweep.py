"""Headless sweeps: many runs of one scene over a grid of keys, resumable, local or on Dask.

A sweep file (YAML, read with the safe loader)::

    scene: surf                 # bundled name or path
    set:                        # overrides every run gets (optional)
      run.duration: 10
    grid:                       # every combination of these values (or: runs, a list of
      controller.sigma: [5, 10] # mappings, one run each)
      controller.z_target: [-0.6, -0.4]
    baseline: sweeps-out/table1 # another sweep's output, compared in comparison.md (optional)

Each run writes ``DIR/runs/<id>/`` (``timeseries.csv`` as it goes, ``summary.json`` atomically at
its end, with the run's point in the grid). A run whose ``summary.json`` exists is finished: a
sweep started again skips it and redoes only the rest, so a sweep killed at any moment loses at
most the runs in flight. A run that diverges or loses the board is a result with its status.

Locally the runs go to a pool of worker processes (``--workers``, default 1), each with
cores / workers numba threads: on two cores one worker with two threads steps as fast as two
with one each and finishes the first runs sooner. The workers' OpenMP threads spin between
parallel loops, the fastest on an otherwise idle machine; beside another busy process they
lose most of their speed, so give a sweep the machine or set ``OMP_WAIT_POLICY=passive``.
With ``--scheduler tcp://HOST:PORT`` the same runs go to a Dask distributed cluster instead.

On the cuda backend the runs that share what the fluid kernels read (:func:`batch_key`) step
together on the GPU, ``--batch`` of them at most (:func:`run_batch`): a batch is one worker's
job, its runs threads of that worker, each with its own outputs and summary.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import logging
import os
import shutil
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ..errors import ConfigError
from ..files import write_json_atomic
from ..interrupts import interrupt_once, interrupt_reason, worker_run
from ..record.outputs import RUNNING, effective_status, read_summary
from ..scene.loader import (
    Overrides,
    as_overrides,
    check_file_path,
    load_scene,
    read_text,
    safe_load,
    yaml_error_message,
)
from ..scene.schema import Backend
from ..simulation.threads import use_numba_threads
from ..simulation.watchdog import ERROR, INTERRUPTED, OUTPUT_FAILED, output_failure

log = logging.getLogger(__name__)

SWEEP_KEYS = ("scene", "set", "grid", "runs", "name", "baseline")


@dataclass
class Sweep:
    scene: str
    fixed: dict[str, Any] = field(default_factory=dict)   # dotted key: value, for every run
    points: list[dict[str, Any]] = field(default_factory=list)  # the varied keys of each run
    name: str = "sweep"
    baseline: str | None = None  # another sweep's output folder the report compares against

    @property
    def varied(self) -> list[str]:
        keys: list[str] = []
        for point in self.points:
            keys += [k for k in point if k not in keys]
        return keys

    def overrides(self, point: dict[str, Any]) -> dict[str, Any]:
        """One run's overrides: the sweep's ``set`` and ``--set``, then the point's keys."""
        return {**self.fixed, **point}


def load_sweep(path: str | Path, extra: Overrides = ()) -> Sweep:
    """Read and check a sweep file; ``extra`` (``--set``) applies to every run. Every run's
    configuration is built here, so a bad key or value fails before anything runs."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such sweep file")
    try:
        data = safe_load(read_text(path, "sweep file"))
    except yaml.YAMLError as err:
        raise ConfigError(yaml_error_message(err, f"sweep file {path}")) from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a sweep file is a mapping with keys {', '.join(SWEEP_KEYS)}")
    # keys as YAML gives them: a bare "?" or "1:" is a key of None or 1, not a string
    unknown = sorted(str(key) for key in data if key not in SWEEP_KEYS)
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {', '.join(unknown)}; allowed: "
                          f"{', '.join(SWEEP_KEYS)}")
    if "scene" not in data:
        raise ConfigError(f"{path}: 'scene' is missing (a bundled name or a YAML file)")
    if not isinstance(data.get("set") or {}, dict):
        raise ConfigError(f"{path}: 'set' maps dotted keys to values")
    for key, value in (data.get("set") or {}).items():
        check_file_path(str(key), value, f"sweep file {path}")
    fixed = {str(k): v for k, v in (data.get("set") or {}).items()}
    fixed.update(as_overrides(extra))
    if ("grid" in data) == ("runs" in data):
        raise ConfigError(f"{path}: give either 'grid' (every combination) or 'runs' (a list)")
    if "grid" in data:
        grid = data["grid"]
        if not isinstance(grid, dict) or not grid:
            raise ConfigError(f"{path}: 'grid' maps dotted keys to lists of values")
        for key, values in grid.items():
            if not isinstance(values, list) or not values:
                raise ConfigError(f"{path}: grid.{key} = {values!r}: must be a non-empty list")
        points = [dict(zip(grid, combo, strict=True))
                  for combo in itertools.product(*grid.values())]
    else:
        runs = data["runs"]
        if not isinstance(runs, list) or not all(isinstance(r, dict) for r in runs) or not runs:
            raise ConfigError(f"{path}: 'runs' is a list of mappings of dotted keys to values")
        points = [dict(r) for r in runs]
    for point in points:
        for key, value in point.items():
            check_file_path(str(key), value, f"sweep file {path}")
    scene = str(data["scene"])
    if not Path(scene).is_absolute() and (path.parent / scene).is_file():
        scene = str(path.parent / scene)
    baseline = data.get("baseline")
    if baseline is not None and not isinstance(baseline, str):
        raise ConfigError(f"{path}: baseline = {baseline!r}: the output folder of another sweep "
                          f"(a path, relative to the working directory)")
    sweep = Sweep(scene, fixed, points, str(data.get("name") or path.stem), baseline)
    for point in sweep.points:
        try:
            load_scene(sweep.scene, sweep.overrides(point))
        except ConfigError as err:
            raise ConfigError(f"{path}: run {point}: {err}") from None
    return sweep


def run_id(point: dict[str, Any]) -> str:
    """A folder name that says the point and cannot collide: ``sigma=10,z_target=-0.4-1a2b3c``."""
    label = ",".join(f"{k.split('.')[-1]}={v}" for k, v in point.items())
    label = "".join(c if c.isalnum() or c in "=,.-_" else "_" for c in label)[:80]
    digest = hashlib.sha1(json.dumps(point, sort_keys=True).encode()).hexdigest()[:6]
    return f"{label}-{digest}"


def run_one(scene: str, overrides: list[str], run_dir: str, point: dict, record: bool,
            threads: int) -> dict:
    """One run of the sweep, in a worker process (or on a Dask worker): its outputs in
    ``run_dir``, its summary returned. Any failure is a summary with a status."""
    use_numba_threads(threads)  # this worker's share of the cores
    run = SweepRun(scene, overrides, run_dir, point, record)
    with worker_run():  # (Ctrl-C or SIGTERM ends the run as interrupted)
        run.prepare()
        run.execute()
    return run.summary


def run_batch(jobs: list[tuple]) -> list[dict]:
    """Runs of one scene stepped together on the GPU, in a worker process: one
    :class:`surfview.physics.cuda.CudaBatch` for all, each run in a thread of its own
    (its observers, its watchdog, its outputs as when it runs alone), every step's device work
    done once for all of them. A run that fails or ends leaves the batch and the others go on.
    Their summaries, in the jobs' order."""
    if len(jobs) == 1:
        return [run_one(*jobs[0])]
    with worker_run():  # (Ctrl-C or SIGTERM ends every run of the batch as interrupted)
        return _step_together(jobs)


def _step_together(jobs: list[tuple]) -> list[dict]:
    """:func:`run_batch`'s runs, in one batch, each in a thread."""
    from ..simulation.backends import new_batch

    use_numba_threads(jobs[0][5])
    batch = new_batch()
    runs = [SweepRun(*job[:5]) for job in jobs]
    for run in runs:  # one after the other: building a scene uses every core
        run.prepare(batch)
    ready = [run for run in runs if run.sim is not None]
    if ready:
        try:
            batch.seal()
        except Exception as err:
            for run in ready:
                run.fail(err)
            ready = []
    stop = _BatchInterrupt()
    for run in ready:  # in every summary: its wall time is the batch's, shared
        run.extra["batch_runs"] = len(ready)
        run.control = stop
    ended = [threading.Event() for _ in ready]

    def execute(run: SweepRun, done: threading.Event) -> None:
        try:
            run.execute()
        finally:
            done.set()

    threads = [threading.Thread(target=execute, args=(run, done), name=f"run {run.point}",
                                daemon=True) for run, done in zip(ready, ended, strict=True)]
    for thread in threads:
        thread.start()
    # Wait on the runs' own events, in short waits, not on Thread.join. Ctrl-C reaches this
    # thread only, and (1) a join that KeyboardInterrupt cuts short marks a thread that is still
    # running as stopped (CPython 3.11's fix for bpo-45274 releases the running thread's state
    # lock), so a second join returns at once and the run is taken for one without a summary;
    # (2) when the signal's handler runs in another of this process's threads (the simulator
    # starts one per CUDA thread), a wait with no end is never woken to raise it, and the runs
    # step on to their end.
    for done in ended:
        while not done.is_set():
            try:
                done.wait(WAKE_S)
            except KeyboardInterrupt:  # every run ends at its next step, as interrupted
                stop.set()
    for run in runs:
        if run.summary is None:  # (every path sets one; a run's result is never dropped)
            run.fail(RuntimeError("the run ended without a summary"))
    return [run.summary for run in runs]


WAKE_S = 0.2  # s between two looks at a pending Ctrl-C while waiting for runs


class _BatchInterrupt(threading.Event):
    """The run control of a batch's runs: once set, each run ends at its next step as
    interrupted (a sweep resumed runs it again), as a run alone ends on Ctrl-C."""

    def steps_until_due(self, sim) -> int:
        return 1_000_000  # (an interrupt may wait for the end of a compiled call)

    def between_steps(self, sim) -> bool:
        if self.is_set():
            raise KeyboardInterrupt
        return True


class SweepRun:
    """One run of a sweep: :meth:`prepare` builds its scene and outputs (as one run of a
    ``batch``, when given), :meth:`execute` runs it; ``summary`` is its result, a failure
    included."""

    def __init__(self, scene: str, overrides: list[str], run_dir: str, point: dict,
                 record: bool):
        self.scene, self.overrides, self.point, self.record = scene, overrides, point, record
        self.out = Path(run_dir)
        self.extra = {"sweep_point": point, "sweep_overrides": overrides}
        self.sim = None
        self.control = None  # a RunControl (run_batch's interrupt)
        self.summary: dict | None = None

    def prepare(self, batch=None) -> None:
        from ..record.observers import observers_for
        from ..simulation import checkpoint
        from ..simulation.simulation import Simulation

        self.started = time.perf_counter()
        self.resume = None
        try:
            self.config = config = load_scene(self.scene, self.overrides)
            self.resume = self._checkpoint(config)
            if self.resume is None and self.out.exists():
                shutil.rmtree(self.out)  # a run cut off before its first checkpoint: again
            self.sim = Simulation(config, batch=batch)
            self.saving = None
            if checkpoint.kept_for(config):  # (a batch's runs keep no checkpoint)
                self.saving = checkpoint.Checkpointing(config.run.checkpoint_every,
                                                       self.out / checkpoint.FILE_NAME)
            if self.resume is not None:
                checkpoint.restore(self.sim, self.resume)
            made = observers_for(config, self.out, self.overrides, self.extra, self.record,
                                 self.out / "recording", checkpoints=self.saving)
            self.extra = made.writer.extra
            self.observers = made.observers  # (the writer last)
        except Exception as err:
            if self.sim is not None:
                self.sim.leave_batch()
                self.sim = None
            self.fail(err)

    def _checkpoint(self, config):
        """The checkpoint of this run cut off earlier, to go on from; None when there is none
        it can go on from (it is then run again from the start)."""
        from ..simulation import checkpoint

        if not checkpoint.kept_for(config) or not (self.out / checkpoint.FILE_NAME).exists():
            return None
        try:
            saved = checkpoint.read(self.out)
            checkpoint.refuse_other(saved, config)
        except checkpoint.CheckpointError as err:
            log.warning("%s: run again from the start (%s)", self.out, err)
            return None
        return saved

    def execute(self) -> None:
        if self.sim is None:
            return
        from ..simulation.loop import run

        try:
            result = run(self.sim, self.config.run.duration, self.observers, self.control,
                         checkpoints=self.saving, resume=self.resume)
            writer = self.observers[-1]
            summary = dict(writer.summary or self.extra)
            if summary.get("status") != result.status:  # its last summary.json failed
                summary.update(status=result.status, reason=result.reason,
                               wall_time_s=result.wall_time_s)
            self.summary = summary
        except BaseException as err:  # a result, not a crash of the sweep (nor of a batch)
            self.fail(err)
        finally:
            self.sim.leave_batch()

    def fail(self, err: BaseException) -> None:
        """The run's summary says why it failed (and is written, when the disk allows)."""
        status, reason = ERROR, f"{type(err).__name__}: {err}"
        if isinstance(err, KeyboardInterrupt):  # run again when the sweep resumes
            status, reason = INTERRUPTED, interrupt_reason(err)
        elif isinstance(err, OSError):  # an output that could not be written at the start
            failure = output_failure(err)
            status, reason = failure.status, failure.reason
        self.summary = {"status": status, "reason": reason,
                        "wall_time_s": time.perf_counter() - self.started, **self.extra}
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            write_json_atomic(self.out / "summary.json", self.summary)
        except OSError:  # the disk that refused the run refuses its summary too
            pass


def finished(out: Path, point: dict) -> dict | None:
    """The run's summary if it finished; None if it never ran, was interrupted (Ctrl-C
    reaches the workers too, and a run cut short that way is run again) or was killed (its
    summary still says ``running``: an earlier sweep was killed outright mid-run) or could not
    write its outputs (a full disk). ``RunInProgress`` when a live process is running it."""
    summary = read_summary(out / "runs" / run_id(point) / "summary.json")
    if summary is None:
        return None
    progress = summary.get("progress")
    if progress and effective_status(summary) == RUNNING:
        # its process lives (or, on another host, its progress is recent): a sweep runs it now
        pid = progress.get("pid")
        raise RunInProgress(f"{out}/runs/{run_id(point)} is being run now by process {pid} "
                            f"(another sweep into {out}?); let it finish or stop it first")
    rerun = ("interrupted", RUNNING, OUTPUT_FAILED)  # cut short, not finished
    return None if summary.get("status") in rerun else summary


AUTO_BATCH = 64  # runs per batch on the cuda backend unless --batch says otherwise


def batch_key(config) -> str:
    """What the runs of one batch must share: everything the fluid kernels read (the physics
    section, the domain) and the shape of a step (a board and its coupling, an open
    boundary)."""
    board = None if config.board is None else config.board.coupling
    return json.dumps([dataclasses.asdict(config.physics), dataclasses.asdict(config.domain),
                       board, config.free_boundary is not None], sort_keys=True, default=str)


def batches(sweep: Sweep, points: list[dict], size: int | None) -> list[list[dict]]:
    """The points in groups that run together: on the cuda backend runs that share a
    :func:`batch_key`, ``size`` at most (None: up to AUTO_BATCH); one run per group on the cpu
    backend (``size`` above 1 is then refused) or with ``size`` 1."""
    if size is not None and size < 1:
        raise ConfigError(f"--batch {size}: must be 1 or more (1: the runs one by one)")
    groups: dict[str, list[dict]] = {}
    singles: list[list[dict]] = []
    for point in points:
        config = load_scene(sweep.scene, sweep.overrides(point))
        if config.physics.backend != Backend.CUDA:
            if size is not None and size > 1:
                raise ConfigError(f"--batch {size}: batches run on the GPU, but run {point} has "
                                  f"physics.backend = {config.physics.backend}; add --backend "
                                  f"cuda, or leave --batch out")
            singles.append([point])
            continue
        groups.setdefault(batch_key(config), []).append(point)
    limit = AUTO_BATCH if size is None else size
    out = list(singles)
    for members in groups.values():
        out += [members[k:k + limit] for k in range(0, len(members), limit)]
    order = {run_id(p): k for k, p in enumerate(points)}
    return sorted(out, key=lambda group: order[run_id(group[0])])


def execute(sweep: Sweep, out: Path, workers: int = 1, scheduler: str | None = None,
            record: bool = True, progress=None, batch: int | None = None) -> list[dict]:
    """Run what is not finished yet; returns every run's summary in the sweep's order. On the
    cuda backend runs of one scene step together in batches of ``batch`` (None: as many as
    share the scene, up to AUTO_BATCH; each batch is one worker's)."""
    out = Path(out)
    results = {run_id(p): finished(out, p) for p in sweep.points}
    todo = [p for p in sweep.points if results[run_id(p)] is None]
    groups = batches(sweep, todo, batch)  # (a --batch the runs cannot take fails here)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "sweep.json", {"scene": sweep.scene, "fixed": sweep.fixed,
                                           "points": sweep.points, "name": sweep.name,
                                           "baseline": sweep.baseline})
    if progress is not None:
        progress.start(len(sweep.points), len(sweep.points) - len(todo))
    threads = max(1, (os.cpu_count() or 1) // max(1, workers))
    jobs = [[(sweep.scene, sweep.overrides(p), str(out / "runs" / run_id(p)), p, record, threads)
             for p in group] for group in groups]

    def finish(summaries: list[dict], group: list[tuple]) -> None:
        for summary, job in zip(summaries, group, strict=True):
            results[run_id(job[3])] = summary
            if progress is not None:
                progress.done(summary)

    if scheduler:
        from dask.distributed import Client
        from dask.distributed import wait as dask_wait

        with Client(scheduler) as client:
            slots = max(1, sum(client.nthreads().values()))
            def first_done(futures) -> set:
                try:
                    return dask_wait(futures, timeout=WAKE_S, return_when="FIRST_COMPLETED").done
                except TimeoutError:  # (dask's is the builtin one)
                    return set()

            _run_in_turn(jobs, slots, lambda group: client.submit(run_batch, group, pure=False),
                         first_done, finish)
    elif jobs:
        import multiprocessing

        context = multiprocessing.get_context("spawn")  # no forked OpenMP or viser state
        with ProcessPoolExecutor(max_workers=max(1, workers), mp_context=context,
                                 initializer=interrupt_once) as pool:
            try:
                _run_in_turn(jobs, max(1, workers), lambda group: pool.submit(run_batch, group),
                             lambda futures: wait(futures, WAKE_S, FIRST_COMPLETED)[0], finish)
            except KeyboardInterrupt:
                # Ctrl-C at a terminal reaches the workers as well, a SIGTERM (timeout, a
                # scheduler) or a signal sent to this process alone does not: each worker is
                # told, ends its run as interrupted with its summary written, and the pool's
                # shutdown waits for that before the interrupt goes on
                for worker in context.active_children():
                    worker.terminate()
                raise
    return [results[run_id(p)] for p in sweep.points]


def _run_in_turn(jobs: list[list[tuple]], slots: int, submit, wait_first, finish) -> None:
    """Hand the jobs (each a group of runs: one, or a batch) to an executor (a process pool,
    a Dask client) no more than ``slots`` at a time, and ``finish(summaries, group)`` each as
    it ends. An executor's own queue would start
    queued jobs after a stop, and cancelling cannot stop a job already running, so jobs go in
    one as another ends: after a run that could not write its outputs nothing new starts,
    the runs still going finish, and then ``OutputFailed`` is raised. ``wait_first`` returns
    what ended within ``WAKE_S`` (perhaps nothing), so that a Ctrl-C is seen at once (see
    :func:`run_batch`)."""
    waiting = iter(jobs)
    running: dict = {}

    def submit_next() -> None:
        job = next(waiting, None)
        if job is not None:
            running[submit(job)] = job

    for _ in range(slots):
        submit_next()
    failure = None
    while running:
        for future in wait_first(list(running)):
            summaries = future.result()
            finish(summaries, running.pop(future))
            for summary in summaries:
                if summary.get("status") == OUTPUT_FAILED:  # the next would fail alike
                    failure = failure or summary.get("reason", "")
            if failure is None:
                submit_next()
    if failure is not None:
        raise OutputFailed(failure)


class OutputFailed(Exception):
    """A run could not write its outputs (a full disk): the sweep stops, as every run after it
    would fail the same way; the runs finished are kept and a rerun resumes."""


class RunInProgress(Exception):
    """A run of the sweep is being run now by a live process: starting it again here would
    delete the folder that process writes to."""


class SweepProgress:
    """Runs done of all, with an ETA from the mean wall time of the runs finished here."""

    def __init__(self, stream=None):
        import sys

        self.stream = stream or sys.stderr

    def start(self, total: int, already: int) -> None:
        self.total, self.count, self.began, self.here = total, already, time.perf_counter(), 0
        self._show("")
        if already:
            self.stream.write(f"  ({already} finished earlier, skipped)\n")

    def done(self, summary: dict) -> None:
        self.count += 1
        self.here += 1
        self._show(f"last: {summary.get('status')}")

    def _show(self, last: str) -> None:
        elapsed = time.perf_counter() - self.began
        left = self.total - self.count
        eta = elapsed / self.here * left if self.here else float("nan")
        eta_text = f"ETA {eta / 60:.1f} min" if self.here and left else ""
        width = 30
        filled = int(width * self.count / max(self.total, 1))
        self.stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.count}/{self.total} "
                          f"runs {eta_text} {last}".rstrip() + "   ")
        if self.count == self.total:
            self.stream.write("\n")
        self.stream.flush()

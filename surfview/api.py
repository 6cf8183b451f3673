"""surfview from Python: a run or a sweep in one call, for notebooks and scripts.

    import surfview

    result = surfview.run("dambreak", set={"physics.h": 0.03}, duration=0.3)
    result.summary["status"], result.timeseries["front_x"][-1]

    table = surfview.sweep("sweeps/convergence.yaml", out="sweeps-out/convergence").table

Both go through what ``surfview run`` and ``surfview sweep`` do: the same validated scene (a bad
key or value raises :class:`~surfview.errors.ConfigError` naming it), the same outputs on
disk, the same resumable sweep.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


@dataclass
class RunOutput:
    """What one run left: ``summary`` is summary.json as a dict, ``timeseries`` its
    timeseries.csv as columns by name (``t`` among them; an empty cell is NaN)."""

    status: str
    summary: dict
    timeseries: dict[str, np.ndarray]
    folder: Path
    recording: Path | None


@dataclass
class SweepOutput:
    """A sweep's report: ``table`` is runs.csv as one dict per run (the varied keys, status,
    error, wall time, ...), ``summaries`` every run's summary in the sweep's order, ``files``
    the report's files."""

    table: list[dict[str, str]]
    summaries: list[dict]
    folder: Path
    files: list[Path]


def default_run_folder(config) -> Path:
    """``runs/<scene>-<UTC time>``, where ``surfview run`` writes without ``--out``."""
    import time

    return Path("runs") / f"{config.scene.name}-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}"


def run_headless(config, out: Path, overrides: list[str] | tuple[str, ...] = (),
                 observers: list = (), out_name: str = "--out", resume=None,
                 fresh: bool = False):
    """One headless run of ``config`` (a :class:`~surfview.scene.schema.SceneConfig`) for its
    ``run.duration`` into the folder ``out``, as ``surfview run`` and :func:`run` make it: the
    recorder (when the scene records) and the run folder observe the loop, and the run saves
    itself into ``out/checkpoint.npz`` (``run.checkpoint_every``). Returns the run's
    :class:`~surfview.simulation.loop.RunResult`, its summary (as written to summary.json) and
    its recording (None when it records none). ``overrides`` are what the recording's parameter
    log names as set on the command line; ``observers`` (a progress bar) see the run after the
    outputs do; ``out_name`` is what an error about the folder calls it (the option or argument
    the caller took it from); ``resume``: a checkpoint of the run in ``out``
    (:func:`resume_checkpoint`), which the run goes on from. A scene that relaxes starts from
    its relaxed state when one is kept for ``config`` (:mod:`surfview.simulation.relaxed_start`)
    unless ``fresh``, and keeps its own otherwise."""
    from .files import check_output_folder
    from .record.observers import observers_for
    from .simulation import checkpoint, relaxed_start
    from .simulation.loop import run as run_loop
    from .simulation.simulation import Simulation

    out = Path(out)
    check_output_folder(out, out_name)
    if config.run.record:
        check_output_folder(Path(config.run.recordings), "run.recordings")
    sim = Simulation(config)
    start = None if resume is not None or fresh else relaxed_start.load(config)
    for saved in (resume, start):
        if saved is not None:
            checkpoint.restore(sim, saved)
    keeper = relaxed_start.Keeper(config) if resume is None and start is None else None
    saving = (checkpoint.Checkpointing(config.run.checkpoint_every, out / checkpoint.FILE_NAME)
              if checkpoint.kept_for(config) else None)
    made = observers_for(config, out, overrides, checkpoints=saving)
    recording = made.recording
    if resume is not None:  # the recording the run began, which it goes on with
        recording = resume.meta["observers"].get("RerunRecorder", {}).get("path")
        recording = Path(recording) if recording else None
    result = run_loop(sim, config.run.duration, [*made.observers, *observers],
                      checkpoints=saving, resume=resume, start=start, on_release=keeper)
    return result, made.writer.summary, recording


def resume_checkpoint(folder: str | Path, scene: str | None = None,
                      overrides: Mapping[str, Any] | None = None,
                      duration: float | None = None):
    """The configuration and checkpoint to go on with the run in ``folder``: the
    configuration the checkpoint was saved with, to ``duration`` when given. ``scene`` and
    ``overrides``, when given, must resolve to that same configuration (a
    :class:`~surfview.simulation.checkpoint.CheckpointError` names the first key that
    differs)."""
    from .scene.loader import apply_overrides, config_from_plain, load_scene
    from .simulation import checkpoint

    saved = checkpoint.read(Path(folder))
    config = config_from_plain(saved.meta["config"])
    if scene is not None or overrides:
        given = (load_scene(scene, overrides or {}) if scene is not None
                 else apply_overrides(config, overrides or {}))
        checkpoint.refuse_other(saved, given)
    if duration is not None:
        config = apply_overrides(config, {"run.duration": float(duration)})
    return config, saved


def run(scene: str = "surf", *, set: Mapping[str, Any] | None = None,
        duration: float | None = None, out: str | Path | None = None,
        record: bool | None = None, preset: str = "scene",
        resume: str | Path | None = None, fresh: bool = False) -> RunOutput:
    """Run ``scene`` (a bundled name or a YAML file) headless to its end.

    ``set`` overrides dotted keys as ``--set`` does ({"controller.sigma": 20}); ``duration`` is
    ``run.duration``; ``out`` the run's folder (default ``runs/<scene>-<UTC time>``); ``record``
    false writes no rerun recording (default: as the scene says, which records); ``preset`` as
    ``--preset`` (:mod:`surfview.scene.presets`; ``set`` wins over it). ``resume``: the folder
    of a run stopped part-way, which goes on from its checkpoint to its duration (or to
    ``duration``); ``scene`` and ``set`` are then the checkpoint's. A scene that relaxes starts
    from its relaxed state when one is kept for the same configuration; ``fresh`` relaxes it
    again (docs/checkpoints.md, "A relaxed start").
    """
    from .record.outputs import read_timeseries
    from .scene.loader import load_scene
    from .scene.presets import with_preset

    if resume is not None:
        config, saved = resume_checkpoint(resume, duration=duration)
        folder = Path(resume)
        result, summary, recording = run_headless(config, folder, {}, out_name="resume",
                                                  resume=saved)
        t, series = read_timeseries(folder / "timeseries.csv")
        return RunOutput(status=result.status, summary=summary, timeseries={"t": t, **series},
                         folder=folder, recording=recording)
    overrides = with_preset(preset, dict(set or {}))
    if duration is not None:
        overrides["run.duration"] = float(duration)
    if record is not None:
        overrides["run.record"] = bool(record)
    config = load_scene(scene, overrides)
    folder = Path(out) if out is not None else default_run_folder(config)
    result, summary, recording = run_headless(config, folder, overrides, out_name="out",
                                              fresh=fresh)
    t, series = read_timeseries(folder / "timeseries.csv")
    return RunOutput(status=result.status, summary=summary, timeseries={"t": t, **series},
                     folder=folder, recording=recording)


def sweep(file: str | Path, *, set: Mapping[str, Any] | None = None,
          out: str | Path | None = None, workers: int = 1,
          record: bool = False, batch: int | None = None) -> SweepOutput:
    """Run the sweep file's grid (what is not finished in ``out`` yet) and build its report.

    ``set`` applies to every run; ``out`` defaults to ``sweeps-out/<sweep name>``; ``workers``
    processes run at once; ``record`` writes a rerun recording of every run (off by default,
    as a sweep's many runs would fill a disk with them). On the cuda backend
    (``set={"physics.backend": "cuda"}``) runs of one scene step together on the GPU, ``batch``
    at most (None: up to 64; 1: one after another), as ``surfview sweep --batch``.
    """
    from .files import check_output_folder
    from .sweeps.report import build_report
    from .sweeps.sweep import execute, load_sweep

    overrides = {**(set or {}), **({} if record else {"run.record": False})}
    spec = load_sweep(file, overrides)
    folder = Path(out) if out is not None else Path("sweeps-out") / spec.name
    check_output_folder(folder, "out")
    summaries = execute(spec, folder, workers=workers, record=record, batch=batch)
    files = build_report(folder)
    with open(folder / "runs.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    return SweepOutput(table=table, summaries=summaries, folder=folder, files=files)

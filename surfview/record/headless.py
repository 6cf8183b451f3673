"""One headless run of a scene, as ``surfview run`` and :func:`surfview.run` make it: the
recorder (when the scene records) and the run folder observe the loop, and the run folder's
``summary.json`` and ``timeseries.csv`` hold what it measured."""

from __future__ import annotations

import time
from pathlib import Path

from ..files import check_output_folder
from ..scene.schema import SceneConfig
from ..simulation.loop import RunResult, Simulation, run
from .observers import observers_for


def default_run_folder(config: SceneConfig) -> Path:
    """``runs/<scene>-<UTC time>``, where ``surfview run`` writes without ``--out``."""
    return Path("runs") / f"{config.scene.name}-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}"


def run_headless(config: SceneConfig, out: Path, overrides: list[str] | tuple[str, ...] = (),
                 observers: list = (), out_name: str = "--out"
                 ) -> tuple[RunResult, dict, Path | None]:
    """Run ``config`` for its ``run.duration`` into the folder ``out``; returns the run's result,
    its summary (as written to summary.json) and its recording (None when it records none).
    ``overrides`` are what the recording's parameter log names as set on the command line;
    ``observers`` (a progress bar) see the run after the outputs do; ``out_name`` is what an
    error about the folder calls it (the option or argument the caller took it from)."""
    out = Path(out)
    check_output_folder(out, out_name)
    if config.run.record:
        check_output_folder(Path(config.run.recordings), "run.recordings")
    sim = Simulation(config)
    made = observers_for(config, out, overrides)
    result = run(sim, config.run.duration, [*made.observers, *observers])
    return result, made.writer.summary, made.recording

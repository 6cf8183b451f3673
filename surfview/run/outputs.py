"""Run outputs: ``timeseries.csv`` written row by row as the run goes, ``summary.json`` at the end.

Each row is flushed when it is written, so a run killed at any point leaves every sample taken
until then; the summary is written to a temporary file and renamed, so it is either complete or
absent.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from ..scene.build import count_particles
from ..scene.loader import to_plain
from .loop import RunResult, Simulation
from .observables import scene_figures


def write_json_atomic(path: Path, data: dict) -> None:
    """Write ``data`` as strict JSON (NaN and infinities become null) through a temporary file,
    so that a reader never sees half a file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(_finite(data), indent=2, default=_jsonable, allow_nan=False) + "\n",
                   encoding="utf-8")
    os.replace(tmp, path)


def _finite(value):
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, np.ndarray):
        return _finite(value.tolist())
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def _jsonable(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


class RunDirectory:
    """Observer writing a run's outputs into ``out``."""

    def __init__(self, out: Path, extra_summary: dict | None = None):
        self.out = Path(out)
        self.extra = extra_summary or {}
        self.rows: list[dict[str, float]] = []
        self.summary: dict | None = None

    def on_start(self, sim: Simulation) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        self.columns = ["t", *sim.observables.columns]
        self._file = open(self.out / "timeseries.csv", "w", newline="", encoding="utf-8")
        self._csv = csv.DictWriter(self._file, fieldnames=self.columns)
        self._csv.writeheader()
        self._file.flush()
        self.started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())

    def on_sample(self, sim: Simulation, row: dict[str, float]) -> None:
        self.rows.append(row)
        # an undefined value (a probe with no fluid near it) is an empty cell, never "nan"
        self._csv.writerow({k: f"{row[k]:.9g}" if math.isfinite(row[k]) else ""
                            for k in self.columns})
        self._file.flush()

    def on_end(self, sim: Simulation, result: RunResult) -> None:
        self._file.close()
        times = np.array([r["t"] for r in self.rows])
        series = {k: np.array([r[k] for r in self.rows]) for k in self.columns[1:]}
        try:
            figures = scene_figures(sim.config, times, series, sim.board)
        except Exception as err:  # a diverged run may leave NaN series; keep the summary
            figures = {"error": f"could not compute figures: {err}"}
        self.summary = {
            "scene": sim.config.scene.name,
            "status": result.status,
            "reason": result.reason,
            "failed_at": result.failed_at,
            "steps": result.steps,
            "sim_time": result.sim_time,
            "wall_time_s": result.wall_time_s,
            "stepping_wall_time_s": result.stepping_wall_time_s,
            "started_utc": self.started,
            "particles": sim.counts,
            "particles_at_end": count_particles(sim.state),
            "removed_out_of_band": sim.removed_out_of_band,
            "relaxation": sim.relaxation,
            "particle_steps_per_s": result.particle_steps_per_s,
            "time_step": {"stepping": sim.config.time.stepping, "dt": sim.config.time.dt,
                          **sim.limits.as_dict()},
            "scene_figures": figures,
            "parameters": to_plain(sim.config),
            "parameter_changes": [dict(step=step, t=t, key=key, value=value, source=source)
                                  for step, t, key, value, source in sim.parameter_log],
            **self.extra,
        }
        write_json_atomic(self.out / "summary.json", self.summary)

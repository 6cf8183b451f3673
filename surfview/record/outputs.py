"""Run outputs: ``timeseries.csv`` written row by row as the run goes, and ``summary.json``
from the first step to the end.

Each row is flushed when it is written, so a run killed at any point leaves every sample taken
until then. ``summary.json`` exists from the start: status ``running``, with the run's
parameters and its progress (step, simulated and wall time, the figures so far, the process
and host), rewritten every ``PROGRESS_INTERVAL_S`` of wall time, and finally with the status
the run ended with. It is always written to a temporary file and renamed, so a reader never
sees half of it. A reader that finds ``running`` whose process is gone knows the run was
killed (SIGKILL, the OOM killer, a power cut) and how far it got: :func:`effective_status`.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
import socket
import time
from pathlib import Path

import numpy as np

from ..control.gains import LiveGains
from ..files import process_alive, process_start, write_json_atomic
from ..scene.build import count_particles
from ..scene.loader import to_plain
from ..simulation.loop import RunResult
from ..simulation.simulation import Simulation
from ..validation.figures import scene_figures

RUNNING = "running"  # the status a summary has until the run ends
KILLED = "killed"  # what effective_status calls a "running" summary whose process is gone
PROGRESS_INTERVAL_S = 5.0  # wall time between two rewrites of a running run's summary
# a running summary on another host is taken as killed once its progress is this old
STALE_AFTER_S = 20 * PROGRESS_INTERVAL_S


def read_summary(path: Path) -> dict | None:
    """A run's summary.json; None when there is none or it is not whole JSON (a power cut
    between the write and the disk's own flush can leave it empty): a run to do again."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        return None


def effective_status(summary: dict | None) -> str | None:
    """A summary's status, with ``running`` turned into ``killed`` when the run cannot be
    running any more: its process is gone (same host), or its progress stopped coming more
    than ``STALE_AFTER_S`` ago (another host, where the process cannot be asked)."""
    if not summary:
        return None
    status = summary.get("status")
    if status != RUNNING:
        return status
    progress = summary.get("progress") or {}
    pid, host = progress.get("pid"), progress.get("host")
    if isinstance(pid, int) and host == socket.gethostname():
        started = progress.get("pid_started")
        same = not isinstance(started, int) or process_start(pid) in (None, started)
        return RUNNING if process_alive(pid) and same else KILLED
    written = progress.get("written_unix")
    if isinstance(written, (int, float)) and time.time() - written > STALE_AFTER_S:
        return KILLED
    return RUNNING


class RunDirectory:
    """Observer writing a run's outputs into ``out``."""

    def __init__(self, out: Path, extra_summary: dict | None = None, checkpoints=None):
        self.out = Path(out)
        self.extra = extra_summary or {}
        self.checkpoints = checkpoints  # the run's Checkpointing (summary.json says of it)
        self.rows: list[dict[str, float]] = []
        self.resumes: list[dict] = []  # each time the run went on from a checkpoint
        self.branches: list[dict] = []  # each time a live run went back and branched
        self.summary: dict | None = None

    def on_start(self, sim: Simulation) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        self.columns = ["t", *sim.observables.columns]
        # unbuffered, so that a row either reaches the file whole or is cut back off it
        self._file = open(str(self.out / "timeseries.csv"), "wb", buffering=0)
        self._whole_bytes = 0
        self._append_row(None)
        self.started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        self._wall_start = time.perf_counter()
        self._process = {"pid": os.getpid(), "pid_started": process_start(os.getpid()),
                         "host": socket.gethostname()}
        self._write_progress(sim)

    def checkpoint_state(self, sim: Simulation) -> dict:
        """What a checkpoint keeps of the outputs: where ``timeseries.csv`` stands (its whole
        rows' bytes), the rows (for the figures), the start and the resumes."""
        rows = np.array([[row[k] for k in self.columns] for row in self.rows], dtype=np.float64)
        return {"csv_bytes": self._whole_bytes, "columns": self.columns,
                "rows": rows.reshape(len(self.rows), len(self.columns)),
                "started": self.started, "resumes": self.resumes, "branches": self.branches,
                "extra": self.extra}

    def on_resume(self, sim: Simulation, state: dict) -> None:
        """Go on from a checkpoint: ``timeseries.csv`` cut back to the rows it had then (the
        rows written after it, before the run stopped, are taken again), the summary the
        run's, with this resume added to its ``resumes``."""
        from ..simulation.checkpoint import CheckpointError

        path = self.out / "timeseries.csv"
        columns = [str(c) for c in state["columns"]]
        whole = int(state["csv_bytes"])
        size = path.stat().st_size if path.exists() else -1
        if columns != ["t", *sim.observables.columns] or size < whole:
            raise CheckpointError(
                f"{path} does not hold the {len(state['rows'])} rows the checkpoint saw "
                f"({'missing' if size < 0 else f'{size} bytes, {whole} expected'}): the run "
                f"folder is not the checkpoint's; start the run again")
        self.columns = columns
        self._file = open(str(path), "r+b", buffering=0)
        self._cut_back(whole)
        self.rows = [{k: float(v) for k, v in zip(columns, row, strict=True)}
                     for row in state["rows"]]
        self.started = str(state["started"])
        self.branches = list(state.get("branches", []))
        self.extra = dict(state["extra"])  # (the recording the run began, its sweep point)
        self.resumes = [*state["resumes"], {
            "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "from_step": sim.steps,
            "from_time": sim.time, "rows_kept": len(self.rows)}]
        self._wall_start = time.perf_counter()
        self._process = {"pid": os.getpid(), "pid_started": process_start(os.getpid()),
                         "host": socket.gethostname()}
        self._write_progress(sim)

    def on_rewind(self, sim: Simulation, saved) -> None:
        """The run went back to ``saved`` (a live branch): the rows so far are kept whole in
        ``timeseries.branch-<k>.csv``, ``timeseries.csv`` is cut back to the rows up to the
        checkpoint's time and goes on with the new branch, and ``branches`` in the summary
        says from which step and time, with which live values, and where the earlier rows are."""
        path = self.out / "timeseries.csv"
        earlier = self.out / f"timeseries.branch-{len(self.branches)}.csv"
        self._file.flush()
        shutil.copyfile(path, earlier)
        keep = sum(1 for row in self.rows if row["t"] <= saved.time)
        lines = path.read_bytes().split(b"\r\n")
        self._cut_back(sum(len(line) + 2 for line in lines[:1 + keep]))
        self.rows = self.rows[:keep]
        self.branches.append({
            "branch": len(self.branches) + 1, "from_step": sim.steps, "from_time": sim.time,
            "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "values": sim.live.as_dict(), "earlier_rows": earlier.name})
        self._write_progress(sim)

    def _cut_back(self, whole: int) -> None:
        """``timeseries.csv`` cut back to its first ``whole`` bytes, the next row written
        there."""
        self._file.truncate(whole)
        self._file.seek(whole)
        self._whole_bytes = whole

    def steps_until_due(self, sim: Simulation) -> int:
        return 1_000_000  # its progress file is written by the wall clock, not by the step

    def on_step(self, sim: Simulation) -> None:
        # every step, the relaxation's too: a long relaxation samples nothing
        if time.perf_counter() - self._last_progress >= PROGRESS_INTERVAL_S:
            self._write_progress(sim)

    def on_sample(self, sim: Simulation, row: dict[str, float]) -> None:
        self._append_row(row)
        self.rows.append(row)  # only once it is in the file, so the figures are of the file

    def _append_row(self, row: dict[str, float] | None) -> None:
        """One line of ``timeseries.csv`` (the header for None), written whole or not at all: a
        write cut short by a full disk is truncated back to the last whole row."""
        text = io.StringIO()
        writer = csv.DictWriter(text, fieldnames=self.columns, lineterminator="\r\n")
        if row is None:
            writer.writeheader()
        else:
            # an undefined value (a probe with no fluid near it) is an empty cell, never "nan"
            writer.writerow({k: f"{row[k]:.9g}" if math.isfinite(row[k]) else ""
                             for k in self.columns})
        data = memoryview(text.getvalue().encode("utf-8"))
        try:
            while data:
                data = data[self._file.write(data):]
        except OSError as err:
            os.ftruncate(self._file.fileno(), self._whole_bytes)
            self._file.seek(self._whole_bytes)
            raise OSError(err.errno, err.strerror, self._file.name) from err
        self._whole_bytes = self._file.tell()

    def _write_progress(self, sim: Simulation) -> None:
        """summary.json of a run still going: status ``running`` and how far it got."""
        self._last_progress = time.perf_counter()
        try:
            figures = self._figures(sim)
        except Exception as err:  # figures of a few samples may not exist yet
            figures = {"error": f"could not compute figures yet: {err}"}
        summary = self._summary(sim, RUNNING, "", figures)
        summary["progress"] = {
            "steps": sim.steps, "sim_time": sim.time,
            "wall_time_s": time.perf_counter() - self._wall_start,
            "samples": len(self.rows), **self._process,
            "written_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "written_unix": time.time()}
        write_json_atomic(self.out / "summary.json", summary)

    def _figures(self, sim: Simulation) -> dict:
        times = np.array([r["t"] for r in self.rows])
        series = {k: np.array([r[k] for r in self.rows]) for k in self.columns[1:]}
        return scene_figures(sim.config, times, series, sim.board)

    def on_end(self, sim: Simulation, result: RunResult) -> None:
        self._file.close()
        try:
            figures = self._figures(sim)
        except Exception as err:  # a diverged run may leave NaN series; keep the summary
            figures = {"error": f"could not compute figures: {err}"}
        self.summary = self._summary(sim, result.status, result.reason, figures, result)
        write_json_atomic(self.out / "summary.json", self.summary)

    def _summary(self, sim: Simulation, status: str, reason: str, figures: dict,
                 result: RunResult | None = None) -> dict:
        wall = time.perf_counter() - self._wall_start
        return {
            "scene": sim.config.scene.name,
            "status": status,
            "reason": reason,
            "failed_at": result.failed_at if result else None,
            "steps": result.steps if result else sim.steps,
            "sim_time": result.sim_time if result else sim.time,
            "wall_time_s": result.wall_time_s if result else wall,
            "stepping_wall_time_s": result.stepping_wall_time_s if result else None,
            "started_utc": self.started,
            "particles": sim.counts,
            "particles_at_end": count_particles(sim.state),
            "removed_out_of_band": sim.removed_out_of_band,
            "removed_out_of_domain": sim.removed_out_of_domain,
            "removed_too_fast": sim.removals.total["too_fast"],
            "relaxation": sim.relaxation.as_dict() if sim.relaxation else {},
            "particle_steps_per_s": (result.particle_steps_per_s if result else
                                     sim.particle_steps / wall if wall > 0 else None),
            "time_step": {"stepping": sim.config.time.stepping, "dt": sim.config.time.dt,
                          **sim.limits.as_dict()},
            "scene_figures": figures,
            "parameters": to_plain(sim.config),  # as loaded: the start's values
            "live_values": {"start": LiveGains(sim.config.controller,
                                               sim.config.surfer).as_dict(),
                            "end": sim.live.as_dict()},
            "parameter_changes": [dict(step=step, t=t, key=key, value=value, source=source)
                                  for step, t, key, value, source in sim.parameter_log],
            "checkpoints": self.checkpoints.as_dict() if self.checkpoints else None,
            "resumes": self.resumes,
            "branches": self.branches,
            **self.extra,
        }


def read_timeseries(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A run's timeseries.csv as (t, the other columns by name); an empty cell is NaN."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return np.zeros(0), {}
    names = [k for k in rows[0] if k != "t"]
    t = np.array([float(r["t"]) for r in rows])
    series = {k: np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows])
              for k in names}
    return t, series

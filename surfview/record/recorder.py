"""Every run recorded with rerun: an observer of the run loop that writes one ``.rrd`` file.

The recorder never steps the simulation. It writes, on the timelines ``step`` (sequence) and
``sim_time`` (duration, negative during the relaxation), only what the scene has:

=====================  ===========================================================  =========
entity                 what                                                         when
=====================  ===========================================================  =========
``world/boundary``     wall and ramp particles                                      static
``world/fluid``        fluid particle positions, coloured by speed                  every k steps
``world/board``        the board's pose (Transform3D; quaternion in rerun's xyzw)   samples, frames
``world/board/shape``  the board's box                                              static
``world/contacts``     the surfer's two contact forces T W, (1 - T) W, as arrows     every sample
``metrics/...``        Z, Z~, abs_error, theta, theta_observed, T, sigma, mu,       every sample
                       real_time_factor, and the scene's other observables; the
                       probes under ``metrics/pressure/<name>`` [Pa] and
                       ``metrics/height/<name>`` [m]
``params``             a text log of every parameter, with who set it: the scene    start, and at
                       file, the command line, a slider                             each change
``status``             how the run ended                                            the end
=====================  ===========================================================  =========

k is ``run.record_fluid_every`` (steps). The fluid frames are nearly all of the file: about
(fluid particles x 15 bytes) per frame before compression, so at k = 40 a 10-s ``surf`` run at
dt = 0.0005 (500 frames of about 7,000 particles) takes some tens of MB; halving k doubles it.

A default blueprint is stored in the file: the 3-D view beside the time series and the
parameter log. The file is flushed at the end of the run however it ends (completed, diverged,
body lost, interrupted, stopped from the viewer), so what it holds is valid up to there.
"""

from __future__ import annotations

import errno
import fcntl
import logging
import time
import uuid
from pathlib import Path

import numpy as np

from ..colors import speed_colors
from ..physics.particles import FLUID, WALL
from ..scene.loader import as_overrides, to_plain
from ..simulation.watchdog import RunStatus

log = logging.getLogger(__name__)

# sampled series -> metrics entity names
METRIC_NAMES = {"z": "metrics/position/Z", "abs_error": "metrics/error/abs_error",
                "theta_target": "metrics/inclination/theta", "theta_observed":
                "metrics/inclination/theta_observed", "T": "metrics/weight_ratio/T",
                "integral": "metrics/error/integral"}


def recording_path(folder: Path, scene: str) -> Path:
    """``<folder>/<scene>-<UTC time>-<short id>.rrd``."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    return Path(folder) / f"{scene}-{stamp}-{uuid.uuid4().hex[:6]}.rrd"


def _flatten(prefix: str, value, out: dict) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else k, v, out)
    elif isinstance(value, list) and value and isinstance(value[0], dict):
        for i, v in enumerate(value):
            _flatten(f"{prefix}.{i}", v, out)
    else:
        out[prefix] = value


class RerunRecorder:
    """Observer writing the run to ``path`` (a new file; its folder is created)."""

    def __init__(self, path: Path, overrides=(), fluid_every: int | None = None,
                 limit_mb: float | None = None):
        self.path = Path(path)
        self.overrides = as_overrides(overrides)  # what the command line set
        self.fluid_every = fluid_every
        self.limit_mb = limit_mb  # None: run.recording_limit_mb; 0: no limit
        self.limit_reached: str | None = None  # what was said when the budget ran out
        self.rec = None
        self._writing = None  # the file held open with a shared lock while the run writes it
        self._logged_changes = 0
        self._last_rate = (None, None)
        self._segment: Path | None = None  # a resumed run's segment of the recording
        self.branch = 0  # a live run's branch: its metrics go under .../branch<k> (k > 0)

    # -- observer -----------------------------------------------------------------------------

    def on_start(self, sim) -> None:
        import rerun as rr

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream("surfview", recording_id=self.path.stem)
        self.rec.save(str(self.path), default_blueprint=self._blueprint(sim))
        # A shared lock for as long as the run writes the file: `surfview replay` must not
        # rewrite a recording under a live writer (it would go on writing to the replaced
        # file). The kernel drops the lock with the process, however the process ends.
        self._writing = open(self.path, "rb")
        fcntl.flock(self._writing, fcntl.LOCK_SH)
        if self.fluid_every is None:
            self.fluid_every = sim.config.run.record_fluid_every
        if self.limit_mb is None:
            self.limit_mb = sim.config.run.recording_limit_mb
        self._time(sim)
        s = sim.state
        self.rec.log("world/boundary", rr.Points3D(s.pos[s.kind == WALL].astype(np.float32),
                                                   radii=0.35 * sim.config.physics.dx,
                                                   colors=(150, 150, 160)), static=True)
        if sim.board is not None:
            self.rec.log("world/board/shape", rr.Boxes3D(half_sizes=[0.5 * sim.board.extent],
                                                         colors=(235, 130, 40),
                                                         fill_mode="solid"), static=True)
        self._log_parameters(sim)
        self._log_fluid(sim)
        self._log_board(sim)

    def checkpoint_state(self, sim) -> dict:
        """What a checkpoint keeps of the recording: its file (and so its id), the parameter
        changes logged, the budget's state."""
        return {"path": str(self.path), "logged_changes": self._logged_changes,
                "limit_reached": self.limit_reached, "fluid_every": self.fluid_every,
                "limit_mb": self.limit_mb, "branch": self.branch}

    def on_resume(self, sim, state: dict) -> None:
        """Go on with the recording a checkpoint names: a new segment beside it, of the same
        recording id (one timeline), joined to it when the run ends (:meth:`on_end`)."""
        import rerun as rr

        self.path = Path(state["path"])
        self._logged_changes = int(state["logged_changes"])
        self.limit_reached = state["limit_reached"]
        self.fluid_every, self.limit_mb = int(state["fluid_every"]), state["limit_mb"]
        self.branch = int(state.get("branch", 0))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._segment = _next_segment(self.path)
        self.rec = rr.RecordingStream("surfview", recording_id=self.path.stem)
        self.rec.save(str(self._segment))
        self._writing = open(self._segment, "rb")
        fcntl.flock(self._writing, fcntl.LOCK_SH)
        self._time(sim)
        self.rec.log("params", rr.TextLog(
            f"resumed from the checkpoint of step {sim.steps}, t = {sim.time:.4f} s",
            level="INFO"))
        self._log_where_it_stands(sim)

    def on_rewind(self, sim, saved) -> None:
        """The run went back to ``saved`` and branches: its metrics from now on are logged
        beside the earlier branch's, as ``<metric>/branch<k>`` (one plot shows both), and the
        branch is logged (from which step and time, with which live values)."""
        import rerun as rr

        self.branch += 1
        self._logged_changes = len(saved.meta["simulation"]["parameter_log"])
        self._time(sim)
        values = ", ".join(f"{k} = {v:g}" for k, v in sim.live.as_dict().items())
        self.rec.log("params", rr.TextLog(
            f"branch {self.branch}: back to step {sim.steps}, t = {sim.time:.4f} s, with "
            f"{values}", level="INFO"))
        self._log_where_it_stands(sim)

    def _log_where_it_stands(self, sim) -> None:
        """After a resume or a branch: the changes not logged yet, the fluid (within the
        budget) and the board as they stand."""
        self._log_changes(sim)
        if self.limit_reached is None:
            self._log_fluid(sim)
        self._log_board(sim)

    def steps_until_due(self, sim) -> int:
        """Steps until the next fluid frame (one while a parameter change waits to be
        logged)."""
        if len(sim.parameter_log) > self._logged_changes:
            return 1
        return self.fluid_every - sim.steps % self.fluid_every

    def on_step(self, sim) -> None:
        if len(sim.parameter_log) > self._logged_changes:
            self._log_changes(sim)
        if sim.steps % self.fluid_every == 0:
            self._time(sim)
            if self.limit_reached is None and self._over_budget(sim):
                self._stop_fluid_frames(sim)
            if self.limit_reached is None:
                self._log_fluid(sim)
            self._log_board(sim)

    def on_sample(self, sim, row: dict[str, float]) -> None:
        import rerun as rr

        self._time(sim)
        for key, value in row.items():
            if key == "t":
                continue
            self.rec.log(self._metric_name(sim, key), rr.Scalars(value))
        board = sim.board
        if board is not None and board.controller is not None:
            self.rec.log(self._branched("metrics/position/Z_target"),
                         rr.Scalars(board.controller.z_target))
            self.rec.log(self._branched("metrics/gains/sigma"),
                         rr.Scalars(sim.parameter("controller.sigma")))
            self.rec.log(self._branched("metrics/gains/mu"),
                         rr.Scalars(sim.parameter("controller.mu")))
        wall = time.perf_counter()
        last_wall, last_time = self._last_rate
        if last_wall is not None and wall > last_wall:
            self.rec.log("metrics/speed/real_time_factor",
                         rr.Scalars((sim.time - last_time) / (wall - last_wall)))
        self._last_rate = (wall, sim.time)
        self._log_board(sim)

    def _metric_name(self, sim, key: str) -> str:
        if key in sim.observables.pressure_names:
            name = f"metrics/pressure/{key}"
        elif key in sim.observables.height_names:
            name = f"metrics/height/{key}"
        else:
            name = METRIC_NAMES.get(key, f"metrics/observables/{key}")
        return self._branched(name)

    def _branched(self, name: str) -> str:
        return f"{name}/branch{self.branch}" if self.branch else name

    def on_end(self, sim, result) -> None:
        import rerun as rr

        if self.rec is None:
            return
        try:
            if len(sim.parameter_log) > self._logged_changes:
                self._log_changes(sim)
            self._time(sim)
            try:
                if self.limit_reached is None:
                    self._log_fluid(sim)
                self._log_board(sim)
            except Exception:  # a diverged state may hold NaN; the status still goes in
                log.exception("could not record the final state")
            level = "INFO" if result.status == RunStatus.COMPLETED else "WARN"
            self.rec.log("status", rr.TextLog(
                f"{result.status}: {result.steps} steps, t = {result.sim_time:.4f} s"
                + (f" ({result.reason})" if result.reason else ""), level=level))
        finally:
            try:
                self.rec.flush()
            except RuntimeError as err:  # rerun's file writer stopped: a write it could not do
                raise OSError(errno.EIO, f"rerun could not finish the recording ({err}); "
                              f"{_free_space(self.path.parent)}", str(self.path)) from err
            finally:
                self.rec.disconnect()
                if self._writing is not None:
                    self._writing.close()
                    self._writing = None
        if self._segment is not None:  # a resumed run: its segments joined into one file
            try:
                join_recordings(self.path)
            except RuntimeError as err:
                log.warning("%s", err)

    # -- the size budget ----------------------------------------------------------------------

    def _over_budget(self, sim) -> bool:
        """The file on disk (what rerun has flushed so far) past ``limit_mb``."""
        if not self.limit_mb:
            return False
        try:
            size = self.path.stat().st_size
        except OSError:
            return False
        return size >= self.limit_mb * 1e6

    def _stop_fluid_frames(self, sim) -> None:
        import rerun as rr

        self.limit_reached = (f"recording limit of {self.limit_mb:g} MB reached at t = "
                              f"{sim.time:.3f} s (step {sim.steps}): no more fluid frames; the "
                              f"metrics, the board and the parameter log go on")
        log.warning("%s: %s", self.path, self.limit_reached)
        self.rec.log("status", rr.TextLog(self.limit_reached, level="WARN"))

    # -- parts --------------------------------------------------------------------------------

    def _time(self, sim) -> None:
        self.rec.set_time("step", sequence=sim.steps)
        self.rec.set_time("sim_time", duration=sim.time)

    def _blueprint(self, sim):
        import rerun.blueprint as rrb

        plots = [rrb.TimeSeriesView(origin="metrics/position", name="Z and Z~ [m]"),
                 rrb.TimeSeriesView(origin="metrics/error", name="|Z - Z~| [m]"),
                 rrb.TimeSeriesView(origin="metrics/inclination", name="theta, theta^ [rad]"),
                 rrb.TimeSeriesView(origin="metrics/weight_ratio", name="T")]
        if sim.board is None or sim.board.controller is None:
            plots = [rrb.TimeSeriesView(origin="metrics/observables", name="observables")]
            if sim.observables.pressure_names:
                plots.insert(0, rrb.TimeSeriesView(origin="metrics/pressure",
                                                   name="probe pressure [Pa]"))
            if sim.observables.height_names:
                plots.insert(1, rrb.TimeSeriesView(origin="metrics/height",
                                                   name="water height [m]"))
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial3DView(origin="world", name="scene"),
                rrb.Vertical(*plots, rrb.TextLogView(origin="params", name="parameters"),
                             row_shares=[2] * len(plots) + [1]),
                column_shares=[3, 2]),
            collapse_panels=True)

    def _log_parameters(self, sim) -> None:
        import rerun as rr

        from_cli = set(self.overrides)
        values: dict = {}
        _flatten("", to_plain(sim.config), values)
        for key, value in values.items():
            source = "command line" if any(key == k or key.startswith(k + ".") for k in from_cli) \
                else "scene file"
            self.rec.log("params", rr.TextLog(f"{key} = {value!r} ({source})", level="INFO"))

    def _log_changes(self, sim) -> None:
        import rerun as rr

        for step, t, key, value, source in sim.parameter_log[self._logged_changes:]:
            self.rec.set_time("step", sequence=step)
            self.rec.set_time("sim_time", duration=t)
            self.rec.log("params", rr.TextLog(f"{key} = {value!r} ({source})", level="INFO"))
        self._logged_changes = len(sim.parameter_log)
        self._time(sim)

    def _log_fluid(self, sim) -> None:
        import rerun as rr

        s = sim.state
        fluid = s.kind == FLUID
        speed = np.linalg.norm(s.vel[fluid], axis=1)
        self.rec.log("world/fluid", rr.Points3D(s.pos[fluid].astype(np.float32),
                                                colors=speed_colors(speed),
                                                radii=0.4 * sim.config.physics.dx))

    def _log_board(self, sim) -> None:
        import rerun as rr

        board = sim.board
        if board is None:
            return
        body = board.body
        w, x, y, z = body.orientation
        self.rec.log("world/board", rr.Transform3D(translation=body.position,
                                                   quaternion=rr.Quaternion(xyzw=[x, y, z, w])))
        if sim.config.surfer is not None:
            weight = sim.parameter("surfer.weight")
            nose, tail = body.world(np.array([board.nose_local, board.tail_local]))
            down = np.array([0.0, -1.0, 0.0])
            shares = np.array([board.weight_ratio, 1.0 - board.weight_ratio])
            vectors = shares[:, None] * weight * 0.02 * down  # 2 cm per newton
            self.rec.log("world/contacts", rr.Arrows3D(origins=np.array([nose, tail]) - vectors,
                                                       vectors=vectors, colors=(200, 30, 30)))


def rerun_command() -> list[str]:
    """The rerun CLI that ships in the rerun-sdk wheel."""
    import shutil
    import sys

    binary = shutil.which("rerun")
    return [binary] if binary else [sys.executable, "-m", "rerun"]


def _free_space(folder: Path) -> str:
    """What is left on the disk that holds ``folder``, for an error message."""
    import shutil

    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return "its disk could not be read"
    return "its disk is full" if free < 1_000_000 else f"{free / 1e6:.0f} MB free on its disk"


RRD_MAGIC = b"RRF2"  # the FourCC every rerun 0.41 recording starts with
VERIFY_TIMEOUT_S = 600  # rerun rrd verify reads the whole file
REPAIR_TIMEOUT_S = 1200  # rrd merge reads it and writes it again


def verify_recording(path: Path) -> tuple[bool, str]:
    """``rerun rrd verify``: whether the file loads, and what rerun said.

    rerun 0.41 passes an empty file, or one cut off inside its first header, as "0 files
    verified without error"; such a file holds nothing to replay, so it does not verify here.
    """
    import subprocess

    with open(path, "rb") as fh:
        head = fh.read(len(RRD_MAGIC))
    if head != RRD_MAGIC:
        what = "it is empty" if not head else "it does not start with rerun's RRF2 header"
        return False, f"not a rerun recording: {what}"
    try:
        check = subprocess.run([*rerun_command(), "rrd", "verify", str(path)],
                               capture_output=True, text=True, timeout=VERIFY_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"{path}: rerun rrd verify took longer than {VERIFY_TIMEOUT_S} s"
                           ) from None
    said = (check.stdout + check.stderr).strip()
    if check.returncode == 0 and said.startswith("0 files verified"):
        return False, "rerun found no messages in it (0 files verified)"
    return check.returncode == 0, said


def being_written(path: Path) -> bool:
    """Whether a run is writing ``path`` now (its recorder holds a shared lock on it)."""
    try:
        with open(path, "rb") as fh:  # closing it lets go of the lock taken here
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:  # unreadable: the verify that follows says so
        pass
    return False


def _next_segment(path: Path) -> Path:
    """The file of a resumed run's part of the recording ``path``: ``<stem>.resume-<k>.rrd``."""
    k = 1 + len(_segments(path))
    return path.with_name(f"{path.stem}.resume-{k}.rrd")


def _segments(path: Path) -> list[Path]:
    """The resumed runs' segments of the recording ``path``, in the order they were written."""
    found = path.parent.glob(f"{path.stem}.resume-*.rrd")
    return sorted(found, key=lambda p: int(p.stem.rsplit("-", 1)[-1]))


def join_recordings(path: Path) -> None:
    """The recording ``path`` and its resumed runs' segments made one file of one recording
    id (``rerun rrd merge``, which reads a segment cut off by a kill as far as it goes); the
    segments are removed once the joined file verifies. RuntimeError when it cannot be done
    (the segments then stay beside it, each replayable)."""
    import os
    import subprocess

    parts = _segments(path)
    if not parts:
        return
    tmp = path.with_name(f".{path.stem}.join.rrd")
    try:
        merge = subprocess.run([*rerun_command(), "rrd", "merge", "--continue-on-error",
                                str(path), *map(str, parts), "-o", str(tmp)],
                               capture_output=True, text=True, timeout=REPAIR_TIMEOUT_S)
        joined, said = verify_recording(tmp) if tmp.is_file() else (False, merge.stderr)
        if merge.returncode != 0 or not joined:
            last = said.strip().splitlines()[-1] if said.strip() else "rerun rrd merge failed"
            raise RuntimeError(f"{path}: its resumed segments could not be joined ({last})")
        os.replace(tmp, path)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise RuntimeError(f"{path}: its resumed segments could not be joined ({err})") from None
    finally:
        tmp.unlink(missing_ok=True)
    for part in parts:
        part.unlink(missing_ok=True)


def repair_recording(path: Path) -> str | None:
    """Make a recording cut off by a kill readable again; None if it needed nothing.

    A run killed outright (SIGKILL, the OOM killer) never reaches the recorder's flush, and
    rerun 0.41 writes an .rrd's footer (its manifest) only when the stream is closed: the file
    holds every message written so far but fails ``rerun rrd verify`` ("Missing RRD footer").
    rerun's own ``rrd merge --continue-on-error`` reads such a file message by message and
    writes a complete one, footer included; the result must verify before it replaces the
    original. Rolling the recording over into closed segments instead would leave a viewer
    with many files to open for one run, and rerun 0.41 has no reader that opens them as one.

    A recording that a live run is still writing has no footer either; it is not touched.
    Every failure is a ``RuntimeError`` with a one-line message.
    """
    import os
    import subprocess

    path = Path(path)
    if being_written(path):
        raise RuntimeError(f"{path} is still being written by a running surfview process; "
                             f"it gets its footer when that run ends; replay it then")
    ok, said = verify_recording(path)
    if ok:
        return None
    if said.startswith("not a rerun recording"):
        raise RuntimeError(f"{path}: {said}")
    tmp = path.with_name(f".{path.stem}.repair.rrd")
    try:
        try:
            merge = subprocess.run([*rerun_command(), "rrd", "merge", "--continue-on-error",
                                    str(path), "-o", str(tmp)], capture_output=True, text=True,
                                   timeout=REPAIR_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise RuntimeError(f"{path} cannot be repaired: rerun rrd merge took longer than "
                               f"{REPAIR_TIMEOUT_S} s") from None
        except OSError as err:
            raise RuntimeError(f"{path} cannot be repaired: {err}") from None
        repaired, after = (verify_recording(tmp) if tmp.is_file()
                           else (False, merge.stderr.strip()))
        if merge.returncode != 0 or not repaired:
            last = after.strip().splitlines()[-1] if after.strip() else "rerun rrd merge failed"
            raise RuntimeError(f"{path} cannot be repaired: {last}")
        try:
            os.replace(tmp, path)
        except OSError as err:
            raise RuntimeError(f"{path} cannot be repaired: {err.strerror} writing beside it"
                               ) from None
    finally:
        tmp.unlink(missing_ok=True)  # a merge cut short (Ctrl-C, a timeout) leaves nothing
    first = said.splitlines()[0] if said else "it did not verify"
    return (f"{path} was cut off ({first.split(': ', 1)[-1]}); rewritten with rerun rrd merge, "
            f"it verifies")

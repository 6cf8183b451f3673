"""Checkpoints: a run saved whole, so that it goes on later as if it had never stopped.

A checkpoint holds everything the next steps and the run's outputs depend on: the particles
(every field of the live rows, in their order in memory), the pair list kept over steps with
its candidates (a run continued from a checkpoint sums the same pairs in the same order), the
walls' choice, the board's motion and mass properties, the controller's state and integral,
the weight shift's state, the open boundary, the watchdog's removals, the clock, the live
values and their log, and what the run loop and its observers keep (the schedules, the
samples so far, where ``timeseries.csv`` stood). The work arrays of the step are not in it:
each step writes them before anything reads them.

The file is a NumPy ``.npz`` (a zip of ``.npy`` arrays, stored uncompressed) with one more
member, ``meta.json``: the format and its version, the scene, the resolved configuration and
the scalars. Any Python with NumPy reads it (``np.load(path)["stepper.particles.pos"]``,
``json.loads(np.load(path)["meta.json"])``), any zip tool lists it, and it needs no library
beyond what the run already uses (HDF5 would need h5py). It is written to ``<name>.part`` and
renamed over the previous one once whole and flushed to disk, so a write cut short (a kill,
a full disk) leaves the previous checkpoint as it was.
"""

from __future__ import annotations

import json
import math
import os
import time
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..physics.stepper import FluidStepper, StepStats
from ..scene.loader import to_plain
from ..scene.schema import Backend
from .simulation import Simulation

FORMAT = "surfview-checkpoint"
VERSION = 1
FILE_NAME = "checkpoint.npz"  # in the run's folder
META = "meta.json"
# keys a resumed run may set otherwise than the run saved: how long it goes on, and how
# often it saves (neither changes a step)
RESUMABLE_CHANGES = ("run.duration", "run.checkpoint_every")


def kept_for(config) -> bool:
    """Whether runs of ``config`` can be saved: the cpu backend's, whose state a checkpoint
    holds (:func:`capture` refuses the cuda backend's stepper)."""
    return config.physics.backend == Backend.CPU


class CheckpointError(ConfigError):
    """A checkpoint that cannot be continued from: not whole, of another format version, or
    of another scene or configuration. One line, which names what differs."""


@dataclass
class Checkpoint:
    """A run's state: ``arrays`` by dotted name, ``meta`` the scalars (plain JSON)."""

    arrays: dict[str, np.ndarray]
    meta: dict
    path: Path | None = field(default=None, compare=False)  # the file it was read from

    @property
    def time(self) -> float:
        return float(self.meta["simulation"]["time"])

    @property
    def steps(self) -> int:
        return int(self.meta["simulation"]["steps"])

    def part(self, prefix: str) -> dict[str, np.ndarray]:
        """The arrays under ``prefix`` (``"stepper."``), the prefix taken off their names."""
        return {k[len(prefix):]: v for k, v in self.arrays.items() if k.startswith(prefix)}


class Checkpointing:
    """How a run saves itself (:func:`surfview.simulation.loop.run` calls :meth:`save`):
    every ``every`` seconds of simulated time (0: only on Ctrl-C, SIGTERM and at the end),
    to the file ``path`` (None: none) and to ``keep`` (a callable taking each checkpoint and
    why it was taken: a viewer keeps recent ones in memory). ``written`` counts the files
    written, ``save_s`` the wall time they took (the copy of the state and the write),
    ``last`` says of the last one."""

    def __init__(self, every: float, path: Path | None = None, keep=None):
        self.every, self.path, self.keep = float(every), path, keep
        self.written, self.save_s = 0, 0.0
        self.last: dict | None = None

    def save(self, checkpoint: Checkpoint, why: str, capture_s: float = 0.0) -> None:
        """Keep and write ``checkpoint`` (taken ``capture_s`` seconds of wall time ago)."""
        checkpoint.meta["why"] = why  # every, interrupted, stopped, end
        if self.keep is not None:
            self.keep(checkpoint, why)
        if self.path is None:
            return
        began = time.perf_counter()
        size = write(self.path, checkpoint)
        spent = time.perf_counter() - began + capture_s
        self.written += 1
        self.save_s += spent
        self.last = {"why": why, "t": checkpoint.time, "step": checkpoint.steps,
                     "bytes": size, "save_s": spent, "path": str(self.path)}

    def as_dict(self) -> dict:
        """summary.json's ``checkpoints``."""
        return {"every": self.every, "path": str(self.path) if self.path else None,
                "written": self.written, "save_s": self.save_s, "last": self.last}


def capture(sim: Simulation, loop: dict | None = None,
            observers: dict[str, dict] | None = None) -> Checkpoint:
    """``sim``'s state between two steps, with the run loop's (``loop``: its schedules) and
    each observer's (by name: plain values, and arrays, which go with the arrays); copies, so
    that the run may go on while it is written (or kept in memory)."""
    if not isinstance(sim.stepper, FluidStepper):
        raise CheckpointError(f"physics.backend = {sim.config.physics.backend}: checkpoints are "
                              f"of the cpu backend's runs (set physics.backend=cpu)")
    arrays = {f"stepper.{k}": v for k, v in sim.stepper.checkpoint().items()}
    if sim.board is not None:
        arrays.update({f"board.{k}": v for k, v in sim.board.checkpoint().items()})
    arrays["live"] = sim.live.values.copy()
    plain_observers: dict[str, dict] = {}
    for name, state in (observers or {}).items():
        plain_observers[name] = {}
        for key, value in state.items():
            if isinstance(value, np.ndarray):
                arrays[f"observers.{name}.{key}"] = value.copy()
            else:
                plain_observers[name][key] = value
    stats = asdict(sim.last_stats) if sim.last_stats is not None else None
    meta = {
        "format": FORMAT, "version": VERSION, "scene": sim.config.scene.name,
        "config": to_plain(sim.config),
        "written_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "simulation": {
            "time": sim.time, "steps": sim.steps, "particle_steps": sim.particle_steps,
            "particle_count": sim.state.n,
            "last_stats": stats, "parameter_log": [list(e) for e in sim.parameter_log],
            "removals": sim.removals.checkpoint(),
            "open_boundary": (sim.open_boundary.checkpoint()
                              if sim.open_boundary is not None else None),
            "relaxation": sim.relaxation.as_dict() if sim.relaxation is not None else None},
        "loop": loop or {},
        "observers": plain_observers,
    }
    return Checkpoint(arrays, meta)


def restore(sim: Simulation, checkpoint: Checkpoint) -> None:
    """Put ``checkpoint``'s state into ``sim``, a simulation just built from the same
    configuration (:func:`refuse_other` first). The relaxation's result and the loop's and
    observers' states are the run loop's to take (``checkpoint.meta``)."""
    if not isinstance(sim.stepper, FluidStepper):
        raise CheckpointError(f"physics.backend = {sim.config.physics.backend}: a checkpoint "
                              f"continues on the cpu backend (set physics.backend=cpu)")
    s = checkpoint.meta["simulation"]
    sim.stepper.restore(checkpoint.part("stepper."))
    if sim.board is not None:
        sim.board.restore(checkpoint.part("board."))
    sim.live.values[:] = checkpoint.arrays["live"]
    sim.time, sim.steps = float(s["time"]), int(s["steps"])
    sim.particle_steps = int(s["particle_steps"])
    sim.last_stats = StepStats(**s["last_stats"]) if s["last_stats"] is not None else None
    sim.parameter_log = [(int(step), float(t), str(key), float(value), str(source))
                         for step, t, key, value, source in s["parameter_log"]]
    sim.removals.restore(s["removals"])
    if sim.open_boundary is not None:
        sim.open_boundary.restore(s["open_boundary"])


def observer_state(checkpoint: Checkpoint, name: str) -> dict:
    """What the observer ``name`` kept in ``checkpoint``: its plain values and its arrays."""
    state = dict(checkpoint.meta.get("observers", {}).get(name, {}))
    state.update(checkpoint.part(f"observers.{name}."))
    return state


def write(path: Path, checkpoint: Checkpoint, part: Path | None = None) -> int:
    """Write ``checkpoint`` to ``path`` whole or not at all (``<name>.part``, or ``part``,
    flushed, then renamed over the previous one); its size in bytes. An OSError (a full disk)
    leaves the previous checkpoint and no ``.part``."""
    path = Path(path)
    part = Path(part) if part is not None else path.with_name(path.name + ".part")
    try:
        with open(part, "wb") as fh:
            with zipfile.ZipFile(fh, "w", zipfile.ZIP_STORED, allowZip64=True) as archive:
                archive.writestr(META, json.dumps(checkpoint.meta, allow_nan=True))
                for name, values in checkpoint.arrays.items():
                    with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                        np.lib.format.write_array(member, np.asarray(values),
                                                  allow_pickle=False)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(part, path)
    except BaseException:
        part.unlink(missing_ok=True)
        raise
    _sync_folder(path.parent)
    return path.stat().st_size


def _sync_folder(folder: Path) -> None:
    """The rename itself on disk (a power cut after it keeps the new file's name)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def read(path: Path) -> Checkpoint:
    """The checkpoint in ``path`` (a file, or a run folder holding :data:`FILE_NAME`);
    :class:`CheckpointError` when there is none, it is not whole, or it is of another format
    or version."""
    path = Path(path)
    if path.is_dir():
        path = path / FILE_NAME
    if not path.exists():
        raise CheckpointError(f"{path}: no checkpoint there (a run writes one every "
                              f"run.checkpoint_every seconds, on Ctrl-C or SIGTERM and at its end)")
    try:
        with np.load(path, allow_pickle=False) as npz:
            meta = json.loads(npz[META])
            if not isinstance(meta, dict) or meta.get("format") != FORMAT:
                raise CheckpointError(f"{path}: not a surfview checkpoint")
            if meta.get("version") != VERSION:
                raise CheckpointError(
                    f"{path}: checkpoint format version {meta.get('version')!r}, this surfview "
                    f"reads version {VERSION}: continue it with the surfview that wrote it, or "
                    f"start the run again")
            arrays = {name: npz[name] for name in npz.files if name != META}
    except CheckpointError:
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
        raise CheckpointError(f"{path}: not a whole checkpoint ({type(err).__name__}: "
                              f"{err}); the run folder is as it was") from err
    return Checkpoint(arrays, meta, path)


def refuse_other(checkpoint: Checkpoint, config,
                 may_differ: tuple[str, ...] = RESUMABLE_CHANGES) -> None:
    """CheckpointError naming the first key where ``config`` differs from the configuration
    the checkpoint was saved with (the keys ``may_differ`` may; one ending in a dot names
    every key under it)."""
    where = checkpoint.path or "the checkpoint"
    saved, now = checkpoint.meta.get("config", {}), to_plain(config)
    if checkpoint.meta.get("scene") != config.scene.name:
        raise CheckpointError(f"{where} is of scene {checkpoint.meta.get('scene')!r}, not "
                              f"{config.scene.name!r}")
    for key, (was, is_now) in _differences(saved, now).items():
        if not any(key == k or (k.endswith(".") and key.startswith(k)) for k in may_differ):
            raise CheckpointError(f"{where} was saved with {key} = {was!r}, this run has "
                                  f"{key} = {is_now!r}: resume with the same settings, or start "
                                  f"a new run")


def _differences(a, b, prefix: str = "") -> dict[str, tuple]:
    """Dotted keys whose values differ between two plain configurations."""
    if isinstance(a, dict) and isinstance(b, dict):
        out: dict[str, tuple] = {}
        for key in [*a, *(k for k in b if k not in a)]:
            out.update(_differences(a.get(key), b.get(key), f"{prefix}{key}."))
        return out
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and len(a) == len(b):
        out = {}
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            out.update(_differences(x, y, f"{prefix}{k}."))
        return out
    same = a == b or (isinstance(a, float) and isinstance(b, float)
                      and math.isnan(a) and math.isnan(b))
    return {} if same else {prefix.rstrip("."): (a, b)}

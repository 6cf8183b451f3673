"""Files written whole or not at all, whether a process still runs, and whether an output
folder can be made: what the run folder, the sweep, the reports and the figures all need, below
every layer that writes.

A file is written to a temporary name beside it and renamed over it (:func:`written_whole`),
so a reader, or a run killed half-way, never sees half a file; JSON is written strict (NaN and
infinities become null). A process is alive when the kernel knows it and it is not a zombie,
and its start time (from /proc) tells it from a later process that was given the same pid.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from pathlib import Path

import numpy as np

from .errors import ConfigError


@contextlib.contextmanager
def written_whole(path: Path):
    """Yield a temporary path beside ``path`` to write to; on success it replaces ``path`` in
    one rename, so a reader (or a run killed half-way) never sees half a file. On failure (a
    full disk) the temporary file is removed, ``path`` is left as it was, and the error names
    ``path``. The temporary name keeps the suffix, so matplotlib still knows a ``.png``."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise OSError(err.errno, err.strerror, str(path)) from err
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(path: Path, text: str) -> None:
    with written_whole(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_json_atomic(path: Path, data: dict) -> None:
    """Write ``data`` as strict JSON (NaN and infinities become null), whole or not at all."""
    write_text_atomic(path, json.dumps(_finite(data), indent=2, default=_jsonable,
                                       allow_nan=False) + "\n")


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


def _proc_stat(pid: int) -> list[str] | None:
    """/proc/PID/stat's fields from the third on (after the command name, which may hold
    spaces); None without /proc (not Linux) or once the process is gone."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None


def process_alive(pid: int) -> bool:
    """Whether a process ``pid`` runs here; a zombie (killed, not yet reaped by a parent that
    died with it, as under a container's init) does not."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    fields = _proc_stat(pid)
    return fields is None or fields[0] not in ("Z", "X")  # no /proc: the signal's answer


def process_start(pid: int) -> int | None:
    """When process ``pid`` started (clock ticks after boot, /proc/PID/stat's 22nd field), so
    that a pid the kernel gave to another process since is not taken for the run; None
    without /proc."""
    fields = _proc_stat(pid)
    try:
        return int(fields[19]) if fields else None
    except (IndexError, ValueError):
        return None


def check_output_folder(path: Path, what: str) -> None:
    """Refuse, before anything is written, an output folder that is a file or cannot be
    created: its nearest existing ancestor must be a writable folder."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{what} {path}: a file of that name exists; give a folder name")
    ancestor = path
    while not ancestor.exists():
        if ancestor.parent == ancestor:
            break
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ConfigError(f"{what} {path}: {ancestor} is a file, so the folder cannot be made")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ConfigError(f"{what} {path}: {ancestor} is not writable; choose another folder")

"""A relaxed start: a scene's state at its release (t = 0), kept so that it need not relax again.

A scene with a relaxation (``relaxation.duration`` > 0: the sheet forming on the ramp with the
board held) spends that stage before anything a user came for happens. The first run of a
configuration saves its state at the release, a checkpoint (:mod:`.checkpoint`), into the
user's cache; the next run of the same resolved configuration starts from it, at t = 0, with
the rows, figures and recording of a run that relaxed itself (the state is the one the
relaxation ends in, bit for bit, and the relaxation's report comes with it).

The cache is ``$SURFVIEW_CACHE_DIR``, else ``$XDG_CACHE_HOME/surfview``, else
``~/.cache/surfview``, in ``relaxed/<key>.npz``. The key is a SHA-256 of the resolved
configuration without its ``run`` section (how long a run goes on and what it writes do not
change a step), of every source file of the package (a changed step must not start from a state
the old one made), and of the format version and the numba and NumPy versions. The newest
:data:`KEEP` states are kept. A cached state that cannot be read is deleted and the scene relaxes.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path

import numba
import numpy as np

from ..compile_cache import source_digests
from ..scene.loader import to_plain
from . import checkpoint
from .checkpoint import Checkpoint, CheckpointError

log = logging.getLogger(__name__)

KEEP = 20  # relaxed states kept in the cache, the newest (surf's own h: 5.6 MB each)
FOLDER = "relaxed"
_PACKAGE = Path(__file__).resolve().parents[1]


def cache_folder() -> Path:
    """Where relaxed states are kept (see the module's docstring)."""
    root = os.environ.get("SURFVIEW_CACHE_DIR")
    if root:
        return Path(root) / FOLDER
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "surfview" / FOLDER


def key(config) -> str:
    """The cache key of ``config``'s relaxed state."""
    plain = to_plain(config)
    plain.pop("run", None)
    digest = hashlib.sha256()
    digest.update(json.dumps(plain, sort_keys=True, allow_nan=True).encode())
    digest.update(json.dumps(source_digests(_PACKAGE), sort_keys=True).encode())
    digest.update(f"{checkpoint.VERSION} {numba.__version__} {np.__version__}".encode())
    return digest.hexdigest()[:32]


def path_of(config) -> Path:
    return cache_folder() / f"{config.scene.name}-{key(config)}.npz"


def relaxes(config) -> bool:
    """Whether ``config`` has a relaxation a cached state could spare (on the cpu backend,
    whose state a checkpoint holds)."""
    return (config.relaxation is not None and config.relaxation.duration > 0
            and checkpoint.kept_for(config))


def load(config) -> Checkpoint | None:
    """The cached relaxed state of ``config``, or None (none kept, or one that cannot be read,
    which is then deleted)."""
    if not relaxes(config):
        return None
    path = path_of(config)
    if not path.exists():
        return None
    try:
        saved = checkpoint.read(path)
        checkpoint.refuse_other(saved, config, may_differ=("run.",))
    except CheckpointError as err:
        log.warning("relaxed start %s set aside: %s", path.name, err)
        path.unlink(missing_ok=True)
        return None
    os.utime(path)  # (the newest are kept)
    return saved


class Keeper:
    """Saves the state at the release into the cache (the run loop's ``on_release``), when the
    relaxation ran as the configuration has it: no live value changed on the way."""

    def __init__(self, config):
        self.config = config
        self.path: Path | None = None  # where it was saved, once it was

    def __call__(self, taken: Checkpoint, changed: bool) -> None:
        if changed or not relaxes(self.config):
            return
        path = path_of(self.config)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            # (two runs of one configuration may keep theirs at once: a part of each's own)
            checkpoint.write(path, taken, path.with_name(f"{path.name}.{os.getpid()}.part"))
        except OSError as err:  # a cache that cannot be written costs the next start its time
            log.warning("could not keep the relaxed state in %s: %s", path.parent, err)
            return
        self.path = path
        _keep_newest(path.parent, KEEP)


def _keep_newest(folder: Path, keep: int) -> None:
    states = sorted(folder.glob("*.npz"), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in states[keep:]:
        old.unlink(missing_ok=True)

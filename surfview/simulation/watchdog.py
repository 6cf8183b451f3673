"""Checks that stop a failing run at the step where it failed.

A run ends with one of the statuses below; ``completed`` is the only good one. The checks read the
statistics that every step already computes (:class:`surfview.physics.stepper.StepStats`), so they
cost nothing extra.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import StrEnum

from ..physics.stepper import StepStats
from ..scene.schema import SceneConfig


class RunStatus(StrEnum):
    """How a run ended, as summary.json, the report and the viewer write and read it (a str:
    ``RunStatus.COMPLETED == "completed"``)."""

    COMPLETED = "completed"
    DIVERGED = "diverged"
    LEFT_DOMAIN = "left_domain"
    BODY_LEFT_DOMAIN = "body_left_domain"
    INTERRUPTED = "interrupted"
    STOPPED = "stopped"  # ended from outside: the viewer reset or shut down
    OUTPUT_FAILED = "output_failed"  # an output could not be written: disk full, read-only, gone
    ERROR = "error"  # anything else that stopped a run from starting (a sweep keeps it)


COMPLETED = RunStatus.COMPLETED
DIVERGED = RunStatus.DIVERGED
LEFT_DOMAIN = RunStatus.LEFT_DOMAIN
BODY_LEFT_DOMAIN = RunStatus.BODY_LEFT_DOMAIN
INTERRUPTED = RunStatus.INTERRUPTED
STOPPED = RunStatus.STOPPED
OUTPUT_FAILED = RunStatus.OUTPUT_FAILED
ERROR = RunStatus.ERROR


@dataclass
class Failure:
    status: str
    reason: str


def output_failure(err: OSError) -> Failure:
    """The run's end when writing an output failed (``OSError`` from an observer): what could
    not be written, why, and what to do about it, in one line."""
    import errno

    cache_file = _numba_cache_file(err)
    if cache_file is not None:  # a cold cache on a full disk: the kernels cannot be compiled
        return Failure(OUTPUT_FAILED, f"numba could not write its compiled-code cache: "
                                      f"{cache_file}: {err.strerror or err}; free space there "
                                      f"or set NUMBA_CACHE_DIR to a folder on another disk")
    where = f"{err.filename}: " if err.filename else ""
    fix = {errno.ENOSPC: "free space on that disk or write elsewhere (--out, --recordings)",
           errno.EDQUOT: "free space within your quota or write elsewhere (--out, --recordings)",
           errno.EROFS: "that file system is read-only; write elsewhere (--out, --recordings)",
           errno.EACCES: "write to a folder you may write to (--out, --recordings)",
           errno.EPERM: "write to a folder you may write to (--out, --recordings)",
           errno.EFBIG: "a file outgrew this process's size limit (ulimit -f); raise it",
           }.get(err.errno, "check the output folder (--out, --recordings)")
    what = err.strerror or str(err)
    return Failure(OUTPUT_FAILED, f"writing an output failed: {where}{what}; {fix}")


def _numba_cache_file(err: OSError) -> str | None:
    """The cache file numba was writing when ``err`` was raised, if it was numba's cache (its
    OSError names no file, so the file is read from the writer's frame); else None."""
    tb = err.__traceback__
    found = None
    while tb is not None:
        code = tb.tb_frame.f_code
        if code.co_filename.replace("\\", "/").endswith("numba/core/caching.py"):
            path = tb.tb_frame.f_locals.get("path")  # _save_data's file (the index's has none)
            found = path if isinstance(path, str) else (found or "numba's cache folder")
        tb = tb.tb_next
    return found


def density_limits(config: SceneConfig) -> tuple[float, float]:
    band, rho0 = config.watchdog.density_band, config.physics.rho0
    return rho0 * (1 - band), rho0 * (1 + band)


REMOVAL_CAUSES = {
    "out_of_band": "for leaving the density band (watchdog.density_band = {band:g})",
    "out_of_domain": "for leaving domain.min..max",
    "too_fast": "alone in the air faster than {speed:.2f} m/s (watchdog.max_speed_fraction = "
                "{fraction:g} c)",
}


class Removals:
    """The fluid particles the watchdog removed, by cause (:data:`REMOVAL_CAUSES`): in all, and
    over the last ``watchdog.removal_window`` of simulated time, which is what the budget
    ``max_removed_fraction`` is judged on. A run with an open boundary renews its water, and
    one without an end (the viewer's) would spend any budget counted since t = 0: the splash a
    steady flow throws is a rate, and a flow that diverges exceeds it within the window."""

    def __init__(self, window: float):
        self.window = window
        self.total = dict.fromkeys(REMOVAL_CAUSES, 0)
        self._events: deque[tuple[float, str, int]] = deque()  # (time, cause, count)

    def add(self, cause: str, count: int, time: float) -> None:
        if count:
            self.total[cause] += count
            self._events.append((time, cause, count))

    def checkpoint(self) -> dict:
        """The totals and the removals still in the window, for a checkpoint."""
        return {"total": dict(self.total), "events": [list(e) for e in self._events]}

    def restore(self, saved: dict) -> None:
        """Take a :meth:`checkpoint`."""
        self.total = {cause: int(saved["total"].get(cause, 0)) for cause in REMOVAL_CAUSES}
        self._events = deque((float(t), cause, int(n)) for t, cause, n in saved["events"])

    def recent(self, now: float) -> dict[str, int]:
        """Removals by cause within the window ending at ``now``."""
        while self._events and self._events[0][0] <= now - self.window:
            self._events.popleft()
        out = dict.fromkeys(REMOVAL_CAUSES, 0)
        for _, cause, count in self._events:
            out[cause] += count
        return out


def removed_too_many(recent: dict[str, int], fluid_now: int,
                     config: SceneConfig) -> Failure | None:
    """With any of the watchdog's removals on: a failure once more fluid was removed within
    the last ``watchdog.removal_window`` than ``max_removed_fraction`` of the fluid there is."""
    wd = config.watchdog
    count = sum(recent.values())
    if count > wd.max_removed_fraction * max(fluid_now, 1):
        words = dict(band=wd.density_band, fraction=wd.max_speed_fraction,
                     speed=wd.max_speed_fraction * config.physics.sound_speed)
        why = [f"{n} {REMOVAL_CAUSES[cause].format(**words)}"
               for cause, n in recent.items() if n]
        return Failure(DIVERGED, f"{count} fluid particles were removed within "
                                 f"watchdog.removal_window = {wd.removal_window:g} s, "
                                 f"{' and '.join(why)}, more than watchdog.max_removed_fraction "
                                 f"= {wd.max_removed_fraction:g} of the fluid ({fluid_now})")
    return None


def lone_neighbours(smoothing_ratio: float) -> float:
    """Fewer fluid neighbours within 2h than this and a particle is alone in the air (a
    splash): a quarter of the lattice points a full kernel support holds, 4/3 pi (2 h/dx)^3
    (8.4 at h = dx; a particle at a flat free surface has about half the full count)."""
    return 0.25 * 4.0 / 3.0 * math.pi * (2.0 * smoothing_ratio) ** 3


def check(stats: StepStats, config: SceneConfig) -> Failure | None:
    """The first failed check, or None when the step is sane."""
    ph, wd = config.physics, config.watchdog
    if stats.not_finite:
        return Failure(DIVERGED, f"{stats.not_finite} fluid particle(s) with NaN or infinite state")
    lo, hi = density_limits(config)
    if wd.out_of_band == "stop" and (stats.min_density < lo or stats.max_density > hi):
        return Failure(
            DIVERGED,
            f"fluid density {stats.min_density:.1f}..{stats.max_density:.1f} kg/m^3 left the band "
            f"{lo:.0f}..{hi:.0f} (watchdog.density_band = {wd.density_band:g})",
        )
    limit = wd.max_speed_fraction * ph.sound_speed
    if stats.max_speed > limit:
        where = " in the water" if wd.too_fast == "remove" else ""
        return Failure(
            DIVERGED,
            f"particle speed {stats.max_speed:.2f} m/s{where} exceeds {limit:.2f} m/s "
            f"({wd.max_speed_fraction:g} c): weak compressibility no longer holds",
        )
    if stats.outside:
        return Failure(LEFT_DOMAIN,
                       f"{stats.outside} particle coordinate(s) outside domain.min..max")
    return None

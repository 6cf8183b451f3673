"""What several test modules share: the CLI as a subprocess, ``rerun rrd verify``, CI's flag,
the child-process settings a test needs (Ctrl-C's default, a file-size limit), a warm numba
cache, a run's board state as one vector, and an observer that corrupts a run's state."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def run_cli(*args: str, timeout: float = 600, cwd: Path | None = None,
            env: dict | None = None) -> subprocess.CompletedProcess:
    """Run ``surfview ARGS`` as a user would, in a subprocess (``env``: variables to add)."""
    return subprocess.run([sys.executable, "-m", "surfview", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd or REPO,
                          env={**os.environ, **env} if env else None)


class StepsOnly:
    """A :class:`surfview.simulation.loop.StepObserver` that only looks at each step: a test's
    observer overrides ``on_step`` (and ``steps_until_due`` where it wants each step)."""

    def on_start(self, sim) -> None: ...
    def on_sample(self, sim, row) -> None: ...
    def on_end(self, sim, result) -> None: ...


def rrd_verify(path: Path) -> subprocess.CompletedProcess:
    """``rerun rrd verify PATH`` with the viewer binary that ships in the rerun-sdk wheel."""
    import shutil

    rerun = shutil.which("rerun")
    command = [rerun] if rerun else [sys.executable, "-m", "rerun"]
    check = subprocess.run([*command, "rrd", "verify", str(path)], capture_output=True,
                           text=True, timeout=120)
    if check.returncode == 0 and "0 files verified" in check.stdout + check.stderr:
        check.returncode = 1  # rerun 0.41 passes an empty file; nothing in it is not a recording
    return check


def running_under_ci() -> bool:
    """CI sets CI to true (or 1, yes); there a test that cannot run must fail, not skip."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no", "off")


def restore_sigint() -> None:
    """``preexec_fn`` for a child that a test stops with SIGINT: give it Ctrl-C's default
    disposition, as a terminal would. A shell that starts the test run in the background
    (``cmd &``) makes SIGINT ignored, the children inherit that, and Python then never turns
    SIGINT into KeyboardInterrupt."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def limit_file_size(limit_bytes: int):
    """A child's ``ulimit -f``: a write past ``limit_bytes`` fails with EFBIG, as one past a full
    disk fails with ENOSPC, without a full disk or any privilege."""
    def limit() -> None:
        import resource
        import signal

        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # else the kernel kills the writer
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return limit


def warm_numba_cache(command: list[str]) -> None:
    """Run ``command`` once with no limit, so that every kernel it needs is in numba's cache
    before a limited run: with a cold cache, the limit stops numba writing its cache before
    the run writes a row (``test_a_cold_numba_cache_that_cannot_be_written_...``)."""
    warm = subprocess.run(command, capture_output=True, text=True, timeout=600, cwd=REPO)
    assert warm.returncode == 0, warm.stderr


def board_state(sim):
    """A run's board and controller as one vector: centre of mass, its velocity, body-frame
    angular velocity, orientation, theta, J, T and the mean abs(Z - Z~), for comparing two
    runs."""
    import numpy as np

    b = sim.board
    return np.concatenate([b.body.center_of_mass, b.body.com_velocity, b.body.omega_body,
                           b.body.orientation, [b.controller.theta, b.controller.integral,
                                                b.weight_ratio, b.mean_abs_error]])


class InjectNaN:
    """An observer that corrupts one fluid particle's velocity at the third sample (between two
    steps, or two compiled calls): the next step's statistics find it."""

    def __init__(self):
        self.samples = 0

    def on_start(self, sim) -> None: ...

    def on_sample(self, sim, row) -> None:
        import numpy as np

        self.samples += 1
        if self.samples == 3:
            sim.state.vel[np.flatnonzero(sim.state.kind == 0)[0], 1] = np.nan

    def on_end(self, sim, result) -> None: ...

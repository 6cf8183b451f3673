import os
import subprocess
import sys
from pathlib import Path

import pytest

# Hypothesis keeps its example database and caches under .hypothesis/ in the working directory;
# the tests must write nothing into the repository, so they go to a temporary folder
os.environ.setdefault("HYPOTHESIS_STORAGE_DIRECTORY",
                      __import__("tempfile").mkdtemp(prefix="surfview-hypothesis-"))

REPO = Path(__file__).resolve().parents[1]
# what installing and importing the package writes beside it; anything else is a test's output
NOT_OUTPUTS = {".git", "__pycache__", ".pytest_cache", "build"}


def repo_files() -> set[str]:
    found = set()
    for root, dirs, files in os.walk(REPO):
        dirs[:] = [d for d in dirs if d not in NOT_OUTPUTS and not d.endswith(".egg-info")]
        found.update(os.path.relpath(os.path.join(root, f), REPO) for f in files)
    return found


def pytest_sessionstart(session):
    session.config._repo_files_before = repo_files()


def pytest_sessionfinish(session, exitstatus):
    """Tests write into their tmp_path, never into the repository (recordings/, runs/,
    sweeps-out/ included): a file that appeared during the session fails it."""
    before = getattr(session.config, "_repo_files_before", None)
    if before is None:
        return
    written = sorted(repo_files() - before)
    if written:
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        message = ("tests wrote into the repository: " + ", ".join(written[:10])
                   + (f" and {len(written) - 10} more" if len(written) > 10 else ""))
        if reporter is not None:
            reporter.write_line(message, red=True)
        else:
            print(message, file=sys.stderr)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def run_cli(*args: str, timeout: float = 600, cwd: Path | None = None,
            env: dict | None = None) -> subprocess.CompletedProcess:
    """Run ``surfview ARGS`` as a user would, in a subprocess (``env``: variables to add)."""
    return subprocess.run([sys.executable, "-m", "surfview", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd or REPO,
                          env={**os.environ, **env} if env else None)


class StepObserver:
    """An observer of the run loop that only looks at each step (override ``on_step``)."""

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


@pytest.fixture
def cli():
    return run_cli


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

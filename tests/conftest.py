import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def run_cli(*args: str, timeout: float = 600, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``surfview ARGS`` as a user would, in a subprocess."""
    return subprocess.run([sys.executable, "-m", "surfview", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd or REPO)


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

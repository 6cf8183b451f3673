import os
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import pytest

# The suite shares the cores with its own background runs (below): numba's OpenMP threads wait
# for each other asleep, not spinning, so that a core a test's step leaves idle is idle
os.environ.setdefault("OMP_WAIT_POLICY", "passive")

# Hypothesis keeps its example database and caches under .hypothesis/ in the working directory;
# the tests must write nothing into the repository, so they go to a temporary folder
os.environ.setdefault("HYPOTHESIS_STORAGE_DIRECTORY",
                      __import__("tempfile").mkdtemp(prefix="surfview-hypothesis-"))

# A scene that relaxes keeps its relaxed state in the user's cache and the next run of the same
# configuration starts from it: the suite keeps its own (a test that must relax, relaxes), and
# each test a fresh one (fixture below), so that no test starts from another's relaxation
os.environ["SURFVIEW_CACHE_DIR"] = tempfile.mkdtemp(prefix="surfview-cache-")

from helpers import REPO, run_cli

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


# -- runs that start in the background when the tests are collected -----------------------------
#
# A few tests read the outputs of a long run (10 s of the paper's surf, the cuda simulator's
# agreement cases): minutes of one core each, and most of that time the rest of the suite leaves
# a core idle (a browser drawing, a subprocess starting, a test waiting). A test marked
#
#     @pytest.mark.background("name", "surfview", "run", "surf", "--out", "{out}", cost=180)
#
# has its command run in the background from the moment the session's tests are collected, at
# the lowest CPU priority (it runs on what the other tests leave, and they keep their speed),
# with ``{out}`` a fresh folder of its own ("surfview" stands for this Python's ``-m surfview``,
# "python" for this Python; ``env=`` adds variables). As many run at once as there are cores,
# the costliest first (``cost``: about how many seconds of one core it takes), so that the last
# to end ends soonest (two may compile the same numba kernels into a cold cache at once; see
# ``test_no_serial_cached_kernel_calls_a_parallel_one`` for what that once broke). The
# tests marked with one run after all the others, and the ``background`` fixture waits for it
# (starting it at once if it is still queued) and returns it as a CompletedProcess (with
# ``out``). Tests that name the same run share it; one that no selected test names never starts.


def _lowest_priority() -> None:
    """``preexec_fn`` of a background run: a session of its own, its scheduling group's nice
    and its own at 19, and killed with the test session.

    Linux schedules sessions as groups (autogroup) and shares the cores fairly between the
    groups, so a plain nice 19 counts only within pytest's own group: a test's subprocess in a
    session of its own (``start_new_session``) would share the cores half and half with it, and
    a two-thread numba step waits on its starved partner (a sweep's 6-s run took 100 s). The
    group's own nice, 19, makes it yield to every other group. Not SCHED_IDLE: with two such
    runs beside a two-thread numba step, the step slowed thirtyfold (kernel 6.18, measured)."""
    os.setsid()
    try:
        with open("/proc/self/autogroup", "w") as group:
            group.write("19")
    except OSError:  # no autogroup (another kernel, another OS): the process's nice is all
        pass
    os.nice(19)
    try:  # killed when the thread that started it ends: the session's, however it ends
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class BackgroundRun:
    def __init__(self, name: str, args: tuple, env: dict | None, cost: float, folder: Path):
        self.spec, self.cost = (args, env), cost
        self.name, self.out = name, folder / name
        self.out.mkdir(parents=True)
        self.command = [*([sys.executable, "-m", "surfview"] if args[0] == "surfview"
                          else [sys.executable if args[0] == "python" else args[0]]),
                        *(str(a).replace("{out}", str(self.out)) for a in args[1:])]
        self.env = {**os.environ, **(env or {})}
        self.proc: subprocess.Popen | None = None
        self.done: subprocess.CompletedProcess | None = None

    def start(self) -> None:
        self._stdout = open(self.out.parent / f"{self.name}.stdout", "w+")
        self._stderr = open(self.out.parent / f"{self.name}.stderr", "w+")
        self.proc = subprocess.Popen(self.command, cwd=REPO, env=self.env, stdout=self._stdout,
                                     stderr=self._stderr, text=True, preexec_fn=_lowest_priority)

    def wait(self, timeout: float) -> subprocess.CompletedProcess:
        if self.done is None:
            self.proc.wait(timeout)
            outputs = []
            for stream in (self._stdout, self._stderr):
                stream.seek(0)
                outputs.append(stream.read())
                stream.close()
            self.done = subprocess.CompletedProcess(self.command, self.proc.returncode,
                                                    *outputs)
            self.done.out = self.out
        return self.done

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def pytest_configure(config):
    config.addinivalue_line("markers", "background(name, *command, env=None, cost=10): a run "
                            "this test reads, run in the background from the moment the tests "
                            "are collected (tests/conftest.py)")


def pytest_collection_modifyitems(session, config, items):
    """The tests that read a background run go last, so that it has the longest to run."""
    items.sort(key=lambda item: item.get_closest_marker("background") is not None)


class BackgroundQueue:
    """The session's background runs: as many at once as there are cores, the costliest first;
    a run a test waits for starts at once."""

    def __init__(self, runs: dict[str, BackgroundRun], slots: int):
        self.runs = runs
        self.waiting = sorted(runs.values(), key=lambda run: -run.cost)
        self.slots = max(1, slots)
        self.lock = threading.Lock()
        self.stopped = threading.Event()
        self.thread = threading.Thread(target=self._feed, name="background-runs", daemon=True)
        self.thread.start()

    def _feed(self) -> None:
        while not self.stopped.is_set():
            with self.lock:
                running = sum(run.proc.poll() is None for run in self.runs.values()
                              if run.proc is not None)
                while self.waiting and running < self.slots:
                    self.waiting.pop(0).start()
                    running += 1
            # Not returning once all have started: the parent-death signal that ends a run
            # with the session comes when the *thread* that started it ends (prctl(2)), so a
            # run this thread started lives only as long as the thread does.
            self.stopped.wait(0.2)

    def wait(self, name: str, timeout: float) -> subprocess.CompletedProcess:
        run = self.runs[name]
        with self.lock:
            if run in self.waiting:  # a test needs it now: it starts beside the others
                self.waiting.remove(run)
                run.start()
        return run.wait(timeout)

    def stop(self) -> None:
        self.stopped.set()
        with self.lock:
            self.waiting.clear()
            for run in self.runs.values():
                run.stop()


def pytest_collection_finish(session):
    if session.config.option.collectonly:
        return
    runs: dict[str, BackgroundRun] = {}
    folder = None
    for item in session.items:
        for mark in item.iter_markers("background"):
            name, *args = mark.args
            env, cost = mark.kwargs.get("env"), float(mark.kwargs.get("cost", 10.0))
            if name in runs:
                if (tuple(args), env) != runs[name].spec:
                    raise pytest.UsageError(f"{item.nodeid}: background run {name!r} is "
                                            f"another test's with another command; name it "
                                            f"apart")
                continue
            folder = folder or Path(tempfile.mkdtemp(prefix="surfview-background-"))
            runs[name] = BackgroundRun(name, tuple(args), env, cost, folder)
    session.config._background_folder = folder
    if runs:
        session.config._background_queue = BackgroundQueue(runs, os.cpu_count() or 1)


def _stop_background_runs(config) -> None:
    queue = getattr(config, "_background_queue", None)
    if queue is not None:
        queue.stop()
    folder = getattr(config, "_background_folder", None)
    if folder is not None:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture
def background(request):
    """``background(name, timeout=1800)``: the finished background run ``name`` of this test's
    ``background`` marks (see above), a CompletedProcess with ``out``, its folder."""
    def finished(name: str, timeout: float = 1800.0) -> subprocess.CompletedProcess:
        names = [m.args[0] for m in request.node.iter_markers("background")]
        assert name in names, f"{request.node.name} has no background mark for {name!r}"
        return request.config._background_queue.wait(name, timeout)

    return finished


def pytest_sessionfinish(session, exitstatus):
    """Tests write into their tmp_path, never into the repository (recordings/, runs/,
    sweeps-out/ included): a file that appeared during the session fails it. Background runs
    still going (a session cut short) are stopped."""
    _stop_background_runs(session.config)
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


@pytest.fixture
def cli():
    return run_cli


@pytest.fixture(autouse=True)
def _own_relaxed_starts(tmp_path_factory, monkeypatch):
    """Each test its own cache of relaxed starts (surfview.simulation.relaxed_start)."""
    monkeypatch.setenv("SURFVIEW_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))

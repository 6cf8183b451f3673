"""A run killed outright (SIGKILL: what the OOM killer or a power cut does, which no handler
sees) leaves outputs every reader accepts: a summary that says how far it got, a recording that
verifies once repaired, a time series whose last row is whole."""

from __future__ import annotations

import csv
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import REPO, StepsOnly, rrd_verify, run_cli

from surfview.files import process_start
from surfview.record.outputs import KILLED, RUNNING, effective_status

# three moments after the run's first summary appears, drawn anew each time (printed on
# failure), bounded so that the test stays short: early, in the middle, late in a 10-s run that
# is never let end
MOMENTS = [(0.0, 1.0), (2.0, 5.0), (6.0, 9.0)]


@pytest.mark.parametrize("window", MOMENTS, ids=["early", "middle", "late"])
def test_a_run_killed_at_a_random_moment_leaves_outputs_every_reader_accepts(tmp_path, window):
    moment = random.uniform(*window)
    out, rec = tmp_path / "run", tmp_path / "rec"
    command = [sys.executable, "-m", "surfview", "run", "dambreak", "--duration", "10",
               "--set", "run.record_fluid_every=20", "--recordings", str(rec), "--out", str(out),
               "--quiet"]
    proc = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (out / "summary.json").is_file():
            time.sleep(0.05)
        assert (out / "summary.json").is_file(), "the run never started"
        time.sleep(moment)
        assert proc.poll() is None, f"the run ended before the kill at {moment:.2f} s"
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    what = f"killed {moment:.2f} s after it started"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == RUNNING, what
    assert effective_status(summary) == KILLED, what
    progress = summary["progress"]
    assert progress["pid"] == proc.pid and progress["steps"] == summary["steps"], what
    assert summary["parameters"]["run"]["duration"] == 10.0
    # the time series: every row whole, and at least as far as the summary says
    with open(out / "timeseries.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    assert all(len(r) == len(header) for r in body), what
    for cell in body[-1] if body else []:
        if cell:
            float(cell)
    if body:
        assert float(body[-1][0]) >= summary["sim_time"] - 1e-9, what
    # the recording: repaired by replay --repair (or already whole), then rerun verifies it
    files = list(rec.glob("*.rrd"))
    assert len(files) == 1, (what, files)
    assert Path(summary["recording"]) == files[0], what  # the summary names the file there
    repaired = run_cli("replay", "--repair", str(files[0]))
    assert repaired.returncode == 0, (what, repaired.stderr)
    check = rrd_verify(files[0])
    assert check.returncode == 0, (what, check.stdout + check.stderr)


def test_a_running_summary_is_running_while_its_process_lives_and_killed_after(tmp_path):
    import socket

    alive = {"status": RUNNING, "progress": {"pid": os.getpid(), "host": socket.gethostname(),
                                             "written_unix": time.time()}}
    assert effective_status(alive) == RUNNING
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    dead = {"status": RUNNING, "progress": {"pid": gone.pid, "host": socket.gethostname()}}
    assert effective_status(dead) == KILLED
    elsewhere = {"status": RUNNING, "progress": {"pid": 1, "host": "another-host",
                                                 "written_unix": time.time() - 3600}}
    assert effective_status(elsewhere) == KILLED
    assert effective_status({"status": "completed"}) == "completed"
    # a pid the kernel has given to another process since (a restarted container, whose
    # hostname is the same): not the run, whose process started at another moment
    reused = {"status": RUNNING, "progress": {"pid": os.getpid(), "host": socket.gethostname(),
                                              "pid_started": process_start(os.getpid()) + 1}}
    assert effective_status(reused) == KILLED


def test_a_zombie_is_not_a_running_run():
    """A killed worker whose parent died with it stays a zombie until init reaps it (a
    container's init may never do): its summary is still the summary of a killed run."""
    import socket

    child = subprocess.Popen([sys.executable, "-c", "pass"])
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:  # exited, not reaped: a zombie
        with open(f"/proc/{child.pid}/stat") as fh:
            if fh.read().rsplit(")", 1)[1].split()[0] == "Z":
                break
        time.sleep(0.02)
    summary = {"status": RUNNING, "progress": {"pid": child.pid, "host": socket.gethostname()}}
    assert effective_status(summary) == KILLED
    child.wait()


def test_a_long_relaxation_still_writes_its_progress(tmp_path, monkeypatch):
    """The relaxation samples nothing, yet its summary is rewritten as often as the run's, so
    a reader on another host does not take a long relaxation for a killed run."""
    import surfview.record.outputs as outputs
    from surfview.scene.loader import load_scene
    from surfview.simulation.loop import run
    from surfview.simulation.simulation import Simulation

    monkeypatch.setattr(outputs, "PROGRESS_INTERVAL_S", 0.0)  # every step
    config = load_scene("dambreak", ["run.duration=0.0005", "relaxation.duration=0.01"])
    sim = Simulation(config)
    seen = []

    class Reader(StepsOnly):
        def on_step(self, sim):
            seen.append(json.loads((tmp_path / "summary.json").read_text())["progress"]["steps"])

    run(sim, config.run.duration, [outputs.RunDirectory(tmp_path), Reader()])
    assert sim.steps >= 20 and seen == list(range(1, sim.steps + 1))

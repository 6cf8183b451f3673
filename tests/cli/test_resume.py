"""``surfview run --resume DIR`` as a user meets it: a run of surf killed with SIGKILL
part-way goes on from its last checkpoint to the rows of one straight run; SIGTERM writes a
checkpoint where it stops; a checkpoint that cannot be continued from is one line and exit 2,
the run folder untouched."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from helpers import REPO, run_cli

# the viewer's preview of surf (1.7x real time on 2 cores), relaxed briefly
SURF = ["surf", "--preset", "live", "--set", "relaxation.duration=0.033",
        "--set", "run.checkpoint_every=0.11", "--no-record", "--quiet"]
DURATION = "0.66"


def _rows(folder):
    with open(folder / "timeseries.csv", newline="") as fh:
        return list(csv.reader(fh))


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    out = tmp_path_factory.mktemp("straight") / "run"
    done = run_cli("run", *SURF, "--duration", DURATION, "--out", str(out))
    assert done.returncode == 0, done.stderr
    return out


def _checkpoint_time(out) -> float:
    try:
        with np.load(out / "checkpoint.npz") as npz:
            return json.loads(npz["meta.json"])["simulation"]["time"]
    except (OSError, ValueError, KeyError):
        return -1.0


def _start(out):
    return subprocess.Popen([sys.executable, "-m", "surfview", "run", *SURF, "--duration",
                             DURATION, "--out", str(out)], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _stop_once_saved(out, at: float, signum) -> int:
    """Start the run into ``out``, send it ``signum`` once it has saved a checkpoint at ``at``
    s or later, and return its exit code."""
    proc = _start(out)
    try:
        deadline = time.monotonic() + 300
        while _checkpoint_time(out) < at and time.monotonic() < deadline:
            assert proc.poll() is None, f"the run ended before {signum!r}: {proc.stderr.read()}"
            time.sleep(0.02)
        proc.send_signal(signum)
        return proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()


def test_surf_killed_with_sigkill_and_resumed_gives_the_rows_of_one_run(straight, tmp_path):
    out = tmp_path / "run"
    _stop_once_saved(out, 0.2, signal.SIGKILL)
    assert json.loads((out / "summary.json").read_text())["status"] == "running"
    resumed = run_cli("run", "--resume", str(out))
    assert resumed.returncode == 0, resumed.stderr
    rows, expected = _rows(out), _rows(straight)
    assert [r[0] for r in rows] == [r[0] for r in expected]  # every time the same, once
    z = rows[0].index("z")
    assert all(abs(float(a[z]) - float(b[z])) <= 1e-9 for a, b in zip(rows[1:], expected[1:],
                                                                       strict=True))
    assert rows == expected  # (bit for bit on one machine: the step is deterministic)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and len(summary["resumes"]) == 1
    assert summary["resumes"][0]["from_time"] >= 0.2


def test_sigterm_writes_a_checkpoint_the_run_goes_on_from(straight, tmp_path):
    out = tmp_path / "run"
    assert _stop_once_saved(out, 0.1, signal.SIGTERM) == 130
    with np.load(out / "checkpoint.npz") as npz:
        meta = json.loads(npz["meta.json"])
    summary = json.loads((out / "summary.json").read_text())
    assert meta["why"] == "interrupted" and summary["status"] == "interrupted"
    assert meta["simulation"]["steps"] == summary["steps"]  # where it stopped, not before
    resumed = run_cli("run", "--resume", str(out), "--quiet")
    assert resumed.returncode == 0, resumed.stderr
    assert _rows(out) == _rows(straight)


def _folder(path):
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


@pytest.mark.parametrize("case", ["corrupted", "other_scene", "other_setting", "none"])
def test_a_checkpoint_that_cannot_go_on_is_one_line_and_exit_2(straight, tmp_path, case):
    out = tmp_path / "run"
    out.mkdir()
    for name, data in _folder(straight).items():
        (out / name).write_bytes(data)
    extra = []
    if case == "corrupted":
        data = (out / "checkpoint.npz").read_bytes()
        (out / "checkpoint.npz").write_bytes(data[: len(data) // 3])
    elif case == "other_scene":
        extra = ["dambreak"]
    elif case == "other_setting":
        extra = ["--set", "physics.sound_speed=20"]
    else:
        (out / "checkpoint.npz").unlink()
    before = _folder(out)
    done = run_cli("run", "--resume", str(out), *extra)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr
    said = {"corrupted": "not a whole checkpoint", "other_scene": "not 'dambreak'",
            "other_setting": "physics.sound_speed = 15.0", "none": "no checkpoint there"}
    assert said[case] in lines[0]
    assert _folder(out) == before

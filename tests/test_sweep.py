"""Sweeps end to end: the report files, resuming after a kill, failed runs as results, and the
same table from a Dask cluster as from the local pool."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO, run_cli
from surfview.batch.sweep import execute, load_sweep

TINY = """\
scene: surf
set:
  run.duration: {duration}
  relaxation.duration: 0.02
grid:
  controller.sigma: [5, 10]
  controller.z_target: [-0.4, -0.3]
"""


def write(tmp_path: Path, text: str, name: str = "sweep.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def rows(out: Path) -> list[dict]:
    with open(out / "runs.csv") as fh:
        return list(csv.DictReader(fh))


def test_a_tiny_sweep_writes_every_report_file(tmp_path):
    sweep = write(tmp_path, TINY.format(duration=0.05))
    out = run_cli("sweep", str(sweep), "--out", str(tmp_path / "out"), "--no-record")
    assert out.returncode == 0, out.stderr
    for name in ("runs.csv", "table1.md", "fig5.png", "error_vs_runtime.png",
                 "error_vs_runtime.csv"):
        assert (tmp_path / "out" / name).stat().st_size > 0, name
    table = rows(tmp_path / "out")
    assert len(table) == 4 and {r["status"] for r in table} == {"completed"}
    assert {(r["controller.sigma"], r["controller.z_target"]) for r in table} == {
        ("5", "-0.4"), ("5", "-0.3"), ("10", "-0.4"), ("10", "-0.3")}
    md = (tmp_path / "out" / "table1.md").read_text()
    assert "| -0.4 |" in md and "| mean |" in md and "[0.0303]" in md  # beside the paper's
    again = run_cli("report", str(tmp_path / "out"))
    assert again.returncode == 0 and "table1.md" in again.stdout


def test_a_killed_sweep_resumes_without_redoing_finished_runs(tmp_path):
    sweep = write(tmp_path, TINY.format(duration=0.6))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "surfview", "sweep", str(sweep), "--out", str(out),
           "--no-record"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and not list(out.glob("runs/*/summary.json")):
            time.sleep(0.1)
        first = list(out.glob("runs/*/summary.json"))
        assert len(first) == 1, "the first run never finished"
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers, mid-run
        proc.wait(30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    kept = first[0].read_text()
    assert len(list(out.glob("runs/*/summary.json"))) == 1
    done = run_cli("sweep", str(sweep), "--out", str(out), "--no-record")
    assert done.returncode == 0, done.stderr
    assert "1 finished earlier" in done.stderr
    assert first[0].read_text() == kept  # not redone
    table = rows(out)
    assert len(table) == 4 and all(r["status"] == "completed" for r in table)


def test_a_diverged_run_is_a_result_with_its_status(tmp_path):
    sweep = write(tmp_path, """\
scene: dambreak
set: {run.duration: 0.05, time.allow_unstable: true}
runs:
  - {time.dt: 0.0005}
  - {time.dt: 0.002}
""")
    out = run_cli("sweep", str(sweep), "--out", str(tmp_path / "out"), "--no-record")
    assert out.returncode == 0, out.stderr
    assert [r["status"] for r in rows(tmp_path / "out")] == ["completed", "diverged"]


def test_a_grid_naming_a_key_that_does_not_exist_is_refused(tmp_path):
    sweep = write(tmp_path, "scene: surf\ngrid:\n  controller.sigmaa: [1, 2]\n")
    out = run_cli("sweep", str(sweep), "--out", str(tmp_path / "out"))
    assert out.returncode == 2
    assert "controller.sigmaa" in out.stderr and "sigma" in out.stderr
    assert not (tmp_path / "out").exists()


def test_dask_cluster_gives_the_same_table_as_the_local_pool(tmp_path):
    from dask.distributed import LocalCluster

    sweep = load_sweep(write(tmp_path, TINY.format(duration=0.03)))
    local = execute(sweep, tmp_path / "local", record=False)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        remote = execute(sweep, tmp_path / "dask", scheduler=cluster.scheduler_address,
                         record=False)
    errors = lambda runs: [r["scene_figures"]["mean_abs_error"] for r in runs]  # noqa: E731
    assert [r["status"] for r in remote] == [r["status"] for r in local]
    assert errors(remote) == pytest.approx(errors(local), rel=1e-9, abs=1e-12)
    assert json.loads((tmp_path / "dask" / "sweep.json").read_text())["points"] == sweep.points


def test_an_interrupted_run_is_not_counted_as_finished(tmp_path):
    from surfview.batch.sweep import finished, run_id

    point = {"controller.sigma": 5}
    folder = tmp_path / "runs" / run_id(point)
    folder.mkdir(parents=True)
    (folder / "summary.json").write_text(json.dumps({"status": "interrupted"}))
    assert finished(tmp_path, point) is None
    (folder / "summary.json").write_text(json.dumps({"status": "diverged"}))
    assert finished(tmp_path, point)["status"] == "diverged"

"""Sweeps end to end: the report files, resuming after a kill, failed runs as results, and the
same table from a Dask cluster as from the local pool."""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from html.parser import HTMLParser
from pathlib import Path

import pytest
from helpers import REPO, run_cli

from surfview.simulation.watchdog import RunStatus
from surfview.sweeps.sweep import execute, load_sweep

# surf at the live preview's resolution: the sweeps' machinery (resuming, reports, workers,
# failures) is what these tests check, in runs of seconds
TINY = """\
scene: surf
set:
  physics.h: 0.04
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
    assert "index.html" in again.stdout
    assert_index_page(tmp_path / "out", table)


class _Page(HTMLParser):
    """The tags of a page, its open/close balance, its images and table cells."""

    VOID = {"meta", "img", "br", "hr", "link", "input"}

    def __init__(self):
        super().__init__()
        self.open: list[str] = []
        self.unbalanced: list[str] = []
        self.images: list[str] = []
        self.cells: list[str] = []
        self.style = ""
        self._in = None

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs)["src"])
        if tag not in self.VOID:
            self.open.append(tag)
        self._in = tag

    def handle_endtag(self, tag):
        if not self.open or self.open.pop() != tag:
            self.unbalanced.append(tag)
        self._in = None

    def handle_data(self, data):
        if self._in in ("td", "th", "strong", "code"):
            self.cells.append(data.strip())
        elif self._in == "style":
            self.style += data


def assert_index_page(out: Path, table: list[dict]) -> None:
    """index.html: well formed, styled by static/report.css (inlined), every figure of the
    folder shown by its file name and present, table1.md's and runs.csv's values in cells."""
    page = _Page()
    page.feed((out / "index.html").read_text(encoding="utf-8"))
    assert not page.open and not page.unbalanced
    css = (REPO / "static" / "report.css").read_text(encoding="utf-8")
    assert css.strip() and css.strip() in page.style
    pictures = sorted(p.name for p in out.glob("*.png"))
    assert pictures and sorted(page.images) == pictures
    assert all((out / name).is_file() for name in page.images)
    assert "-0.4" in page.cells and "mean" in page.cells and "[0.0303]" in " ".join(page.cells)
    assert {r["status"] for r in table} <= set(page.cells)


def test_a_killed_sweep_resumes_without_redoing_finished_runs(tmp_path):
    """SIGKILL to the sweep and its workers mid-run: run again (on a Dask cluster), the sweep
    keeps the finished run and goes on with the one killed from its last checkpoint, not from
    t = 0."""
    sweep = write(tmp_path, TINY.format(duration=0.6).replace(
        "  relaxation.duration: 0.02\n",
        "  relaxation.duration: 0.02\n  run.checkpoint_every: 0.1\n"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "surfview", "sweep", str(sweep), "--out", str(out),
           "--no-record"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        # kill once the first run has ended and the next one has saved itself past its
        # release, so that there is a run in flight to be killed and gone on with
        while time.monotonic() < deadline and not (
                ended(out) and any(saved_time(p) > 0 for p in out.glob("runs/*/checkpoint.npz")
                                   if p.parent / "summary.json" not in ended(out))):
            time.sleep(0.05)
        first = ended(out)
        assert len(first) == 1, "the first run never finished"
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers, mid-run
        proc.wait(30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    kept = first[0].read_text()
    assert len(ended(out)) == 1
    # the run in flight left a summary that says "running"; with its process gone, the report
    # counts it as killed
    report = run_cli("report", str(out))
    assert report.returncode == 0, report.stderr
    assert "1 completed" in report.stdout and "1 killed" in report.stdout, report.stdout
    # resumed on a Dask cluster (the SIGTERM test below resumes on the local pool)
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        done = run_cli("sweep", str(sweep), "--out", str(out), "--no-record",
                       "--scheduler", cluster.scheduler_address)
    assert done.returncode == 0, done.stderr
    assert "1 finished earlier" in done.stderr
    assert first[0].read_text() == kept  # not redone
    table = rows(out)
    assert len(table) == 4 and all(r["status"] == "completed" for r in table)
    resumed = [s for s in map(json.loads, (p.read_text() for p in out.glob("runs/*/summary.json")))
               if s["resumes"]]
    assert len(resumed) == 1 and resumed[0]["resumes"][0]["from_time"] > 0


def child_processes(pid: int) -> list[int]:
    """The processes ``pid`` started that run now (Linux: /proc/PID/task/*/children)."""
    found = []
    for children in Path(f"/proc/{pid}/task").glob("*/children"):
        found += [int(c) for c in children.read_text().split()]
    return found


def test_sigterm_ends_a_sweep_and_its_workers_and_a_resume_redoes_only_the_run_cut_short(
        tmp_path):
    """SIGTERM to the sweep's process alone, as timeout, Slurm or Docker send it, with two
    workers, one running the last run and one idle: the run in flight ends as interrupted with
    its summary, the idle worker leaves without a word, both end with the sweep, which exits
    130; run again, the sweep keeps the finished runs and redoes the other."""
    from surfview.files import process_alive

    sweep = write(tmp_path, TINY.format(duration=1.0).replace("[5, 10]", "[5, 10, 20]")
                  .replace("[-0.4, -0.3]", "[-0.4]"))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "surfview", "sweep", str(sweep), "--out",
                             str(out), "--no-record", "--workers", "2"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and not (
                len(ended(out)) == 2 and len(list(out.glob("runs/*/summary.json"))) == 3):
            time.sleep(0.02)
        first = ended(out)
        assert len(first) == 2, "the first two runs never finished"
        workers = [pid for pid in child_processes(proc.pid)
                   if "multiprocessing.spawn" in Path(f"/proc/{pid}/cmdline").read_text()]
        assert len(workers) == 2
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    assert "interrupted: finished runs are kept" in stderr and "Traceback" not in stderr, stderr
    assert not any(process_alive(pid) for pid in workers)
    summaries = [json.loads(p.read_text()) for p in out.glob("runs/*/summary.json")]
    assert sorted(s["status"] for s in summaries) == ["completed", "completed", "interrupted"]
    cut = [s for s in summaries if s["status"] == "interrupted"][0]
    assert cut["reason"] == "interrupted (SIGTERM)" and cut["sim_time"] < 1.0
    kept = [path.read_text() for path in first]
    done = run_cli("sweep", str(sweep), "--out", str(out), "--no-record")
    assert done.returncode == 0, done.stderr
    assert "2 finished earlier" in done.stderr
    assert [path.read_text() for path in first] == kept
    assert [r["status"] for r in rows(out)] == ["completed"] * 3
    again = [json.loads(p.read_text()) for p in out.glob("runs/*/summary.json")]
    went_on = [s["resumes"] for s in again if s["resumes"]]  # from where SIGTERM stopped it
    assert [[r["from_time"] for r in resumes] for resumes in went_on] == [[cut["sim_time"]]]


def saved_time(path: Path) -> float:
    """The simulated time of a checkpoint (-1 while it is not whole)."""
    from surfview.simulation.checkpoint import CheckpointError, read

    try:
        return read(path).time
    except CheckpointError:
        return -1.0


def ended(out: Path) -> list[Path]:
    """The summaries of the runs that ended (a run's summary says "running" until it ends)."""
    found = []
    for path in out.glob("runs/*/summary.json"):
        try:
            if json.loads(path.read_text())["status"] != "running":
                found.append(path)
        except (json.JSONDecodeError, FileNotFoundError):
            pass
    return found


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


RUN_AGAIN = {"interrupted", "output_failed", "running"}  # cut short: a resumed sweep redoes them


@pytest.mark.parametrize("status", [*(str(s) for s in RunStatus), "running"])
def test_a_resumed_sweep_keeps_every_finished_status_and_redoes_the_runs_cut_short(tmp_path,
                                                                                   status):
    """Every status a run can end with, as summary.json says it: a result is kept (a run that
    diverged or lost its board is a result, an error would fail again alike), while a run that
    was interrupted (Ctrl-C), could not write its outputs (a full disk) or was killed outright
    mid-run (``running``, its process gone) is run again."""
    from surfview.sweeps.sweep import finished, run_id

    point = {"controller.sigma": 5}
    folder = tmp_path / "runs" / run_id(point)
    folder.mkdir(parents=True)
    summary = {"status": status, "reason": "as written"}
    if status == "running":  # a process that has exited: the run was killed
        gone = subprocess.Popen([sys.executable, "-c", "pass"])
        gone.wait()
        summary["progress"] = {"pid": gone.pid, "host": socket.gethostname()}
    (folder / "summary.json").write_text(json.dumps(summary))
    if status in RUN_AGAIN:
        assert finished(tmp_path, point) is None
    else:
        assert finished(tmp_path, point) == summary


def test_an_interrupted_run_is_not_counted_as_finished(tmp_path):
    from surfview.sweeps.sweep import finished, run_id

    point = {"controller.sigma": 5}
    folder = tmp_path / "runs" / run_id(point)
    folder.mkdir(parents=True)
    (folder / "summary.json").write_text(json.dumps({"status": "interrupted"}))
    assert finished(tmp_path, point) is None
    (folder / "summary.json").write_text(json.dumps({"status": "running"}))
    assert finished(tmp_path, point) is None  # killed mid-run: run again
    (folder / "summary.json").write_text(json.dumps({"status": "diverged"}))
    assert finished(tmp_path, point)["status"] == "diverged"


def summaries(out: Path) -> dict[tuple, dict]:
    found = {}
    for path in (out / "runs").glob("*/summary.json"):
        s = json.loads(path.read_text())
        c = s["parameters"]["controller"]
        found[(c["sigma"], c["z_target"])] = s
    return found


def test_comparison_against_a_baseline_sweep_run_by_two_workers(tmp_path):
    """comparison.md sets each controller setting over the targets beside the paper's best
    sigma and, with `baseline:`, the best setting of another sweep; two worker processes give
    the runs the one-worker sweep gave (the pair loops' order does not depend on threads)."""
    first = tmp_path / "first"
    made = run_cli("sweep", str(write(tmp_path, TINY.format(duration=0.05))), "--out", str(first),
                   "--no-record")
    assert made.returncode == 0, made.stderr
    comparison = (first / "comparison.md").read_text()
    assert "| paper, best sigma = 10 | 0.0417 |" in comparison
    assert comparison.count("**best**") == 1
    second = tmp_path / "second"
    spec = (f"scene: surf\nname: second\nbaseline: {first}\n"
            "set: {physics.h: 0.04, run.duration: 0.05, relaxation.duration: 0.02}\n"
            "grid:\n  controller.sigma: [10, 20]\n  controller.z_target: [-0.4, -0.3]\n")
    ran = run_cli("sweep", str(write(tmp_path, spec, "second.yaml")), "--out", str(second),
                  "--workers", "2", "--no-record")
    assert ran.returncode == 0, ran.stderr
    compared = (second / "comparison.md").read_text()
    assert "| best of first: sigma=" in compared, compared
    a, b = summaries(first), summaries(second)
    for point in ((10.0, -0.4), (10.0, -0.3)):
        assert (b[point]["scene_figures"]["mean_abs_error"]
                == pytest.approx(a[point]["scene_figures"]["mean_abs_error"], rel=1e-9))
    # the same comparison from `surfview report --baseline`
    os.remove(second / "comparison.md")
    again = run_cli("report", str(second), "--baseline", str(first))
    assert again.returncode == 0, again.stderr
    assert (second / "comparison.md").read_text() == compared


def test_a_sound_speed_by_time_step_sweep_draws_the_stability_map(tmp_path):
    spec = ("scene: dambreak\nset: {run.duration: 0.02, time.allow_unstable: true}\n"
            "grid:\n  physics.sound_speed: [20, 80]\n  time.dt: [0.0005, 0.002]\n")
    out = tmp_path / "map"
    ran = run_cli("sweep", str(write(tmp_path, spec)), "--out", str(out), "--no-record")
    assert ran.returncode == 0, ran.stderr
    assert (out / "stability_map.png").stat().st_size > 0
    with open(out / "stability_map.csv") as fh:
        table = {(float(r["c"]), float(r["dt"])): r for r in csv.DictReader(fh)}
    assert set(table) == {(20.0, 0.0005), (20.0, 0.002), (80.0, 0.0005), (80.0, 0.002)}
    assert table[(20.0, 0.0005)]["status"] == "completed"
    # c = 80 m/s at dt = 2 ms is a Courant number of 8: it fails within a few steps
    assert table[(80.0, 0.002)]["status"] == "diverged"
    assert float(table[(80.0, 0.002)]["courant_number"]) > 5
    assert float(table[(20.0, 0.0005)]["predicted_limit_s"]) == pytest.approx(
        0.6 * 0.02 / (20 + float(table[(20.0, 0.0005)]["u_max"])))


def test_a_lost_board_is_also_averaged_over_the_whole_run_as_the_paper_does(tmp_path):
    """A run stopped at 4 s of 10 with mean |Z - Z~| 0.1 and the board 0.5 m from Z~ at the stop
    counts (0.1 * 4 + 0.5 * 6) / 10 = 0.34 over the run, shown in braces beside its own 0.1 in
    table1.md, with a mean row of such figures; a completed run keeps its own figure."""
    from surfview.sweeps.report import error_over_duration, write_table1

    def summary(status, stopped, error, z_end):
        return {"status": status, "sim_time": stopped, "parameters": {"run": {"duration": 10.0}},
                "scene_figures": {"mean_abs_error": error, "z_end": z_end, "z_target": -0.4}}

    lost = summary("body_left_domain", 4.0, 0.1, 0.1)
    held = summary("completed", 10.0, 0.02, -0.41)
    assert error_over_duration(lost) == pytest.approx(0.34)
    assert error_over_duration(held) == 0.02
    runs = [{"point": {"controller.sigma": 5, "controller.z_target": -0.4}, "summary": lost},
            {"point": {"controller.sigma": 5, "controller.z_target": -0.3}, "summary": held},
            {"point": {"controller.sigma": 10, "controller.z_target": -0.4}, "summary": held},
            {"point": {"controller.sigma": 10, "controller.z_target": -0.3}, "summary": held}]
    write_table1(tmp_path, runs)
    md = (tmp_path / "table1.md").read_text()
    assert "0.1 (body_left_domain) {0.34}" in md
    assert "| mean {over 10 s} | {0.18}" in md  # (0.34 + 0.02) / 2
    assert "Best sigma among those whose runs all completed: 10" in md


def test_a_sweep_whose_outputs_cannot_be_written_stops_with_one_line(tmp_path):
    """The first run's time series outgrows a file-size limit mid-run, as on a full disk: the
    sweep stops there instead of failing every run after it, says so in one line, exit 2, and
    a second call resumes with that run."""
    from helpers import limit_file_size, warm_numba_cache

    sweep = write(tmp_path, TINY.format(duration=0.5))
    out = tmp_path / "out"
    warm_numba_cache([sys.executable, "-m", "surfview", "run", "surf", "--duration", "0.05",
                      "--set", "relaxation.duration=0.02", "--set", "physics.h=0.04",
                      "--no-record", "--quiet",
                      "--out", str(tmp_path / "warm")])
    command = [sys.executable, "-m", "surfview", "sweep", str(sweep), "--out", str(out),
               "--no-record", "--workers", "1", "--set", "observe.sample_interval=0.001"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, cwd=REPO,
                            preexec_fn=limit_file_size(8000))
    assert result.returncode == 2, result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and "the sweep stopped" in errors[0], result.stderr
    assert "timeseries.csv" in errors[0] and "Traceback" not in result.stderr
    assert len(list((out / "runs").iterdir())) == 1  # the other three never started
    failed = [json.loads(p.read_text()) for p in (out / "runs").glob("*/summary.json")]
    assert "output_failed" in {s["status"] for s in failed}
    sweep_obj = load_sweep(sweep, ["observe.sample_interval=0.001", "run.record=false"])
    from surfview.sweeps.sweep import finished

    assert all(finished(out, p) is None or finished(out, p)["status"] != "output_failed"
               for p in sweep_obj.points)  # an output_failed run is run again on resume


def test_a_run_another_process_is_running_is_left_alone_and_a_torn_summary_is_redone(tmp_path):
    """Two sweeps into one folder: the second must not delete the folder of a run the first
    is writing. A summary.json left empty (a power cut before the disk flushed it) is a run to
    do again, not a crash of the report."""
    import socket

    from surfview.files import process_start
    from surfview.record.outputs import RUNNING
    from surfview.sweeps.sweep import run_id

    sweep = write(tmp_path, TINY.format(duration=0.05))
    out = tmp_path / "out"
    assert run_cli("sweep", str(sweep), "--out", str(out), "--no-record").returncode == 0
    points = load_sweep(sweep, ["run.record=false"]).points
    torn = out / "runs" / run_id(points[0]) / "summary.json"
    torn.write_text("")
    report = run_cli("report", str(out))
    assert report.returncode == 0, report.stderr
    assert "runs: 1 not run, 3 completed" in report.stdout
    live = out / "runs" / run_id(points[1]) / "summary.json"
    live.write_text(json.dumps({"status": RUNNING, "progress": {
        "pid": os.getpid(), "pid_started": process_start(os.getpid()),
        "host": socket.gethostname(), "written_unix": time.time()}}))
    again = run_cli("sweep", str(sweep), "--out", str(out), "--no-record")
    assert again.returncode == 2
    assert again.stderr.strip().splitlines() == [
        f"error: {out}/runs/{run_id(points[1])} is being run now by process {os.getpid()} "
        f"(another sweep into {out}?); let it finish or stop it first"]
    assert json.loads(live.read_text())["status"] == RUNNING and torn.read_text() == ""

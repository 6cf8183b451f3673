"""The command line as a user meets it: a subprocess, its exit code, its words, its files."""

import csv
import json

import pytest
import yaml


def test_scenes_lists_each_bundled_scene_on_one_line(cli):
    proc = cli("scenes")
    assert proc.returncode == 0
    names = [line.split()[0] for line in proc.stdout.splitlines()]
    assert {"dambreak", "still-tank"} <= set(names)


def test_config_prints_every_key_resolved(cli):
    proc = cli("config", "dambreak", "--set", "run.duration=0.25")
    assert proc.returncode == 0, proc.stderr
    data = yaml.safe_load(proc.stdout)
    assert data["run"]["duration"] == 0.25
    assert data["physics"]["h"] == 0.02 and data["time"]["dt"] == 0.0005
    assert set(data) == {"scene", "physics", "time", "run", "watchdog", "domain", "fluid",
                         "walls", "observe"}


def test_config_describe(cli):
    proc = cli("config", "still-tank", "--describe")
    assert proc.returncode == 0
    assert "# [s]" in proc.stdout and "simulated time" in proc.stdout


def test_check_runnable_and_not(cli):
    ok = cli("check", "dambreak")
    assert ok.returncode == 0, ok.stderr
    assert "2000 fluid" in ok.stdout and "courant" in ok.stdout and "binding" in ok.stdout
    bad = cli("check", "dambreak", "--set", "time.dt=0.002")
    assert bad.returncode == 2
    assert "time.dt = 0.002" in bad.stderr and "use time.dt=" in bad.stderr
    assert "scaled" not in ok.stdout
    coarse = cli("check", "dambreak", "--set", "physics.h=0.04")
    assert coarse.returncode == 0, coarse.stderr
    lines = coarse.stdout.splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("stepping fixed"))
    assert lines[at].startswith("stepping fixed: dt = 0.001 s")
    assert lines[at + 1].strip() == ("time.dt = 0.001 s: the scene's 0.0005 s at its h = 0.02 m, "
                                     "scaled to physics.h = 0.04 m (the same Courant number); "
                                     "--set time.dt=S sets a step of your own")


def test_run_writes_summary_and_timeseries(cli, tmp_path):
    out = tmp_path / "run"
    proc = cli("run", "dambreak", "--duration", "0.02", "--out", str(out), "--no-record")
    assert proc.returncode == 0, proc.stderr
    assert "completed" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    for key in ("scene", "status", "steps", "sim_time", "wall_time_s", "particles",
                "particle_steps_per_s", "parameters", "scene_figures"):
        assert key in summary
    assert summary["status"] == "completed" and summary["steps"] == 40
    assert summary["sim_time"] == 0.02
    assert summary["scene_figures"]["column_width"] == 0.2
    assert summary["parameters"]["run"]["record"] is False
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {"t", "front_x", "column_height"} <= set(rows[0])
    assert float(rows[0]["front_x"]) == 0.2  # the column at rest reads its width
    assert float(rows[-1]["t"]) == 0.02


def test_diverging_run_exits_3_and_keeps_outputs(cli, tmp_path):
    out = tmp_path / "boom"
    proc = cli("run", "dambreak", "--set", "time.dt=0.004", "--allow-unstable",
               "--duration", "0.5", "--out", str(out), "--quiet", "--no-record")
    assert proc.returncode == 3, proc.stdout + proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "diverged"
    assert summary["failed_at"]["step"] < 125
    assert (out / "timeseries.csv").read_text().count("\n") >= 2


def test_bad_input_is_one_line_without_traceback(cli, tmp_path):
    broken = tmp_path / "broken.yaml"
    broken.write_text("scene: {name: x\n")
    for args in (["run", str(broken)], ["check", "dambreak", "--set", "physics.gama=7"],
                 ["config", "nosuchscene"], ["run", "dambreak", "--set", "run.duration=-1"]):
        proc = cli(*args)
        assert proc.returncode == 2, args
        assert "Traceback" not in proc.stderr
        assert proc.stderr.startswith("error: ") and proc.stderr.count("\n") == 1, proc.stderr


@pytest.mark.parametrize("signal_name", ["SIGINT", "SIGTERM"])
def test_ctrl_c_and_sigterm_end_the_run_as_interrupted_with_outputs_kept(tmp_path, signal_name):
    """Ctrl-C, and SIGTERM as timeout, systemd, Slurm and Docker send it, to the process alone:
    the run ends as interrupted with exit 130, its closing line printed, summary.json whole
    with the scene's figures, the time series up to the last step and the recording closed."""
    import signal
    import subprocess
    import sys
    import time

    from helpers import REPO, restore_sigint, rrd_verify

    out, recordings = tmp_path / "stopped", tmp_path / "recordings"
    proc = subprocess.Popen([sys.executable, "-m", "surfview", "run", "dambreak", "--duration",
                             "60", "--out", str(out), "--quiet", "--recordings", str(recordings)],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=restore_sigint)
    try:
        series = out / "timeseries.csv"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and (not series.exists()
                                               or series.read_text().count("\n") < 5):
            time.sleep(0.2)
        proc.send_signal(getattr(signal, signal_name))
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:  # never leave a run behind, whatever failed
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["reason"] == ("interrupted (SIGTERM)" if signal_name == "SIGTERM"
                                 else "interrupted (Ctrl-C)")
    assert 0 < summary["sim_time"] < 60
    assert summary["scene_figures"]["column_width"] == 0.2
    assert stdout.startswith(f"interrupted: {summary['steps']} steps, t = ")
    rows = series.read_text().strip().splitlines()
    assert float(rows[-1].split(",")[0]) == pytest.approx(summary["sim_time"])
    (recording,) = recordings.glob("*.rrd")
    assert rrd_verify(recording).returncode == 0


def test_a_run_whose_terminal_went_away_still_completes(tmp_path):
    """stderr closed under the run (an ssh session gone, `2>&1 | head -1`): the progress bar
    cannot be drawn, and that is no reason to end the run or to blame its output folder."""
    import os
    import subprocess
    import sys

    from helpers import REPO

    read_end, write_end = os.pipe()
    os.close(read_end)  # every write to stderr now fails with EPIPE
    try:
        proc = subprocess.run([sys.executable, "-m", "surfview", "run", "dambreak", "--duration",
                               "0.02", "--no-record", "--out", str(tmp_path / "run")], cwd=REPO,
                              stdout=subprocess.PIPE, stderr=write_end, text=True, timeout=300)
    finally:
        os.close(write_end)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "completed", summary.get("reason")
    assert proc.returncode == 0


def test_the_progress_bar_runs_from_the_relaxation_to_the_run_s_end():
    """The bar's total is the run's end, ``run.duration`` past the release at t = 0, also when a
    relaxation starts the run at t < 0 (a 10-s surf run from t = -1 s ends at 10 s, not 9),
    and it is full there; half-way through the 11 s it is half full."""
    import io
    from types import SimpleNamespace

    from surfview.simulation.progress import ProgressBar

    for start, middle in ((-1.0, 4.5), (0.0, 5.0)):
        bar = ProgressBar(10.0, stream=io.StringIO())  # not a terminal: a line each draw
        sim = SimpleNamespace(time=start, steps=0)
        bar.on_start(sim)
        sim.time, sim.steps = middle, 1000
        bar._draw(sim, bar.wall0 + 1.0)
        sim.time, sim.steps = 10.0, 2000
        bar.on_end(sim, None)
        half, end = bar.stream.getvalue().splitlines()
        assert half.startswith("[" + "#" * 12 + "-" * 12 + "] t =   " + f"{middle:.3f} / 10.000 s")
        assert end.startswith("[" + "#" * 24 + "] t =  10.000 / 10.000 s"), end


def test_preset_live_resolves_the_same_for_config_and_run_and_set_wins_over_it(cli, tmp_path):
    """`--preset live` is the preset's overrides before --set: `surfview config` prints what
    `surfview run` steps (its summary's parameters), and a --set of the same key wins."""
    from surfview.scene.loader import load_scene
    from surfview.scene.presets import PRESETS, with_preset

    live = load_scene("surf", with_preset("live", []))
    assert PRESETS["live"].overrides and live.physics.h != load_scene("surf").physics.h
    proc = cli("config", "surf", "--preset", "live")
    assert proc.returncode == 0, proc.stderr
    printed = yaml.safe_load(proc.stdout)
    assert printed["physics"]["h"] == live.physics.h
    assert printed["time"]["dt"] == pytest.approx(live.time.dt)
    out = tmp_path / "run"
    ran = cli("run", "surf", "--preset", "live", "--duration", "0.002", "--set",
              "relaxation.duration=0.002", "--out", str(out), "--no-record", "--quiet")
    assert ran.returncode == 0, ran.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["parameters"]["physics"] == printed["physics"]
    assert summary["parameters"]["time"] == {**printed["time"]}
    mine = cli("config", "surf", "--preset", "live", "--set", "physics.h=0.035")
    assert yaml.safe_load(mine.stdout)["physics"]["h"] == 0.035
    wrong = cli("run", "surf", "--preset", "fast")
    assert wrong.returncode == 2 and "--preset" in wrong.stderr and "live" in wrong.stderr

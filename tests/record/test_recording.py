"""Recordings read back with rerun's own reader, and checked by ``rerun rrd verify``."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from helpers import REPO, StepsOnly, restore_sigint, rrd_verify, run_cli
from rerun.chunk import RrdReader

from surfview.record.recorder import RerunRecorder
from surfview.scene.loader import load_scene
from surfview.simulation.loop import run
from surfview.simulation.simulation import Simulation

SHORT_SURF = ["--duration", "0.1", "--set", "relaxation.duration=0.05",
              "--set", "run.record_fluid_every=20"]


def read_entities(path: Path) -> dict[str, list[dict]]:
    """Every row of every chunk, by entity path, sorted by step (static rows first)."""
    rows = defaultdict(list)
    for chunk in RrdReader(path).stream().to_chunks():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n not in ("rerun.controls.RowId", "log_time")]
        columns = {n: batch.column(n).to_pylist() for n in names if n != "sim_time"}
        for i in range(chunk.num_rows):
            rows[chunk.entity_path].append({n: columns[n][i] for n in columns})
    for entity in rows:
        rows[entity].sort(key=lambda r: r.get("step") if r.get("step") is not None else -1)
    return dict(rows)


def one_recording(folder: Path) -> Path:
    files = list(folder.glob("*.rrd"))
    assert len(files) == 1, files
    return files[0]


@pytest.fixture(scope="module")
def surf_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("surf")
    out = run_cli("run", "surf", *SHORT_SURF, "--set", "controller.sigma=12",
                  "--recordings", str(tmp / "rec"), "--out", str(tmp / "run"))
    assert out.returncode == 0, out.stderr
    return tmp, one_recording(tmp / "rec")


def test_recording_is_named_by_scene_time_and_id_and_verifies(surf_run):
    tmp, path = surf_run
    assert path.name.startswith("surf-") and len(path.stem.split("-")) == 3
    summary = json.loads((tmp / "run" / "summary.json").read_text())
    assert summary["recording"] == str(path)
    check = rrd_verify(path)
    assert check.returncode == 0, check.stdout + check.stderr


def test_surf_recording_holds_the_scene_entities_and_no_others(surf_run):
    _, path = surf_run
    entities = set(read_entities(path)) - {"/__properties"}
    observables = {f"/metrics/observables/{k}" for k in
                   ("kinetic_energy", "max_speed", "min_density", "max_density", "particles",
                    "fluid_particles", "y", "v")}
    expected = {"/world/boundary", "/world/fluid", "/world/board", "/world/board/shape",
                "/world/contacts", "/metrics/position/Z", "/metrics/position/Z_target",
                "/metrics/error/abs_error", "/metrics/error/integral",
                "/metrics/inclination/theta",
                "/metrics/inclination/theta_observed", "/metrics/weight_ratio/T",
                "/metrics/gains/sigma", "/metrics/gains/mu", "/metrics/speed/real_time_factor",
                "/params", "/status", *observables}
    assert entities == expected
    assert len(RrdReader(path).blueprints()) == 1  # the default layout travels with the file


def test_fluid_frames_follow_the_cadence(surf_run):
    tmp, path = surf_run
    summary = json.loads((tmp / "run" / "summary.json").read_text())
    steps = summary["steps"]
    fluid = read_entities(path)["/world/fluid"]
    # the first state, every 20th step, and the state where the run ended
    assert len(fluid) == 1 + steps // 20 + 1
    assert [r["step"] for r in fluid[1:-1]] == list(range(20, steps + 1, 20))
    n_fluid = summary["particles_at_end"]["fluid"]
    assert len(fluid[-1]["Points3D:positions"]) == n_fluid


def test_last_board_pose_and_metrics_equal_the_run_outputs(surf_run):
    tmp, path = surf_run
    rows = list(csv.DictReader(open(tmp / "run" / "timeseries.csv")))
    summary = json.loads((tmp / "run" / "summary.json").read_text())
    rec = read_entities(path)
    z = [r["Scalars:scalars"][0] for r in rec["/metrics/position/Z"]]
    assert np.allclose(z, [float(r["z"]) for r in rows], rtol=0, atol=1e-8)
    err = [r["Scalars:scalars"][0] for r in rec["/metrics/error/abs_error"]]
    assert np.allclose(err, [float(r["abs_error"]) for r in rows], rtol=0, atol=1e-8)
    pose = np.ravel(rec["/world/board"][-1]["Transform3D:translation"])
    assert pose[2] == pytest.approx(summary["scene_figures"]["z_end"], abs=1e-6)
    assert pose[2] == pytest.approx(float(rows[-1]["z"]), abs=1e-6)
    assert pose[1] == pytest.approx(float(rows[-1]["y"]), abs=1e-6)
    sigma = {r["Scalars:scalars"][0] for r in rec["/metrics/gains/sigma"]}
    assert sigma == {12.0}
    status = rec["/status"][-1]["TextLog:text"][0]
    assert status.startswith("completed")
    params = [r["TextLog:text"][0] for r in rec["/params"]]
    assert "controller.sigma = 12.0 (command line)" in params
    assert f"controller.mu = {load_scene('surf').controller.mu!r} (scene file)" in params


def test_a_change_during_the_run_appears_in_params_at_its_step(tmp_path):
    config = load_scene("surf", ["run.duration=0.05", "relaxation.duration=0.02"])
    sim = Simulation(config)

    class ChangeAt:
        def between_steps(self, sim):
            if sim.steps == 123:
                sim.set_parameter("controller.sigma", 20.0, "slider")
            return True

    path = tmp_path / "change.rrd"
    run(sim, config.run.duration, [RerunRecorder(path)], control=ChangeAt())
    params = read_entities(path)["/params"]
    changed = [r for r in params if r["TextLog:text"][0] == "controller.sigma = 20.0 (slider)"]
    assert [r["step"] for r in changed] == [123]
    assert sim.parameter("controller.sigma") == 20.0
    assert sim.config.controller.sigma == config.controller.sigma == 10.0  # as loaded


def test_a_scene_without_board_records_no_board_or_controller(tmp_path):
    out = run_cli("run", "dambreak", "--duration", "0.02", "--recordings", str(tmp_path),
                  "--out", str(tmp_path / "run"))
    assert out.returncode == 0, out.stderr
    entities = set(read_entities(one_recording(tmp_path)))
    assert not {e for e in entities if e.startswith("/world/board") or "contacts" in e}
    assert not {e for e in entities if e.split("/")[2:3] in (["position"], ["gains"])}
    assert "/metrics/observables/front_x" in entities


def test_the_probes_are_recorded_under_their_names_as_in_timeseries_csv(tmp_path):
    out = run_cli("run", "still-tank", "--duration", "0.05", "--recordings", str(tmp_path),
                  "--out", str(tmp_path / "run"))
    assert out.returncode == 0, out.stderr
    path = one_recording(tmp_path)
    entities = read_entities(path)
    for name in ("p_probe0", "p_probe3", "p_floor", "p_wall"):
        assert f"/metrics/pressure/{name}" in entities
    assert "/metrics/height/surface" in entities
    with open(tmp_path / "run" / "timeseries.csv") as fh:
        last = list(csv.DictReader(fh))[-1]
    (row,) = [r for r in entities["/metrics/pressure/p_floor"]][-1:]
    assert float(row["Scalars:scalars"][0]) == pytest.approx(float(last["p_floor"]), rel=1e-6)
    assert rrd_verify(path).returncode == 0


def test_a_diverged_run_leaves_a_valid_recording(tmp_path):
    out = run_cli("run", "dambreak", "--duration", "0.5", "--set", "time.dt=0.002",
                  "--allow-unstable", "--recordings", str(tmp_path), "--out",
                  str(tmp_path / "run"))
    assert out.returncode == 3, out.stderr
    path = one_recording(tmp_path)
    check = rrd_verify(path)
    assert check.returncode == 0, check.stdout + check.stderr
    assert read_entities(path)["/status"][-1]["TextLog:text"][0].startswith("diverged")


def test_a_run_interrupted_with_sigint_leaves_a_valid_recording(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "surfview", "run", "surf", "--quiet",
                             "--recordings", str(tmp_path), "--out", str(tmp_path / "run")],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"},
                            preexec_fn=restore_sigint)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            files = list(tmp_path.glob("*.rrd"))
            if files and files[0].stat().st_size > 200_000:
                break
            time.sleep(0.2)
        else:
            pytest.fail("the recording never grew")
        proc.send_signal(signal.SIGINT)
        assert proc.wait(60) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
    path = one_recording(tmp_path)
    check = rrd_verify(path)
    assert check.returncode == 0, check.stdout + check.stderr
    assert read_entities(path)["/status"][-1]["TextLog:text"][0].startswith("interrupted")


def test_no_record_writes_no_recording(tmp_path):
    out = run_cli("run", "still-tank", "--duration", "0.01", "--no-record", "--recordings",
                  str(tmp_path / "rec"), "--out", str(tmp_path / "run"))
    assert out.returncode == 0, out.stderr
    assert not (tmp_path / "rec").exists()
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["recording"] is None


def test_replay_without_a_display_says_how_to_use_the_web_viewer(tmp_path, surf_run):
    _, path = surf_run
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out = subprocess.run([sys.executable, "-m", "surfview", "replay", str(path)], cwd=REPO,
                         capture_output=True, text=True, timeout=60, env=env)
    assert out.returncode == 2
    assert "--web" in out.stderr and "display" in out.stderr
    missing = subprocess.run([sys.executable, "-m", "surfview", "replay", str(tmp_path / "x.rrd")],
                             cwd=REPO, capture_output=True, text=True, timeout=60)
    assert missing.returncode == 2 and "no such recording" in missing.stderr


@pytest.mark.parametrize("content, said", [(b"", "it is empty"),
                                           (b"RRF2", "no messages"),
                                           (b"\x93l\x9aw garbage", "RRF2 header")])
def test_replay_refuses_a_file_that_holds_no_recording(tmp_path, content, said):
    """rerun 0.41's own verify passes an empty .rrd ("0 files verified"); replay does not."""
    path = tmp_path / "broken.rrd"
    path.write_bytes(content)
    out = subprocess.run([sys.executable, "-m", "surfview", "replay", "--repair", str(path)],
                         cwd=REPO, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stderr
    assert said in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert path.read_bytes() == content  # nothing rewritten


def test_replay_leaves_a_recording_that_a_run_is_writing_alone(tmp_path):
    """A live run's file has no footer yet; replay must not rewrite it under the writer (the
    run would go on writing to the replaced file and lose the rest)."""
    config = load_scene("dambreak", ["run.duration=0.01"])
    sim = Simulation(config)
    path = tmp_path / "live.rrd"
    said = []

    class ReplayMidRun(StepsOnly):
        def on_step(self, sim):
            if sim.steps == 5:
                before = path.stat().st_ino
                for flags in (["--repair"], []):
                    said.append(subprocess.run(
                        [sys.executable, "-m", "surfview", "replay", *flags, str(path)],
                        cwd=REPO, capture_output=True, text=True, timeout=120))
                assert path.stat().st_ino == before  # the same file, not a rewritten copy

    result = run(sim, config.run.duration, [RerunRecorder(path), ReplayMidRun()])
    assert result.status == "completed"
    assert len(said) == 2
    for out in said:
        assert out.returncode == 2, out.stdout + out.stderr
        assert "still being written" in out.stderr and "Traceback" not in out.stderr
    check = rrd_verify(path)  # the writer kept its file and closed it with its footer
    assert check.returncode == 0, check.stdout + check.stderr
    assert not list(tmp_path.glob(".*repair*"))


def test_an_observer_that_cannot_start_leaves_the_recording_closed_and_whole(tmp_path):
    """The recorder starts first; when the next observer cannot start (its disk is full), the
    recording it opened is closed with its footer and its lock let go, not left open."""
    import errno

    from surfview.record.recorder import being_written

    config = load_scene("dambreak", ["run.duration=0.01"])
    sim = Simulation(config)
    path = tmp_path / "start.rrd"

    class FullDisk:
        def on_start(self, sim):
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "x.csv"))

    with pytest.raises(OSError):
        run(sim, config.run.duration, [RerunRecorder(path), FullDisk()])
    assert not being_written(path)
    check = rrd_verify(path)
    assert check.returncode == 0, check.stdout + check.stderr
    assert read_entities(path)["/status"][-1]["TextLog:text"][0].startswith("output_failed")


def index_rows(path: Path, entity: str) -> list[tuple[int, float]]:
    """(step, sim_time in s) of every row of ``entity``."""
    out = []
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        steps = batch.column("step").to_pylist()
        times = batch.column("sim_time").to_pylist()
        out += [(s, t.total_seconds()) for s, t in zip(steps, times, strict=True)]
    return sorted(out)


def test_the_sim_time_timeline_is_negative_during_the_relaxation(surf_run):
    """Timelines step and sim_time: t = step dt - relaxation, so the fluid frames of the
    0.05-s relaxation (every 20 steps) are at negative times, and the series sampled after the
    release start at t = 0."""
    _, path = surf_run
    dt, relaxation = 0.0005, 0.05
    fluid = index_rows(path, "/world/fluid")
    assert [t for _, t in fluid if t < 0] == pytest.approx([-0.05, -0.04, -0.03, -0.02, -0.01])
    for step, t in fluid + index_rows(path, "/world/board"):
        assert t == pytest.approx(step * dt - relaxation, abs=1e-9)
    z = index_rows(path, "/metrics/position/Z")
    assert z[0] == (100, pytest.approx(0.0, abs=1e-9))


def test_past_its_size_limit_a_recording_keeps_the_metrics_but_no_more_fluid_frames(tmp_path):
    """run.recording_limit_mb: once the file on disk passes it, fluid frames stop, the metrics
    go on to the end, the status says so once, and the file still verifies."""
    out = run_cli("run", "dambreak", "--duration", "0.1", "--set", "run.record_fluid_every=2",
                  "--set", "run.recording_limit_mb=0.3", "--recordings", str(tmp_path),
                  "--out", str(tmp_path / "run"))
    assert out.returncode == 0, out.stderr
    assert "recording limit of 0.3 MB reached" in out.stderr
    path = one_recording(tmp_path)
    check = rrd_verify(path)
    assert check.returncode == 0, check.stdout + check.stderr
    entities = read_entities(path)
    fluid_steps = [r["step"] for r in entities["/world/fluid"] if r.get("step") is not None]
    metric_steps = [r["step"] for r in entities["/metrics/observables/front_x"]]
    steps = json.loads((tmp_path / "run" / "summary.json").read_text())["steps"]
    assert 2 < len(fluid_steps) < steps // 2 - 5  # stopped well before the end
    assert max(metric_steps) > max(fluid_steps) + 20  # the metrics went on
    notes = [r["TextLog:text"][0] for r in entities["/status"]]
    assert sum("recording limit of 0.3 MB reached" in n for n in notes) == 1
    assert notes[-1].startswith("completed")

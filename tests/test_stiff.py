"""Stiff and extreme cases: each ends in a sane completed run or in a clear status at the step
where it failed (or, for what cannot run, a one-line refusal with exit 2) -- never a hang, a
traceback, NaN in the outputs, or a corrupt recording."""

from __future__ import annotations

import csv
import json
import math
import re
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli
from surfview.record.recorder import RerunRecorder
from surfview.run import stability, watchdog
from surfview.run.loop import Simulation, run
from surfview.run.outputs import RunDirectory
from surfview.scene.loader import load_scene
from test_recording import rrd_verify

STATUSES = {watchdog.COMPLETED, watchdog.DIVERGED, watchdog.BODY_LEFT_DOMAIN}
# the surf scene, coarse and short: about 1,500 particles, 0.1 s held, then released
SMALL_SURF = ["physics.h=0.04", "relaxation.duration=0.1"]


def run_case(tmp_path: Path, scene: str, overrides: list[str], duration: float,
             record: bool = False) -> tuple[dict, list[dict]]:
    """Run in-process as ``surfview run`` does; check the outputs; return summary and rows."""
    config = load_scene(scene, overrides)
    sim = Simulation(config)
    out = tmp_path / "run"
    writer = RunDirectory(out)
    observers = [writer]
    recording = tmp_path / "case.rrd"
    if record:
        observers.append(RerunRecorder(recording, overrides))
    started = time.perf_counter()
    result = run(sim, duration, observers)
    assert time.perf_counter() - started < 600, "a case must end, not hang"
    assert result.status in STATUSES, result
    if result.status != watchdog.COMPLETED:
        assert result.failed_at is not None and result.reason
    summary = json.loads((out / "summary.json").read_text())  # strict JSON: no NaN
    assert summary["status"] == result.status and summary["steps"] == result.steps
    text = (out / "timeseries.csv").read_text()
    assert not re.search(r"\b(nan|inf)\b", text, re.IGNORECASE), "NaN in timeseries.csv"
    rows = list(csv.DictReader(text.splitlines()))
    assert rows, "no samples written"
    if record:
        verified = rrd_verify(recording)
        assert verified.returncode == 0, verified.stderr
    return summary, rows


def column(rows, name):
    return np.array([float(r[name]) for r in rows if r[name] != ""])


# -- time step and sound speed ---------------------------------------------------------------

def test_the_papers_step_and_sound_speed_run_the_dam_break(tmp_path):
    summary, rows = run_case(tmp_path, "dambreak", [], 0.1)
    assert summary["status"] == "completed"
    assert summary["time_step"]["dt"] == 0.0005


def test_c_80_with_the_papers_step_is_refused_before_anything_is_written(tmp_path):
    check = run_cli("check", "dambreak", "--set", "physics.sound_speed=80")
    assert check.returncode == 2
    assert "time.dt = 0.0005 s exceeds the courant limit" in check.stderr
    assert "time.stepping=adaptive" in check.stderr
    out = tmp_path / "never"
    ran = run_cli("run", "dambreak", "--set", "physics.sound_speed=80", "--out", str(out))
    assert ran.returncode == 2 and "Traceback" not in ran.stderr
    assert len(ran.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_adaptive_steps_with_c_200_stay_stable_and_report_their_count(tmp_path):
    overrides = ["physics.sound_speed=200", "time.stepping=adaptive"]
    summary, rows = run_case(tmp_path, "dambreak", overrides, 0.05)
    assert summary["status"] == "completed"
    limit = summary["time_step"]["courant_s"]  # about 6e-5 s: 8x smaller than the paper's dt
    assert limit < 0.0005 / 5
    assert summary["steps"] >= 0.05 / limit * 0.95
    # c = 200 m/s is 70x the flow speed: the density stays within a few parts per thousand
    assert column(rows, "max_density").max() < 1000.0 * 1.01


# -- the controller pushed to its extremes ----------------------------------------------------

@pytest.mark.parametrize("sigma", [100.0, 1000.0])
def test_huge_weight_shift_gains_saturate_and_end_with_a_status(tmp_path, sigma):
    summary, rows = run_case(tmp_path, "surf", [*SMALL_SURF, f"controller.sigma={sigma}"], 1.0,
                             record=sigma == 1000.0)
    T = column(rows, "T")
    saturated = np.mean((T <= 0.0) | (T >= 1.0))
    # bang-bang: at sigma = 1000 a pitch error of 0.5 mrad puts all weight on one foot
    assert saturated > (0.5 if sigma == 1000.0 else 0.05)


@pytest.mark.parametrize("mu", [0.01, 1000.0])
def test_tiny_and_huge_controller_gains_end_with_a_status(tmp_path, mu):
    summary, rows = run_case(tmp_path, "surf", [*SMALL_SURF, f"controller.mu={mu}"], 1.0)
    assert np.isfinite(column(rows, "theta_target")).all()


def test_a_target_outside_the_wave_is_warned_about_and_ends_with_a_status(tmp_path):
    overrides = [*SMALL_SURF, "controller.z_target=-5"]
    config = load_scene("surf", overrides)
    sim = Simulation(config)
    report = stability.stability_report(config, sim.state.pos, sim.state.vel, sim.state.kind,
                                        sim.counts)
    assert any(w.key == "controller.z_target" for w in report.warnings)
    run_case(tmp_path, "surf", overrides, 1.0)


def test_a_zero_largest_inclination_runs(tmp_path):
    # a target 0.2 m downstream of the level board: the controller asks for nose-down
    # (theta > 0, which pushes the board downstream on this sheet)
    overrides = [*SMALL_SURF, "controller.theta_max=0", "controller.z_target=-0.2",
                 "board.pitch=0.0"]
    summary, rows = run_case(tmp_path, "surf", overrides, 0.5)
    # the cap is at work: the weight shift aims at 0 instead, so the board goes nose-down by
    # a fraction of what the controller asks
    asked = column(rows, "theta_target").max()
    assert asked > 0.1
    assert column(rows, "theta_observed").max() < 0.5 * asked


# -- the board in unusual places --------------------------------------------------------------

def test_a_board_dropped_from_half_a_metre_lands_and_ends_with_a_status(tmp_path):
    # the still water's surface is at y = 0.2; the board's bottom starts 0.5 m above it
    overrides = ["board.center=[0.15, 0.72, 0.3]", "domain.max=[0.4, 1.0, 0.7]",
                 "relaxation.duration=0", "observe.sample_interval=0.005"]
    summary, rows = run_case(tmp_path, "floating-board", overrides, 0.6)
    figures = summary["scene_figures"]
    assert summary["status"] in STATUSES
    if summary["status"] == "completed":
        # it fell onto the water and did not pass through the tank's floor
        y = column(rows, "y") if "y" in rows[0] else None
        if y is not None:
            assert y.min() > 0.0 and y[-1] < 0.5
    assert figures


def test_a_board_starting_half_out_of_the_domain_is_refused_naming_the_domain(tmp_path):
    out = tmp_path / "never"
    ran = run_cli("run", "floating-board", "--set", "board.center=[0.4, 0.22, 0.3]",
                  "--out", str(out))
    assert ran.returncode == 2 and "Traceback" not in ran.stderr
    assert "domain.max" in ran.stderr and "start outside" in ran.stderr
    assert not out.exists()


# -- degenerate and large scenes --------------------------------------------------------------

def test_a_scene_without_fluid_is_refused(tmp_path):
    ran = run_cli("check", "still-tank", "--set", "fluid=[]")
    assert ran.returncode == 2 and "no fluid" in ran.stderr and "Traceback" not in ran.stderr


ONE_PARTICLE = """\
    scene: {name: one-particle, description: "a single fluid particle falling in a tank"}
    physics: {h: 0.02, sound_speed: 20.0}
    time: {stepping: fixed, dt: 0.0005}
    run: {duration: 0.3}
    domain: {min: [-0.1, -0.1, -0.1], max: [0.3, 0.3, 0.3]}
    fluid:
      - {min: [0.1, 0.1, 0.1], max: [0.12, 0.12, 0.12]}
    walls:
      - {kind: tank, min: [0.0, 0.0, 0.0], max: [0.2, 0.2, 0.2]}
"""


def test_a_single_particle_falls_and_the_run_completes(tmp_path):
    scene = tmp_path / "one.yaml"
    scene.write_text(textwrap.dedent(ONE_PARTICLE))
    summary, rows = run_case(tmp_path, str(scene), [], 0.3)
    assert summary["status"] == "completed"
    assert summary["particles"]["fluid"] == 1


BLOCK_200K = """\
    scene: {name: block200k, description: "201,600 fluid particles in a tank"}
    physics: {h: 0.01, sound_speed: 20.0}
    time: {stepping: fixed, dt: 0.00025}
    run: {duration: 0.00125}
    domain: {min: [-0.05, -0.05, -0.05], max: [0.65, 0.9, 0.65]}
    fluid:
      - {min: [0.0, 0.0, 0.0], max: [0.6, 0.56, 0.6]}
    walls:
      - {kind: tank, min: [0.0, 0.0, 0.0], max: [0.6, 0.6, 0.6]}
"""

def test_200k_particles_fit_in_the_memory_the_check_announces(tmp_path):
    """The check's figure bounds what the run's arrays take: numpy reports its allocations to
    tracemalloc, so the traced peak over building and stepping the scene is the arrays' own
    (machine- and JIT-cache-independent; the interpreter and compiled kernels are the
    estimate's fixed part)."""
    import tracemalloc

    scene = tmp_path / "block200k.yaml"
    scene.write_text(textwrap.dedent(BLOCK_200K))
    check = run_cli("check", str(scene))
    assert check.returncode == 0, check.stderr
    assert "201600 fluid" in check.stdout
    announced_mb = float(re.search(r"memory: about (\d+) MB needed", check.stdout).group(1))
    config = load_scene(str(scene))
    Simulation(config).step()  # compile outside the measurement
    tracemalloc.start()
    try:
        sim = Simulation(config)
        result = run(sim, 0.00125)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert result.status == "completed"
    arrays_mb = peak / 1e6
    estimate_mb = (stability.memory_estimate(config, sim.counts["total"])
                   - stability.BASE_BYTES) / 1e6
    assert announced_mb == pytest.approx(stability.memory_estimate(config, sim.counts["total"])
                                         / 1e6, abs=1.0)
    assert arrays_mb <= estimate_mb, (arrays_mb, estimate_mb)
    assert estimate_mb < 2.0 * arrays_mb  # an estimate, not a blanket figure


def test_a_scene_too_large_for_the_machine_is_refused_before_it_is_built():
    started = time.perf_counter()
    ran = run_cli("check", "surf", "--set", "physics.h=0.0001")
    assert ran.returncode == 2 and "Traceback" not in ran.stderr
    assert "physics.h = 0.0001 m: the run needs about" in ran.stderr
    assert "GB available; use physics.h=" in ran.stderr
    assert time.perf_counter() - started < 60  # refused from the estimate, nothing built

"""Stiff and extreme cases: each ends in a sane completed run or in a clear status at the step
where it failed (or, for what cannot run, a one-line refusal with exit 2) -- never a hang, a
traceback, NaN in the outputs, or a corrupt recording."""

from __future__ import annotations

import csv
import json
import re
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import rrd_verify, run_cli

from surfview.physics.particles import FLUID
from surfview.record.outputs import RunDirectory
from surfview.record.recorder import RerunRecorder
from surfview.scene.loader import load_scene
from surfview.simulation import stability, watchdog
from surfview.simulation.loop import run
from surfview.simulation.simulation import Simulation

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
    summary, rows = read_outputs(out)
    assert summary["status"] == result.status and summary["steps"] == result.steps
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
    """theta - theta~ is Eq. 22's first-order lag of u = a (Z - Z~) + b V with pole -12, so it
    never leaves the range of u/12 over the run. At mu = 1000 (a = 0.06) that keeps theta
    within milliradians of theta~; at mu = 0.01 (a = 6000) the same error asks for radians."""
    summary, rows = run_case(tmp_path, "surf", [*SMALL_SURF, f"controller.mu={mu}"], 1.0)
    theta = column(rows, "theta_target")
    assert np.isfinite(theta).all()
    released = column(rows, "t") >= 0
    z, v = column(rows, "z")[released], column(rows, "v")[released]
    offset = theta[released] - summary["parameters"]["controller"]["theta_target"]
    u = (60.0 * (z - summary["parameters"]["controller"]["z_target"]) + 46.0 * v) / mu / 12.0
    slack = 0.1 * np.abs(u).max() + 1e-9  # samples every 0.01 s miss the peaks between them
    assert offset.max() <= max(u.max(), 0.0) + slack
    assert offset.min() >= min(u.min(), 0.0) - slack
    if mu == 1000.0:
        assert np.abs(offset).max() < 5e-3
    else:
        assert np.abs(offset).max() > 1.0  # the weakest error is amplified beyond any pitch


def test_a_target_outside_the_wave_is_warned_about_and_ends_with_a_status(tmp_path):
    overrides = [*SMALL_SURF, "controller.z_target=-5"]
    config = load_scene("surf", overrides)
    sim = Simulation(config)
    report = stability.stability_report(config, sim.state.pos, sim.state.vel, sim.state.kind,
                                        sim.counts)
    assert any(w.key == "controller.z_target" for w in report.warnings)
    run_case(tmp_path, "surf", overrides, 1.0)


def test_a_zero_largest_inclination_runs(tmp_path):
    # a target 0.2 m upstream of the level board: the controller asks for nose-down
    # (theta > 0, which brakes the board on this sheet, the paper's sign)
    overrides = [*SMALL_SURF, "controller.theta_max=0", "controller.z_target=-0.6",
                 "board.pitch=0.0"]
    summary, rows = run_case(tmp_path, "surf", overrides, 0.5)
    # the cap is at work: the weight shift aims at 0 instead, so the board goes nose-down by
    # a fraction of what the controller asks
    asked = column(rows, "theta_target").max()
    assert asked > 0.1
    assert column(rows, "theta_observed").max() < 0.5 * asked


# -- the board in unusual places --------------------------------------------------------------

def read_case(done) -> tuple[dict, list[dict]]:
    """A finished ``surfview run``'s outputs, checked as :func:`run_case` checks its own."""
    summary, rows = read_outputs(done.out)
    assert summary["status"] in STATUSES, done.stderr
    if summary["status"] != watchdog.COMPLETED:
        assert summary["failed_at"] is not None and summary["reason"]
    return summary, rows


def read_outputs(out: Path) -> tuple[dict, list[dict]]:
    """A run folder's summary (strict JSON: no NaN) and its samples (no NaN, at least one)."""
    def refuse(constant: str):
        raise AssertionError(f"{constant} in summary.json")

    summary = json.loads((out / "summary.json").read_text(), parse_constant=refuse)
    text = (out / "timeseries.csv").read_text()
    assert not re.search(r"\b(nan|inf)\b", text, re.IGNORECASE), "NaN in timeseries.csv"
    rows = list(csv.DictReader(text.splitlines()))
    assert rows, "no samples written"
    return summary, rows


# two runs of 1.2 s, started in the background when the tests are collected (conftest.py)
CASE = ("floating-board", "--duration", "1.2", "--set", "relaxation.duration=0", "--out",
        "{out}", "--no-record", "--quiet", "--threads", "1")


@pytest.mark.background("board-dropped", "surfview", "run", *CASE,
                        "--set", "board.center=[0.15, 0.72, 0.3]",
                        "--set", "domain.max=[0.4, 1.0, 0.7]",
                        "--set", "observe.sample_interval=0.005", cost=15)
@pytest.mark.background("board-released", "surfview", "run", *CASE, cost=15)
def test_a_board_dropped_from_half_a_metre_lands_and_floats_back_to_its_draft(background):
    """The still water's surface is at y = 0.2; the board's bottom starts 0.5 m above it and
    hits the water at about 3 m/s. The run completes, the board never reaches the tank's floor,
    and after the splash it floats at rest where a board released at the surface floats (the
    equilibrium does not depend on the way there), within a quarter of a spacing."""
    summary, rows = read_case(background("board-dropped"))
    assert summary["status"] == "completed"
    t, y = column(rows, "t"), column(rows, "y")
    assert y.min() > 0.1  # it never went through the water to the floor
    free_fall = t < 0.2  # before it meets the water: y = y0 - g t^2 / 2
    assert np.allclose(y[free_fall], 0.72 - 0.5 * 9.81 * t[free_fall] ** 2, atol=2e-3)
    late = t > 0.9
    assert np.ptp(y[late]) < 2e-3  # at rest
    released, rows_released = read_case(background("board-released"))
    t1, y1 = column(rows_released, "t"), column(rows_released, "y")
    assert np.ptp(y1[t1 > 0.9]) < 2e-3
    assert abs(y[late].mean() - y1[t1 > 0.9].mean()) < 5e-3  # a quarter of a spacing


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


def test_a_single_particle_falls_as_g_t2_over_2_until_it_meets_the_bed(tmp_path):
    """Alone, a fluid particle has no neighbour until the bed's particles are within 2h: it
    falls freely (semi-implicit Euler: y_n = y_0 - g dt^2 n (n + 1)/2), then the wall's
    extrapolated pressure stops it above the bed and throws it back up, never higher than it
    fell from (the wall's viscosity takes energy, nothing adds any)."""
    scene = tmp_path / "one.yaml"
    scene.write_text(textwrap.dedent(ONE_PARTICLE))
    summary, rows = run_case(tmp_path, str(scene), [], 0.3)
    assert summary["status"] == "completed"
    assert summary["particles"]["fluid"] == 1
    sim = Simulation(load_scene(str(scene)))
    def height():  # particles are reordered in memory as the run goes: find it each time
        return float(sim.state.pos[sim.state.kind == FLUID][0, 1])

    y0 = height()
    bed_top = 0.0  # the tank's inner floor: its wall particles lie at y <= 0
    dt, g, h = 0.0005, 9.81, 0.02
    ys = []
    for _ in range(600):
        sim.step()
        ys.append(height())
    ys = np.array(ys)
    n = np.arange(1, len(ys) + 1)
    exact = y0 - g * dt**2 * n * (n + 1) / 2
    free = exact > bed_top + 2 * h + 1e-9
    assert free.sum() > 200
    assert np.allclose(ys[free], exact[free], rtol=0, atol=1e-12)
    lowest = int(np.argmin(ys))
    assert ys[lowest] > bed_top - 0.25 * h  # stopped at the bed, not through it
    assert ys[lowest:].max() > ys[lowest] + 0.5 * h  # it bounced
    assert ys[lowest:].max() < y0  # with no energy gained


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


THROWN_OUT = ["fluid=[{min: [0, 0, 0], max: [0.4, 0.3, 0.2]}, {min: [0.16, 0.5, 0.06], "
              "max: [0.24, 0.54, 0.14], velocity: [0, 6, 0], hydrostatic: false}]"]


@pytest.mark.parametrize("how, fraction, status", [
    ("stop", 0.05, watchdog.LEFT_DOMAIN),
    ("remove", 0.05, watchdog.COMPLETED),
    ("remove", 0.005, watchdog.DIVERGED),
])
def test_fluid_thrown_out_of_the_domain_stops_the_run_or_is_removed(tmp_path, how, fraction,
                                                                    status):
    """32 particles thrown up through the tank's open top at 6 m/s: with out_of_domain: stop the
    run ends as left_domain where they cross domain.max; with remove they go and the rest runs
    on, unless they are more than max_removed_fraction of the fluid."""
    config = load_scene("still-tank", THROWN_OUT + ["time.stepping=adaptive",
                                                    f"watchdog.out_of_domain={how}",
                                                    f"watchdog.max_removed_fraction={fraction}"])
    sim = Simulation(config)
    fluid = int((sim.state.kind == FLUID).sum())
    result = run(sim, 0.05, [])
    assert result.status == status, result
    if status == watchdog.LEFT_DOMAIN:
        assert 0.005 < result.failed_at["time"] < 0.03  # 0.06 m at 6 m/s
    if status == watchdog.COMPLETED:
        assert sim.removed_out_of_domain == 32
        assert int((sim.state.kind == FLUID).sum()) == fluid - 32
    if status == watchdog.DIVERGED:
        assert re.search(r"\b(16|32) for leaving domain\.min\.\.max", result.reason)
        assert "watchdog.max_removed_fraction = 0.005" in result.reason

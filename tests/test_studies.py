"""The scripts of studies/ run as docs/ quotes them, on their smallest case: a changed signature
of a kernel, a renamed column of timeseries.csv or a figure gone from summary.json fails here
instead of the next time someone reproduces a figure.

Every script answers ``--help``. Those that read a sweep's output folder run on one tiny sweep
(surf at the live preview's h, 1.05 s a run, two targets with and without the outer integral;
a dam break of 0.05 s); those that step a scene themselves run it at a coarse h for a few
steps, the two that time kernels over a whole step of surf in the background.
"""

from __future__ import annotations

import runpy
import sys
from pathlib import Path

import pytest
from helpers import REPO

STUDIES = sorted((REPO / "studies").glob("*.py"))


def study(name: str, *args: str, capsys=None) -> str:
    """Run ``studies/NAME.py ARGS`` in this process as ``python studies/NAME.py`` would; its
    standard output."""
    argv = sys.argv
    sys.argv = [str(REPO / "studies" / f"{name}.py"), *args]
    try:
        runpy.run_path(sys.argv[0], run_name="__main__")
    except SystemExit as stop:
        assert stop.code in (0, None), f"{name} exited {stop.code}"
    finally:
        sys.argv = argv
    return capsys.readouterr().out if capsys is not None else ""


def test_there_are_studies_and_each_answers_help(capsys):
    assert len(STUDIES) >= 10
    for path in STUDIES:
        out = study(path.stem, "--help", capsys=capsys)
        assert out.startswith("usage: "), path.name
    assert study("mutations", "--list", capsys=capsys).count("\n") >= 45


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    """A tiny surf sweep (sigma 10, Z~ -0.4 and -0.3, k_I 0 and 1) and a tiny dam break."""
    import surfview

    folder = tmp_path_factory.mktemp("studies")
    (folder / "surf.yaml").write_text(
        "scene: surf\nset:\n  physics.h: 0.04\n  run.duration: 1.05\n"
        "  relaxation.duration: 0.02\n  run.record: false\ngrid:\n  controller.sigma: [10]\n"
        "  controller.integral: [0, 1]\n  controller.z_target: [-0.4, -0.3]\n")
    (folder / "dambreak.yaml").write_text(
        "scene: dambreak\nset:\n  run.duration: 0.05\n  run.record: false\n"
        "grid:\n  physics.smoothing_ratio: [1]\n")
    (folder / "resolution.yaml").write_text(
        "scene: surf\nset:\n  run.duration: 0.3\n  relaxation.duration: 0.02\n"
        "  run.record: false\ngrid:\n  physics.h: [0.05, 0.04]\n  controller.z_target: [-0.4]\n")
    surf = surfview.sweep(folder / "surf.yaml", out=folder / "surf")
    dambreak = surfview.sweep(folder / "dambreak.yaml", out=folder / "dambreak")
    resolution = surfview.sweep(folder / "resolution.yaml", out=folder / "resolution")
    for report in (surf, dambreak, resolution):
        assert {r["status"] for r in report.table} == {"completed"}
    return folder


def test_the_studies_of_a_sweep_s_runs_read_its_folder(sweeps, capsys, tmp_path):
    surf, dambreak = str(sweeps / "surf"), str(sweeps / "dambreak")
    out = study("error_windows", surf, "--edges", "0,0.5,1", capsys=capsys)
    assert "integral=1" in out and "0-0.5 s" in out
    out = study("high_sigma", surf, "--out", str(tmp_path / "high.png"), capsys=capsys)
    assert "controller.integral=1" in out and (tmp_path / "high.png").stat().st_size > 1000
    out = study("integral_figure", surf, surf, "--gain", "1", "--out",
                str(tmp_path / "integral.png"), capsys=capsys)
    assert (tmp_path / "integral.png").stat().st_size > 1000
    out = study("plant_gain", surf, capsys=capsys)
    assert out.count("\n") == 1 + 4  # the header and each run
    out = study("steady_offsets", surf, "--last", "0.5", capsys=capsys)
    assert out.count("completed") == 4
    out = study("smoothing_ratio", dambreak, surf, "--out", str(tmp_path / "ratio.png"),
                capsys=capsys)
    assert "dam break" in out and "surf, sigma = 10" in out
    assert (tmp_path / "ratio.png").stat().st_size > 1000
    out = study("resolution_timing", str(sweeps / "resolution"), "--preset-sweep",
                str(sweeps / "resolution"), "--seconds", "0.02", "--out",
                str(tmp_path / "resolution"), capsys=capsys)
    assert "h = 0.05:" in out and "h = 0.04:" in out and "live preset:" in out
    assert (tmp_path / "resolution.csv").read_text().count("\n") == 3


def test_the_studies_that_step_a_scene_run_a_few_steps(capsys):
    out = study("forward_euler", "still-tank", "--set", "physics.h=0.06", "--steps", "3",
                capsys=capsys)
    assert out.startswith("still-tank: forward Euler")
    out = study("board_force_vs_pitch", "--pitches", "0.0", "--set", "physics.h=0.04",
                "--set", "relaxation.duration=0.31", capsys=capsys)
    assert out.count("\n") == 2
    out = study("sheet_profile", "--seconds", "0.02", "--set", "physics.h=0.04",
                capsys=capsys)
    assert "Froude" in out and out.count("\n") > 3
    out = study("spheric2_front", "--until", "0.002", "--set", "physics.h=0.0587",
                capsys=capsys)
    assert "front" in out
    out = study("live_endurance", "--duration", "0.02", "--every", "0.01", "--set",
                "relaxation.duration=0.002", capsys=capsys)
    assert out.startswith("completed at t = 0.0") and "Z~ = -0.5, sigma = 20" in out


KERNEL_TIMINGS = {
    name: pytest.mark.background(
        f"study-{name}", "python", f"studies/{name}.py", "--threads", "1", "--repeats", "5",
        "--set", "physics.h=0.04", "--set", "relaxation.duration=0.02", cost=40)
    for name in ("float32_trial", "neighbour_search")}


@KERNEL_TIMINGS["float32_trial"]
@KERNEL_TIMINGS["neighbour_search"]
@pytest.mark.parametrize("name", sorted(KERNEL_TIMINGS))
def test_the_kernel_timings_run_on_a_coarse_surf(background, name):
    done = background(f"study-{name}")
    assert done.returncode == 0, done.stderr[-3000:]
    assert "particles in the step" in done.stdout


SWEEP_RESUME = "sweep_resume"


@pytest.mark.background(f"study-{SWEEP_RESUME}", "python", f"studies/{SWEEP_RESUME}.py",
                        "--duration", "1", "--at", "0.2", "--folder", "{out}",
                        "--set", "physics.h=0.04", "--set", "run.checkpoint_every=0.1",
                        cost=30)
def test_the_sweep_resume_study_kills_a_sweep_and_resumes_it_both_ways(background):
    done = background(f"study-{SWEEP_RESUME}")
    assert done.returncode == 0, done.stderr[-3000:]
    assert "resumed from its checkpoint" in done.stdout and "resumed from t = 0" in done.stdout
    assert "byte for byte the same both ways: True" in done.stdout


# the run tests/validation/test_spheric2.py reads (the same command: one run for both)
SPHERIC2_COARSE = pytest.mark.background(
    "spheric2-coarse-0.6s", "surfview", "run", "spheric2", "--set",
    f"physics.h={1.6 * (0.55 / 15)}", "--duration", "0.6", "--out", "{out}", "--no-record",
    "--quiet", "--threads", "1", cost=60)


@SPHERIC2_COARSE
def test_the_arrival_study_reads_a_spheric2_run(background, capsys):
    done = background("spheric2-coarse-0.6s")
    assert done.returncode == 0, done.stderr
    out = study("spheric2_arrival", str(done.out), capsys=capsys)
    lines = out.splitlines()
    # the record's front at H3 and H2, then H3's first 0.5 and 1 cm
    assert lines[2].startswith("| experiment | 0.186 | 0.351 | 0.190 | 0.194 |")
    assert lines[3].startswith("| 15 particles, h/dx = 1.6, monaghan | ")
    # the fronts, every probe's depths and P1, each against the record (the run ends at 0.6 s)
    assert lines[3].count(" ms)") == 11, lines[3]


# run only with --help: it drives a headless Chromium against a live viewer for minutes, and
# what it calls is the viewer's, which tests/viewer/test_viewer.py runs
HELP_ONLY = ("viewer_render_cost",)


def test_every_study_is_run_here():
    """A new script in studies/ gets its smoke test: each is named in this file."""
    text = Path(__file__).read_text()
    for path in STUDIES:
        assert f'"{path.stem}"' in text, f"{path.name} is not run by tests/test_studies.py"

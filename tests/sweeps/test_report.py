"""The sweep report's rules, on sweep folders written by hand: ``sweep.json`` and each run's
``summary.json`` and ``timeseries.csv`` in the shape a real sweep leaves them, with figures
chosen so that what the report must say follows from a sum or a count written here. No
simulation runs: :func:`surfview.sweeps.report.build_report` reads the folder, and the tests
read back the files it writes (comparison.md, table1.md, index.html)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from surfview.sweeps.report import build_report
from surfview.sweeps.sweep import run_id

SIGMA, TARGET = "controller.sigma", "controller.z_target"
DURATION = 10.0  # s: every run's run.duration
# the water's region: along the flow (Z, index 2) from -2 to 0 m, its height (y, index 1) from
# 0 to 0.5 m; a board at Z = -0.4 is on the wave (in the water along Z, though not in the y
# range), one at Z = 0.2 is past the outlet (off the wave, though 0.2 is in the y range)
REGION = {"min": [-1.0, 0.0, -2.0], "max": [1.0, 0.5, 0.0]}
START_BELOW = 0.5  # m: each board's time series starts this far below its target

# fig5.png of runs written without a time series has no line to name in its legend
pytestmark = pytest.mark.filterwarnings("ignore:No artists with labels found:UserWarning")


def summary(target: float, error: float, *, status: str = "completed",
            stopped: float = DURATION, z_end: float | None = None) -> dict:
    """A run's summary.json as surfview.record.outputs writes it, the keys the report reads:
    the status, how far it ran, mean |Z - Z~|, where the board ended and the parameters."""
    return {
        "scene": "surf", "status": status, "reason": "", "failed_at": None,
        "steps": 1000, "sim_time": stopped, "wall_time_s": 60.0,
        "particles_at_end": {"total": 5000}, "particle_steps_per_s": 1e5,
        "scene_figures": {"mean_abs_error": error, "z_target": target,
                          "z_end": target if z_end is None else z_end},
        "parameters": {"run": {"duration": DURATION}, "free_boundary": REGION,
                       "controller": {"z_target": target}},
    }


def settles(target: float, overshoot: float, at: float) -> list[tuple[float, float]]:
    """Z(t) of a board released START_BELOW under Z~ that goes ``overshoot`` past it at t = 1
    and is at Z~ from t = ``at`` on: its settling time is ``at``, its overshoot ``overshoot``
    (both far outside the 0.05-m band until then)."""
    return ([(0.0, target - START_BELOW), (1.0, target + overshoot)]
            + [(t, target) for t in range(int(at), int(DURATION) + 1)])


def never_settles(target: float) -> list[tuple[float, float]]:
    """Z(t) of a board that rises to 0.01 m short of Z~ (no overshoot) and then drifts 0.2 m
    below it by the end: outside the band at the last sample, it never settles."""
    return [(0.0, target - START_BELOW), (3.0, target - 0.01), (DURATION, target - 0.2)]


def write_sweep(out: Path, runs: list[tuple[dict, dict | None, list | None]]) -> Path:
    """A sweep's output folder: sweep.json naming every point, and for each run that ran
    runs/<run_id(point)>/summary.json (and timeseries.csv, given its rows of (t, z)). A run
    with no summary is a point not run yet: no folder."""
    (out / "runs").mkdir(parents=True)
    spec = {"scene": "surf", "fixed": [], "points": [point for point, _, _ in runs],
            "name": "synthetic", "baseline": None}
    (out / "sweep.json").write_text(json.dumps(spec))
    for point, run_summary, series in runs:
        if run_summary is None:
            continue
        folder = out / "runs" / run_id(point)
        folder.mkdir()
        (folder / "summary.json").write_text(json.dumps(run_summary))
        if series is not None:
            (folder / "timeseries.csv").write_text(
                "t,z,draft\r\n" + "".join(f"{t:.9g},{z:.9g},0.02\r\n" for t, z in series))
    return out


def point(sigma: float, target: float) -> dict:
    return {SIGMA: sigma, TARGET: target}


def tables(path: Path) -> tuple[dict[str, list[str]], list[str]]:
    """A report Markdown file's table rows, by their first cell (the setting's label, the
    target, "mean"), and the labels marked **best**."""
    rows, best = {}, []
    for line in path.read_text().splitlines():
        if not line.startswith("| ") or line.startswith("|---"):
            continue
        name, *cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if name.startswith("**best** "):
            name = name.removeprefix("**best** ")
            best.append(name)
        rows[name] = cells
    return rows, best


def comparison(out: Path) -> tuple[dict[str, dict[str, str]], list[str]]:
    """comparison.md's settings: label -> its mean, worst overshoot, settling and runs lost."""
    rows, best = tables(out / "comparison.md")
    columns = ("mean", "overshoot", "settling", "lost")
    return ({name: dict(zip(columns, cells, strict=True)) for name, cells in rows.items()
             if name.startswith("sigma=")}, best)


def test_the_best_setting_lost_the_fewest_runs_and_then_has_the_lowest_mean(tmp_path):
    """Ranked by runs lost first: sigma=5 has the lowest mean (0.01) but lost a board (its
    error counted only up to the stop, at 4 s), so of the two that lost none, sigma=20 (mean
    (0.03 + 0.03) / 2) beats sigma=10 ((0.04 + 0.04) / 2) and is the one best."""
    out = write_sweep(tmp_path / "out", [
        (point(5, -0.4), summary(-0.4, 0.01), None),
        (point(5, -0.3), summary(-0.3, 0.01, status="body_left_domain", stopped=4.0), None),
        (point(10, -0.4), summary(-0.4, 0.04), None),
        (point(10, -0.3), summary(-0.3, 0.04), None),
        (point(20, -0.4), summary(-0.4, 0.03), None),
        (point(20, -0.3), summary(-0.3, 0.03), None)])
    build_report(out)
    settings, best = comparison(out)
    assert best == ["sigma=20"]
    assert settings["sigma=5"]["mean"] == "0.01*" and settings["sigma=5"]["lost"] == "1/2"
    assert settings["sigma=10"]["mean"] == "0.04" and settings["sigma=20"]["mean"] == "0.03"


def test_the_worst_overshoot_is_the_largest_over_the_runs_that_kept_their_board(tmp_path):
    """Overshoots of 0.1 and 0.3 m: the worst is 0.3. The third run lost its board (stopped at
    4 s, its Z 2 m past Z~ as it left): a lost board's excursion is no overshoot, so 0.3
    stays the worst."""
    out = write_sweep(tmp_path / "out", [
        (point(10, -0.4), summary(-0.4, 0.03), settles(-0.4, 0.1, at=2)),
        (point(10, -0.3), summary(-0.3, 0.03), settles(-0.3, 0.3, at=2)),
        (point(10, -0.2), summary(-0.2, 0.03, status="body_left_domain", stopped=4.0),
         [(0.0, -0.7), (2.0, -0.2), (4.0, 1.8)])])
    build_report(out)
    settings, _ = comparison(out)
    assert settings["sigma=10"]["overshoot"] == "0.3"
    assert settings["sigma=10"]["lost"] == "1/3"


def test_a_run_that_never_settles_counts_its_whole_duration_in_the_mean_settling(tmp_path):
    """One run settles at 4 s, the other never does: it counts its whole 10 s, so the mean
    settling time is (4 + 10) / 2 = 7 s, with one run noted as never settling."""
    out = write_sweep(tmp_path / "out", [
        (point(10, -0.4), summary(-0.4, 0.03), settles(-0.4, 0.1, at=4)),
        (point(10, -0.3), summary(-0.3, 0.05, z_end=-0.5), never_settles(-0.3))])
    build_report(out)
    settings, _ = comparison(out)
    assert settings["sigma=10"]["settling"] == f"{(4 + DURATION) / 2:.2f} (1 never)"
    assert settings["sigma=10"]["lost"] == "0/2"  # never settling is not losing the board


def test_table1_names_the_best_sigma_among_those_whose_runs_all_completed(tmp_path):
    """sigma=5 has the lowest mean ((0.02 + 0.01) / 2) but one run stopped at 4 s; sigma=20
    the next lowest ((0.02 + 0.02) / 2) but one run ended off the wave (completed, the board
    past the water's region). Of the sigmas whose runs all completed on the wave, 10 (mean
    0.03) beats 50 (0.05): table1.md names 10 the best, and marks the other two means *."""
    out = write_sweep(tmp_path / "out", [
        (point(5, -0.4), summary(-0.4, 0.02), None),
        (point(5, -0.3), summary(-0.3, 0.01, status="body_left_domain", stopped=4.0), None),
        (point(10, -0.4), summary(-0.4, 0.03), None),
        (point(10, -0.3), summary(-0.3, 0.03), None),
        (point(20, -0.4), summary(-0.4, 0.02), None),
        (point(20, -0.3), summary(-0.3, 0.02, z_end=0.2), None),
        (point(50, -0.4), summary(-0.4, 0.05), None),
        (point(50, -0.3), summary(-0.3, 0.05), None)])
    build_report(out)
    md = (out / "table1.md").read_text()
    assert "Best sigma among those whose runs all completed: 10 (mean 0.03 m)" in md
    rows, _ = tables(out / "table1.md")
    means = [cell.split(" [")[0] for cell in rows["mean"]]  # without the paper's figure
    assert means == ["0.015*", "0.03", "0.02*", "0.05"]


def test_off_the_wave_is_judged_on_the_board_s_z_against_the_region_along_the_flow(tmp_path):
    """Three completed runs, the region's Z from -2 to 0 m and its y from 0 to 0.5 m: the board
    that ended at Z = -0.4 is on the wave (though -0.4 is outside the y range), the one at
    Z = 0.2 is off it (though 0.2 is inside the y range), and the one at Z = 0, the region's
    edge, is still on it. table1.md marks the one off the wave, and comparison.md counts it
    lost."""
    out = write_sweep(tmp_path / "out", [
        (point(10, -0.4), summary(-0.4, 0.03, z_end=-0.4), None),
        (point(10, -0.3), summary(-0.3, 0.04, z_end=0.2), None),
        (point(10, -0.2), summary(-0.2, 0.05, z_end=0.0), None)])
    build_report(out)
    rows, _ = tables(out / "table1.md")
    assert "off the wave" not in rows["-0.4"][0] and "off the wave" not in rows["-0.2"][0]
    assert rows["-0.3"][0].startswith("0.04 (off the wave)")
    settings, _ = comparison(out)
    assert settings["sigma=10"]["lost"] == "1/3" and settings["sigma=10"]["mean"] == "0.04*"


def test_a_board_is_lost_if_its_run_stopped_early_or_if_it_ended_off_the_wave(tmp_path):
    """Either alone loses the board: of sigma=10's three runs, one stopped early at 4 s with
    the board still in the water's region, one completed with the board off the wave, one
    completed on the wave; 2 of 3 lost, and its mean marked *. sigma=20 lost none."""
    out = write_sweep(tmp_path / "out", [
        (point(10, -0.4), summary(-0.4, 0.03), None),
        (point(10, -0.3), summary(-0.3, 0.03, status="diverged", stopped=4.0, z_end=-0.5),
         None),
        (point(10, -0.2), summary(-0.2, 0.03, z_end=0.2), None),
        (point(20, -0.4), summary(-0.4, 0.05), None),
        (point(20, -0.3), summary(-0.3, 0.05), None),
        (point(20, -0.2), summary(-0.2, 0.05), None)])
    build_report(out)
    settings, best = comparison(out)
    assert settings["sigma=10"]["lost"] == "2/3" and settings["sigma=10"]["mean"] == "0.03*"
    assert settings["sigma=20"]["lost"] == "0/3" and settings["sigma=20"]["mean"] == "0.05"
    assert best == ["sigma=20"]  # it lost fewer


def test_a_setting_with_a_target_not_yet_run_has_no_mean_and_cannot_be_best(tmp_path):
    """sigma=5's run at -0.3 has not run (its point in sweep.json, no folder): its mean is
    none, not the 0.01 of the one target that ran, and the best is sigma=10 (mean 0.03),
    whose every target ran."""
    out = write_sweep(tmp_path / "out", [
        (point(5, -0.4), summary(-0.4, 0.01), None),
        (point(5, -0.3), None, None),
        (point(10, -0.4), summary(-0.4, 0.03), None),
        (point(10, -0.3), summary(-0.3, 0.03), None)])
    build_report(out)
    settings, best = comparison(out)
    assert settings["sigma=5"]["mean"] == "—"
    assert settings["sigma=5"]["lost"] == "0/1 (1 not run)"
    assert best == ["sigma=10"]


def test_index_html_shows_a_row_for_every_run_and_the_tables_of_the_report(tmp_path):
    """index.html's table of runs.csv has one row per run, the first one included (each run's
    wall time is its own), and the page carries comparison.md's and table1.md's sections."""
    runs = []
    for k, target in enumerate((-0.4, -0.3, -0.2)):
        s = summary(target, 0.03)
        s["wall_time_s"] = 101.0 + k
        runs.append((point(10, target), s, None))
    out = write_sweep(tmp_path / "out", runs)
    build_report(out)
    page = (out / "index.html").read_text(encoding="utf-8")
    every_run = page[page.index("Every run ("):]
    body = every_run[every_run.index("<tbody>"):every_run.index("</tbody>")]
    assert body.count("<tr>") == 3
    assert all(f"<td>{101 + k}</td>" in body for k in range(3))
    assert '<section id="comparison">' in page and '<section id="table1">' in page
    assert "Controllers compared over the targets" in page
    assert re.search(r"<td><strong>best</strong> sigma=10</td>", page)


def test_a_sweep_over_h_gets_its_error_against_run_time(tmp_path):
    """Three resolutions at three targets, each run's Z(t) the reference's plus C h^2 (and
    |Z - Z~| = 0.01 + h before t = 3 s, h after): the discretisation error against the finest
    (h = 0.01) is C (h^2 - 0.01^2), so the observed order between h = 0.04 and 0.02 is
    log((16 - 1) / (4 - 1)) / log 2 = 2.32; the settled error is h; wall time per simulated
    second is the median of the runs, one of them slowed tenfold; resolution.png is drawn and
    the page shows it."""
    import csv
    import math

    from surfview.sweeps.report import load_runs
    from surfview.sweeps.resolution import resolution_table

    c, hs, targets = 50.0, (0.04, 0.02, 0.01), (-0.4, -0.3, -0.2)
    out = tmp_path / "sweep"
    (out / "runs").mkdir(parents=True)
    points = [{"physics.h": h, TARGET: z} for h in hs for z in targets]
    (out / "sweep.json").write_text(json.dumps({"scene": "surf", "fixed": [], "points": points,
                                                "name": "resolution", "baseline": None}))
    for k, p in enumerate(points):
        h, z_target = p["physics.h"], p[TARGET]
        folder = out / "runs" / run_id(p)
        folder.mkdir()
        wall = 10.0 * h ** -2 * (10.0 if k == 0 else 1.0) * 1e-3  # the first run slowed
        run_summary = summary(z_target, 0.01 + h)
        run_summary.update({"wall_time_s": wall * 11.0, "relaxation": {"duration": 1.0},
                            "particles": {"total": int(1.0 / h**2)},
                            "time_step": {"dt": h / 40.0}})
        (folder / "summary.json").write_text(json.dumps(run_summary))
        with open(folder / "timeseries.csv", "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["t", "z", "abs_error"])
            for i in range(101):
                t = 0.1 * i
                writer.writerow([t, z_target + math.sin(t) + c * h * h,
                                 0.01 + h if t < 3.0 else h])
    rows = {r["h"]: r for r in resolution_table(load_runs(out)[1])}
    assert list(rows) == [0.04, 0.02, 0.01]
    for h in (0.04, 0.02):
        assert rows[h]["discretisation_error"] == pytest.approx(c * (h * h - 1e-4), rel=1e-9)
        assert rows[h]["error_settled"] == pytest.approx(h)
        assert rows[h]["error"] == pytest.approx(0.01 + h)
    assert math.isnan(rows[0.01]["discretisation_error"])
    assert rows[0.04]["order"] == pytest.approx(math.log(15 / 3) / math.log(2), rel=1e-9)
    assert rows[0.04]["wall_per_sim_s"] == pytest.approx(10.0 * 0.04 ** -2 * 1e-3)  # median
    assert rows[0.02]["particles"] == 2500 and rows[0.02]["dt"] == pytest.approx(0.0005)
    files = build_report(out)
    assert out / "resolution.png" in files and (out / "resolution.png").stat().st_size > 5000
    assert "resolution.png" in (out / "index.html").read_text()
    with open(out / "resolution.csv") as fh:
        assert [row["h"] for row in csv.DictReader(fh)] == ["0.04", "0.02", "0.01"]


def test_a_sweep_not_over_h_has_no_resolution_figure(tmp_path):
    out = write_sweep(tmp_path / "sweep", [(point(10, -0.4), summary(-0.4, 0.01), None)])
    build_report(out)
    assert not (out / "resolution.png").exists()

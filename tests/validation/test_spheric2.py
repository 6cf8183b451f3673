"""SPHERIC Test 2 at a coarse resolution, through the CLI: the first 0.6 s, up to the first
impact on the box (15 particles over the column at the scene's h = 1.6 dx; the spec's 30 are
in sweeps/spheric2-resolution.yaml and README)."""

import json

import numpy as np
import pytest

from surfview.record.outputs import read_timeseries
from surfview.validation import spheric2

COARSE_DX = 0.55 / 15
COARSE_H = 1.6 * COARSE_DX  # the scene's smoothing ratio


# the run starts in the background when the tests are collected (conftest.py)
FIRST_IMPACT = pytest.mark.background(
    "spheric2-coarse-0.6s", "surfview", "run", "spheric2", "--set", f"physics.h={COARSE_H}",
    "--duration", "0.6", "--out", "{out}", "--no-record", "--quiet", "--threads", "1",
    cost=60)


@pytest.fixture
def first_impact(background):
    done = background("spheric2-coarse-0.6s")
    assert done.returncode == 0, done.stderr
    summary = json.loads((done.out / "summary.json").read_text())
    return summary, *read_timeseries(done.out / "timeseries.csv"), done.out


@FIRST_IMPACT
def test_every_probe_is_a_column_named_as_the_benchmark_names_it(first_impact):
    summary, t, series, _ = first_impact
    assert summary["status"] == "completed"
    assert set(spheric2.PRESSURES + spheric2.HEIGHTS) <= set(series)
    # the experiment's 1 kHz, each sample taken at the first step past its time
    assert abs((t[-1] - t[0]) / (len(t) - 1) - 0.001) < 5e-5


@FIRST_IMPACT
def test_at_the_release_the_heights_are_the_column_s_and_the_dry_bed_s(first_impact):
    _, t, series, _ = first_impact
    assert t[0] == 0.0
    assert abs(series["H4"][0] - 0.55) < COARSE_H  # in the reservoir
    for name in ("H1", "H2", "H3"):
        assert series[name][0] == 0.0  # the dry bed in front of the door
    for name in spheric2.PRESSURES:
        assert np.isnan(series[name][0])  # no water within the kernel's reach of the box


@FIRST_IMPACT
def test_the_first_impact_on_p1(first_impact):
    """The front reaches the box and P1 passes 2 kPa within 60 ms of the experiment's 0.394 s
    (44 ms late at this resolution, docs/smoothing-ratio.md); before that the box is dry, and the
    reservoir has drained as the experiment's H4 says."""
    summary, t, series, _ = first_impact
    figures = summary["scene_figures"]
    assert abs(figures["P1_arrival_s"] - figures["P1_arrival_experiment_s"]) < 0.06
    assert np.all(np.isnan(series["P1"][t < 0.3]))
    exp = spheric2.experiment()
    assert abs(series["H4"][-1] - np.interp(t[-1], exp["t"], exp["H4"])) < 0.03


@FIRST_IMPACT
def test_report_on_the_run_writes_the_table_and_the_plots(first_impact, cli):
    """`surfview report DIR` on one run: the table row as summary.json's figures say, the two
    plots of the probes against the experiment."""
    summary, _, _, out = first_impact
    proc = cli("report", str(out))
    assert proc.returncode == 0, proc.stderr
    table = (out / "spheric2.md").read_text()
    row = [line for line in table.splitlines() if line.startswith("| 15 |")]
    assert len(row) == 1
    assert f"{summary['scene_figures']['P1_arrival_s']:.3f}" in row[0]
    for name in ("pressure", "heights"):
        assert (out / f"spheric2-{name}.png").stat().st_size > 10_000


def test_report_refuses_a_run_that_has_no_experiment(tmp_path, cli):
    (tmp_path / "summary.json").write_text(json.dumps({"parameters": {"observe": {}}}))
    proc = cli("report", str(tmp_path))
    assert proc.returncode == 2
    assert "observe.experiment: spheric2" in proc.stderr

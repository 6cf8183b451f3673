"""The surfing scenes as the paper describes them: without the controller the board drifts away
(the paper's Fig. 6); with it and sigma = 10 it holds its target (Fig. 7)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from conftest import run_cli


def test_without_the_controller_the_board_drifts_away(tmp_path):
    out = run_cli("run", "surf-free", "--duration", "4", "--no-record", "--quiet",
                  "--out", str(tmp_path))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] in ("completed", "body_left_domain"), out.stderr
    figures = summary["scene_figures"]
    assert summary["status"] == "body_left_domain" or figures["max_distance_from_start"] > 0.3



def test_with_the_controller_the_board_holds_its_target_and_the_sheet_its_water(tmp_path):
    """sigma = 10, Z~ = -0.4 (the start): 10 s on the wave with mean |Z - Z~| under the paper's
    best 0.05 m, and the particle count after the relaxation within 5 % all along (inflow and
    outflow balance)."""
    out = run_cli("run", "surf", "--no-record", "--quiet", "--out", str(tmp_path))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "completed", out.stderr
    assert summary["sim_time"] == pytest.approx(10.0)
    assert summary["parameters"]["controller"]["sigma"] == 10.0
    assert summary["scene_figures"]["mean_abs_error"] <= 0.05
    with open(tmp_path / "timeseries.csv") as fh:
        counts = np.array([float(r["particles"]) for r in csv.DictReader(fh)])
    assert counts[0] == summary["relaxation"]["particles_at_release"]
    assert np.abs(counts / counts[0] - 1).max() < 0.05

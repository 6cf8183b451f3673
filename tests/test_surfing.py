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
    best 0.05 m, and the fluid alone (the 8,500 walls would hide a loss) within 6 % of its
    count at release all along, with no drift once the sheet has settled round the released
    board (measured: -0.4 % .. +4.8 % of 4,586, the 2-s means from 2 s on within 0.3 %)."""
    out = run_cli("run", "surf", "--no-record", "--quiet", "--out", str(tmp_path))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "completed", out.stderr
    assert summary["sim_time"] == pytest.approx(10.0)
    assert summary["parameters"]["controller"]["sigma"] == 10.0
    assert summary["scene_figures"]["mean_abs_error"] <= 0.05
    with open(tmp_path / "timeseries.csv") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["t"]) for r in rows])
    fluid = np.array([float(r["fluid_particles"]) for r in rows])[t >= 0]
    t = t[t >= 0]
    assert fluid[0] == summary["relaxation"]["fluid_at_release"]
    assert np.abs(fluid / fluid[0] - 1).max() < 0.06
    windows = [fluid[(t >= a) & (t < a + 2)].mean() for a in (2, 4, 6, 8)]
    assert (max(windows) - min(windows)) / fluid[0] < 0.01

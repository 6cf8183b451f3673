"""The surfing scenes as the paper describes them: without the controller the board drifts away
(the paper's Fig. 6); with it and sigma = 10 it holds its target (Fig. 7).

Each is a ``surfview run`` at the paper's resolution, minutes of one core: the three start in
the background when the tests are collected, on one numba thread each, and run on the cores the
rest of the suite leaves idle (``background`` in conftest.py).
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

# cost: seconds of one core (1 s of relaxation and the run at 8 ms a step)
QUIET = ("--no-record", "--quiet", "--threads", "1", "--out", "{out}")
FREE = pytest.mark.background("surf-free", "surfview", "run", "surf-free", "--duration", "4",
                              *QUIET, cost=60)  # the board is lost at about 2.8 s
HELD = pytest.mark.background("surf", "surfview", "run", "surf", *QUIET, cost=180)
PRINTED = pytest.mark.background(
    "surf-printed", "surfview", "run", "surf", "--duration", "5", *QUIET,
    "--set", "controller.z_target=-0.2", "--set", "controller.mu=5",
    "--set", "controller.theta_target=-0.07", "--set", "controller.sigma=10", cost=100)


def finished(background, name: str) -> tuple[dict, list[dict]]:
    """The run's summary.json and timeseries.csv rows."""
    done = background(name)
    summary = json.loads((done.out / "summary.json").read_text())
    assert summary["status"] in ("completed", "body_left_domain"), done.stderr
    with open(done.out / "timeseries.csv") as fh:
        return summary, list(csv.DictReader(fh))


@FREE
def test_without_the_controller_the_board_drifts_away(background):
    summary, _ = finished(background, "surf-free")
    figures = summary["scene_figures"]
    assert summary["status"] == "body_left_domain" or figures["max_distance_from_start"] > 0.3


@HELD
def test_with_the_controller_the_board_holds_its_target_and_the_sheet_its_water(background):
    """sigma = 10, Z~ = -0.4 (the start): 10 s on the wave with mean |Z - Z~| under the paper's
    best 0.05 m, and the fluid alone (the 8,500 walls would hide a loss) within 6 % of its
    count at release all along, with no drift once the sheet has settled round the released
    board (measured: -0.4 % .. +4.8 % of 4,586, the 2-s means from 2 s on within 0.3 %)."""
    summary, rows = finished(background, "surf")
    assert summary["status"] == "completed"
    assert summary["sim_time"] == pytest.approx(10.0)
    assert summary["parameters"]["controller"]["sigma"] == 10.0
    assert summary["scene_figures"]["mean_abs_error"] <= 0.05
    t = np.array([float(r["t"]) for r in rows])
    fluid = np.array([float(r["fluid_particles"]) for r in rows])[t >= 0]
    t = t[t >= 0]
    assert fluid[0] == summary["relaxation"]["fluid_at_release"]
    assert np.abs(fluid / fluid[0] - 1).max() < 0.06
    windows = [fluid[(t >= a) & (t < a + 2)].mean() for a in (2, 4, 6, 8)]
    assert (max(windows) - min(windows)) / fluid[0] < 0.01


@PRINTED
def test_the_papers_printed_controller_set_holds_the_board(background):
    """The paper's Fig. 7 set as printed, on the nose-upstream convention: Z~ = -0.2, mu = 5,
    theta~ = -0.07, sigma = 10, 5 s (settled from 3 s on). The board stays on the wave and
    settles near its target (it was lost at 1.85 s when the nose was the downstream end). The
    paper's controller has no integral term: it settles where a (Z - Z~) = 12 (theta - theta~),
    so a trim theta~ 0.04 rad more nose-up than the pitch at which this sheet holds the board
    (about -0.03) leaves the board about 0.05 m downstream of Z~ (measured over 5 s: mean
    |Z - Z~| = 0.055 m, z = -0.150 m from 3 s on, 0.002 m from the offset theta says; over
    7 s, 0.054 m and -0.148 m from 4 s on; over 10 s, 0.053 m and -0.149 m). The bound is that
    offset, not the paper's 0.05 m, which its own trim met."""
    summary, rows = finished(background, "surf-printed")
    assert summary["status"] == "completed"
    assert summary["sim_time"] == pytest.approx(5.0)
    figures = summary["scene_figures"]
    assert figures["mean_abs_error"] <= 0.06
    t = np.array([float(r["t"]) for r in rows])
    z = np.array([float(r["z"]) for r in rows])
    theta = np.array([float(r["theta_target"]) for r in rows])
    late = t >= 3
    # settled downstream of the target by the controller's own steady-state offset
    offset = z[late].mean() + 0.2
    assert 0.0 < offset < 0.07
    assert offset == pytest.approx(12 * (theta[late].mean() + 0.07) / (60 / 5), abs=0.01)

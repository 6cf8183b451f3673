"""Physics against physics: hydrostatics in a tank and the dam break against Martin & Moyce.

Both run through the CLI in a subprocess, as a user would, and read the outputs back.
"""

import csv
import json

import numpy as np
import pytest


def read_series(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


# the runs start in the background when the tests are collected (conftest.py)
QUIET = ("--out", "{out}", "--no-record", "--quiet", "--threads", "1")
STILL_TANK = pytest.mark.background("still-tank-2.5s", "surfview", "run", "still-tank",
                                    "--duration", "2.5", *QUIET, cost=25)
DAMBREAK = pytest.mark.background("dambreak-0.32s", "surfview", "run", "dambreak", "--duration",
                                  "0.32", *QUIET, cost=10)
RIEMANN = ("--set", "physics.scheme=riemann")
STILL_TANK_RIEMANN = pytest.mark.background("still-tank-riemann-2.5s", "surfview", "run",
                                            "still-tank", "--duration", "2.5", *RIEMANN,
                                            *QUIET, cost=25)
DAMBREAK_RIEMANN = pytest.mark.background("dambreak-riemann-0.32s", "surfview", "run",
                                          "dambreak", "--duration", "0.32", *RIEMANN, *QUIET,
                                          cost=25)


@pytest.fixture
def still_tank(background):
    done = background("still-tank-2.5s")
    assert done.returncode == 0, done.stderr
    return (json.loads((done.out / "summary.json").read_text()),
            read_series(done.out / "timeseries.csv"))


@pytest.mark.slow
@STILL_TANK
def test_hydrostatic_pressure_within_3_percent(still_tank):
    """p = rho0 g (H - y) at probes 0.05-0.2 m deep in the middle of the tank, away from the
    walls, averaged over the last quarter of a 2.5 s run at the paper's dt."""
    summary, _ = still_tank
    figures = summary["scene_figures"]
    assert summary["status"] == "completed"
    for probe in figures["pressure_probes"]:
        assert probe["relative_error"] < 0.03, probe


@pytest.mark.slow
@STILL_TANK
def test_the_probes_on_the_tank_s_walls_and_its_height_probe(still_tank):
    """A probe on the floor and one on the side wall, sampled h out into the water and carried
    back by rho0 g h, within 3 % of rho0 g d; the height probe within one spacing (0.02 m) of H
    at every sample."""
    summary, series = still_tank
    probes = {p["name"]: p for p in summary["scene_figures"]["pressure_probes"]}
    for name in ("p_floor", "p_wall"):
        assert probes[name]["relative_error"] < 0.03, probes[name]
    assert np.abs(series["surface"] - 0.3).max() < 0.02


@pytest.mark.slow
@STILL_TANK
def test_still_tank_stays_still(still_tank):
    """The lattice relaxes near the walls once (speeds stay under 6 % of sqrt(g H)) and the
    motion then decays: the semi-implicit Euler does not pump energy into still water."""
    _, series = still_tank
    scale = np.sqrt(9.81 * 0.3)
    assert series["max_speed"].max() < 0.06 * scale
    ke = series["kinetic_energy"]
    late = series["t"] > series["t"][-1] - 0.5
    assert ke[late].mean() < 0.1 * ke.max()


@pytest.fixture
def dambreak(background):
    done = background("dambreak-0.32s")
    assert done.returncode == 0, done.stderr
    return json.loads((done.out / "summary.json").read_text())


@pytest.mark.slow
@DAMBREAK
def test_dambreak_front_against_martin_moyce(dambreak):
    """Front x/a against the experiment at h = 0.02 (a = 10 h) and the paper's dt.

    Taken as is, the simulated front leads the experiment by 11 %, 13.5 %, 10.1 % and 6.8 % at
    T = 0.83, 1.22, 2.0 and 2.55 (README; each within a percentage point here): the simulation
    releases the column at once, the experiment's gate did not. Shifted by the best release
    delay (T = 0.2, i.e. 20 ms), the front is within 1.5 % at every point up to T = 3: the
    speed of the surge is right."""
    figures = dambreak["scene_figures"]
    assert figures["column_width"] == pytest.approx(0.2)
    points = figures["front_vs_martin_moyce"]
    assert [p["T"] for p in points] == [0.832, 1.219, 1.997, 2.547]
    readme = {0.832: 0.11, 1.219: 0.135, 1.997: 0.101, 2.547: 0.068}
    for p in points:
        assert p["Z_simulated"] > p["Z_experiment"]  # an instantaneous release leads
        assert p["relative_error"] == pytest.approx(readme[p["T"]], abs=0.01), p
    assert figures["front_release_delay_T"] == pytest.approx(0.2, abs=0.05)
    assert figures["front_max_relative_error_after_delay"] < 0.016  # README's 1.5 %


@pytest.mark.slow
@STILL_TANK_RIEMANN
def test_the_riemann_scheme_holds_a_still_tank_hydrostatic(background):
    """The Riemann scheme (its mirrored walls, its pressure diffusion on the departure from
    hydrostatic) in the same tank, 2.5 s: every probe within 3 % of rho0 g d (1.3 % at most
    when measured) and the surface within a spacing. The low-dissipation scheme damps the
    lattice's first settling near the walls more slowly than the artificial viscosity does
    (0.23 m/s at most, measured, against the present scheme's 6 % of sqrt(g H)); it decays."""
    done = background("still-tank-riemann-2.5s")
    assert done.returncode == 0, done.stderr
    summary = json.loads((done.out / "summary.json").read_text())
    assert summary["parameters"]["physics"]["scheme"] == "riemann"
    for probe in summary["scene_figures"]["pressure_probes"]:
        assert probe["relative_error"] < 0.03, probe
    series = read_series(done.out / "timeseries.csv")
    assert series["max_speed"].max() < 0.15 * np.sqrt(9.81 * 0.3)
    assert np.abs(series["surface"] - 0.3).max() < 0.02
    ke = series["kinetic_energy"]
    assert ke[series["t"] > series["t"][-1] - 0.5].mean() < 0.35 * ke.max()


@pytest.mark.slow
@DAMBREAK_RIEMANN
def test_the_riemann_scheme_s_dam_break_against_martin_moyce(background):
    """The Riemann scheme's front, released at once, leads the experiment as the present
    scheme's does (16 % at most against 13.5 %, docs/validation.md: its free-slip bed holds
    the front back less) and after the gate's delay (T = 0.235) lies within 2 % of it at
    every point up to T = 3 (0.9 % measured)."""
    done = background("dambreak-riemann-0.32s")
    assert done.returncode == 0, done.stderr
    figures = json.loads((done.out / "summary.json").read_text())["scene_figures"]
    points = figures["front_vs_martin_moyce"]
    assert all(p["Z_simulated"] > p["Z_experiment"] for p in points)
    assert figures["front_max_relative_error_T_le_3"] < 0.17
    assert figures["front_release_delay_T"] == pytest.approx(0.235, abs=0.05)
    assert figures["front_max_relative_error_after_delay"] < 0.02

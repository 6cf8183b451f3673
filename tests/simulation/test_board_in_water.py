"""The board in water: Archimedes' buoyancy with each coupling, and the floating draft."""

import json

import numpy as np
import pytest

from surfview.scene.loader import load_scene
from surfview.simulation.simulation import Simulation

HELD_BOX = [
    "board.size=[0.16, 0.08, 0.16]",
    "board.center=[0.15, 0.1, 0.3]",
    "board.density=100",
    "relaxation.duration=0.8",
    "relaxation.hold=fixed",
]


def held_buoyancy(coupling: str) -> tuple[float, float]:
    """Mean vertical fluid force on a box held at mid-depth, over 0.4-0.8 s, and rho0 V g."""
    sim = Simulation(load_scene("floating-board", HELD_BOX + [f"board.coupling={coupling}"]))
    forces = []
    while sim.time < -1e-9:
        sim.step()
        if sim.time > -0.4:
            forces.append(sim.board.fluid_force()[0][1])
    n = len(sim.board.body.local)
    archimedes = 1000.0 * n * 0.02**3 * 9.81
    return float(np.mean(forces)), archimedes


@pytest.mark.slow
def test_held_submerged_box_feels_archimedes_with_the_momentum_coupling():
    """A box 8 x 4 x 8 particles at mid-depth; the excess is a surface effect of the particle
    boundary (README: 1.1 % here, 6 % for a box only 3 particles thick)."""
    force, archimedes = held_buoyancy("momentum")
    assert force == pytest.approx(archimedes, rel=0.03)


@pytest.mark.slow
def test_paper_coupling_feels_measurably_less():
    """Eq. 20 literally: the board gets rho_b h^3 of each neighbour's pressure term, about a
    tenth of the reaction at rho_b = 100."""
    force, archimedes = held_buoyancy("paper")
    assert 0.03 * archimedes < force < 0.3 * archimedes


@pytest.mark.slow
@pytest.mark.background("free-box-500", "surfview", "run", "floating-board", "--set",
                        "board.density=500", "--set", "board.center=[0.15, 0.2, 0.3]",
                        "--duration", "1.5", "--out", "{out}", "--no-record", "--quiet",
                        "--threads", "1", cost=20)
def test_free_box_of_density_500_settles_at_half_its_thickness(background):
    """(The run starts in the background when the tests are collected: conftest.py.)"""
    proc = background("free-box-500")
    assert proc.returncode == 0, proc.stderr
    figures = json.loads((proc.out / "summary.json").read_text())["scene_figures"]
    assert figures["draft_archimedes"] == pytest.approx(0.02)
    # README: 16.7 mm for 20 mm; a quarter of a particle spacing
    assert abs(figures["draft"] - figures["draft_archimedes"]) < 0.005

"""physics.smoothing_ratio = h / dx: the lattice, the masses, the walls, the inflow buffer and the
board follow the spacing dx = h / ratio, the kernel keeps its support 2h, and water at rest on
that lattice is still hydrostatic."""

import json

import numpy as np
import pytest
from helpers.reference import kernel_values

from surfview.physics.neighbours import NeighbourGrid
from surfview.physics.particles import BODY, FLUID, GHOST, WALL
from surfview.scene.build import build_particles, fluid_constants
from surfview.scene.loader import load_scene
from surfview.simulation.simulation import Simulation
from surfview.simulation.stability import lattice_neighbours

H = 0.02


@pytest.mark.parametrize("ratio", [1.0, 1.3, 1.6, 2.0])
def test_the_lattice_sum_of_the_kernel_is_one_at_every_ratio(ratio):
    """sum_j W(r_ij, h) dx^3 over a full lattice of spacing dx = h / ratio: the particle
    estimate of the kernel's unit integral, within 1 % (closer as the ratio grows)."""
    dx = H / ratio
    k = np.arange(-6, 7)
    x, y, z = np.meshgrid(k, k, k, indexing="ij")
    r = np.sqrt(x**2 + y**2 + z**2).ravel() * dx
    assert kernel_values(r, H).sum() * dx**3 == pytest.approx(1.0, abs=0.01)
    assert int((r[r > 0] < 2 * H - 1e-12).sum()) == lattice_neighbours(ratio)


def test_lattice_neighbours_at_the_paper_s_spacing_and_beyond():
    """Inside 2h on the paper's lattice: the 6 faces, 12 edges and 8 corners of the cube around
    a particle (r^2 = 1, 2, 3 spacings^2); the count grows as about (4/3) pi (2 ratio)^3."""
    assert lattice_neighbours(1.0) == 26
    for ratio in (1.3, 1.6, 2.0):
        volume = 4.0 / 3.0 * np.pi * (2.0 * ratio) ** 3
        assert lattice_neighbours(ratio) == pytest.approx(volume, rel=0.15)


@pytest.mark.parametrize("ratio", [1.0, 1.3, 1.6])
def test_water_and_walls_sit_on_the_spacing_h_over_ratio(ratio):
    """The dam break's column and tank at h = 0.02 m: the column holds round(side / dx)
    particles a side, each of mass rho0 dx^3, its nearest neighbours dx apart; the floor is at
    least ceil(2 ratio) layers deep, so the kernel of a particle on the floor is full of wall."""
    config = load_scene("dambreak", [f"physics.smoothing_ratio={ratio}"])
    dx = H / ratio
    state = build_particles(config)
    fluid = state.kind == FLUID
    block = config.fluid[0]
    sides = np.round((np.asarray(block.max) - np.asarray(block.min)) / dx)
    assert fluid.sum() == int(np.prod(sides))
    assert np.allclose(state.mass, config.physics.rho0 * dx**3)
    column = state.pos[fluid]
    gaps = np.diff(np.unique(np.round(column[:, 1], 9)))
    assert np.allclose(gaps, dx)
    floor_y = config.walls[0].min[1]
    wall = state.pos[state.kind == WALL]
    under = np.unique(np.round(wall[wall[:, 1] < floor_y, 1], 9))
    assert len(under) == max(config.walls[0].layers, int(np.ceil(2 * ratio - 1e-9)))
    assert np.allclose(np.diff(under), dx)  # the walls on the fluid's lattice
    assert floor_y - under.max() == pytest.approx(0.5 * dx)
    lowest_fluid = column[:, 1].min()
    assert lowest_fluid - under.min() >= 2 * H - 1e-9  # the whole support is wall


def test_the_kernel_and_the_step_keep_h():
    """The ratio moves the particles, not the kernel: the fluid's constants carry h (and a
    shift limit of 0.1 dx), the neighbour search lists the lattice's neighbours within 2h for
    a particle inside the column, and the scene's fixed step stays (its Courant limit is
    h's)."""
    ratio = 1.6
    config = load_scene("dambreak", [f"physics.smoothing_ratio={ratio}"])
    assert fluid_constants(config).h == H
    # the largest shift of a step is a tenth of the spacing, not of h (DualSPHysics' 0.1 dx)
    assert fluid_constants(config).shift_limit == pytest.approx(0.1 * H / ratio, rel=1e-12)
    assert config.time.dt == load_scene("dambreak").time.dt
    state = build_particles(config)
    fluid = state.kind == FLUID
    grid = NeighbourGrid(state.pos.min(axis=0), state.pos.max(axis=0), H, state.n)
    grid.build(state.pos, state.kind)
    centre = np.asarray(config.fluid[0].min) + 0.5 * (np.asarray(config.fluid[0].max)
                                                      - np.asarray(config.fluid[0].min))
    inner = np.flatnonzero(fluid)[np.argmin(((state.pos[fluid] - centre) ** 2).sum(axis=1))]
    slot = int(np.flatnonzero(grid.order == inner)[0])
    partners = grid.pairs[slot, :grid.count[slot]]
    # the slot lists each pair once (half the pairs), so count from both ends
    listed = set(partners.tolist())
    for other in range(state.n):
        row = grid.pairs[other, :grid.count[other]]
        if inner in row:
            listed.add(int(grid.order[other]))
    close = np.flatnonzero(((state.pos - state.pos[inner]) ** 2).sum(axis=1) < (2 * H) ** 2)
    assert listed == set(close.tolist()) - {inner}
    assert len(listed) == lattice_neighbours(ratio)


def test_the_inflow_buffer_and_the_board_follow_the_ratio():
    """surf at h = 0.04 m and h/dx = 1.3: the inflow's ghost buffer is ceil(2 ratio) + 1 layers
    dx apart, deeper than the support 2h; the board holds round(side / dx) particles a side, of
    mass board.density dx^3 each."""
    ratio = 1.3
    config = load_scene("surf", ["physics.h=0.04", f"physics.smoothing_ratio={ratio}"])
    dx = 0.04 / ratio
    sim = Simulation(config)
    s = sim.state
    ghosts = s.pos[s.kind == GHOST]
    layers = np.unique(np.round(ghosts[:, 2], 9))
    assert len(layers) == 4
    assert np.allclose(np.diff(layers), dx)
    assert config.inflow.z - layers.min() >= 2 * 0.04
    board = s.kind == BODY
    assert board.sum() == int(np.prod(np.round(np.asarray(config.board.size) / dx)))
    assert sim.board.body.particle_total == pytest.approx(config.board.density * dx**3
                                                          * board.sum())


def test_check_reports_the_ratio_and_the_neighbours(cli):
    paper = cli("check", "dambreak")
    assert paper.returncode == 0, paper.stderr
    assert "h/dx = 1 (the paper's choice)" in paper.stdout
    assert "26 neighbours" in paper.stdout
    wide = cli("check", "dambreak", "--set", "physics.smoothing_ratio=1.3")
    assert wide.returncode == 0, wide.stderr
    assert "h/dx = 1.3" in wide.stdout and "80 neighbours" in wide.stdout
    assert "particles 0.01538 m apart" in wide.stdout
    # the count follows: (1/1.3)^3 more particles in the same column (2000 at 1.0)
    assert "4394 fluid" in wide.stdout
    refused = cli("check", "dambreak", "--set", "physics.smoothing_ratio=0.8")
    assert refused.returncode == 2
    assert "physics.smoothing_ratio = 0.8" in refused.stderr


@pytest.mark.slow
@pytest.mark.background("still-tank-ratio-1.3", "surfview", "run", "still-tank", "--set",
                        "physics.h=0.0325", "--set", "physics.smoothing_ratio=1.3",
                        "--duration", "1.0", "--out", "{out}", "--no-record", "--quiet",
                        "--threads", "1", cost=10)
def test_water_at_rest_is_hydrostatic_at_ratio_1_3(background):
    """The still tank on a 0.025-m lattice (it fits the tank: 16 x 12 x 8 particles) with
    h = 1.3 dx: p = rho0 g (H - y) at every probe, in the water and on the floor and wall,
    within 3 % after 1 s (2.3 % at worst where measured; 1.3 % at h/dx = 1 on this lattice)."""
    done = background("still-tank-ratio-1.3")
    assert done.returncode == 0, done.stderr
    summary = json.loads((done.out / "summary.json").read_text())
    assert summary["status"] == "completed"
    probes = summary["scene_figures"]["pressure_probes"]
    assert len(probes) == 6
    for probe in probes:
        assert probe["relative_error"] < 0.03, probe

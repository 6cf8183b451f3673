"""The walls a scene names, as build_particles lays them: a tank is open at the top, a box is
closed on all six faces."""

import numpy as np
import pytest

from surfview.physics.particles import WALL
from surfview.scene.build import build_particles
from surfview.scene.loader import load_scene

DX = 0.02  # the default h at h/dx = 1
INNER = (5, 3, 4)  # the wetted space in spacings: 0.1 x 0.06 x 0.08 m


def walls_of(tmp_path, kind, layers):
    """The wall particles of a scene holding one wall of ``kind`` around the inner space
    0..INNER dx, ``layers`` thick, and nothing else."""
    hi = [n * DX for n in INNER]
    scene = tmp_path / f"{kind}.yaml"
    scene.write_text(f"""
scene: {{name: {kind}}}
domain: {{min: [-0.2, -0.2, -0.2], max: [0.3, 0.3, 0.3]}}
walls:
  - {{kind: {kind}, min: [0, 0, 0], max: {hi}, layers: {layers}}}
""")
    state = build_particles(load_scene(str(scene)))
    assert (state.kind == WALL).all()
    return state.pos


@pytest.mark.parametrize("layers", [2, 3])
def test_a_tank_s_walls_end_at_its_rim_and_leave_the_top_open(tmp_path, layers):
    """A tank of nx x ny x nz spacings inside, L layers thick: the lattice of the padded box
    (nx + 2L) x (ny + L) x (nz + 2L), padded below and on the four sides but not above, less
    the inner space, so (nx + 2L)(ny + L)(nz + 2L) - nx ny nz particles (300 for 5 x 3 x 4 and
    two layers); the highest lie half a spacing below the rim, as high as the highest water
    the tank holds, and none above it (a lid would put L layers over the rim)."""
    nx, ny, nz = INNER
    walls = walls_of(tmp_path, "tank", layers)
    assert len(walls) == (nx + 2 * layers) * (ny + layers) * (nz + 2 * layers) - nx * ny * nz
    rim = ny * DX
    assert walls[:, 1].max() == pytest.approx(rim - 0.5 * DX, abs=1e-12)
    assert walls[:, 1].min() == pytest.approx(-(layers - 0.5) * DX, abs=1e-12)
    inside = np.all((walls > 0) & (walls < [nx * DX, rim, nz * DX]), axis=1)
    assert not inside.any()  # and the wetted space is empty


def test_a_box_is_closed_on_all_six_faces(tmp_path):
    """The same space as a box: padded by L layers on every face, so
    (nx + 2L)(ny + 2L)(nz + 2L) - nx ny nz particles (444 for 5 x 3 x 4 and two layers), the
    lid's top layer (L - 1/2) spacings above the top, as far as the floor's lowest below."""
    nx, ny, nz = INNER
    layers = 2
    walls = walls_of(tmp_path, "box", layers)
    assert len(walls) == (nx + 2 * layers) * (ny + 2 * layers) * (nz + 2 * layers) - nx * ny * nz
    assert walls[:, 1].max() == pytest.approx(ny * DX + (layers - 0.5) * DX, abs=1e-12)
    assert walls[:, 1].min() == pytest.approx(-(layers - 0.5) * DX, abs=1e-12)


def _fluid_inside_a_solid(config, state):
    """Fluid particles that lie inside a solid of the scene, by each solid's own geometry:
    under a ramp's surface over its footprint, inside a slab's box, inside the board's box."""
    from surfview.physics.particles import FLUID
    from surfview.physics.rigid_body import quat_to_matrix
    from surfview.scene.build import board_orientation, ramp_surface

    fluid = state.pos[state.kind == FLUID]
    x, y, z = fluid.T
    bad = np.zeros(len(fluid), dtype=bool)
    for wall in config.walls:
        lo, hi = np.asarray(wall.min), np.asarray(wall.max)
        if wall.kind == "ramp":
            bad |= (x > lo[0]) & (x < hi[0]) & (z > lo[2]) & (z < hi[2]) & (
                y < ramp_surface(wall, z))
        elif wall.kind in ("slab", "solid"):
            bad |= np.all((fluid > lo) & (fluid < hi), axis=1)
    if config.board is not None:
        local = (fluid - config.board.center) @ quat_to_matrix(board_orientation(config))
        bad |= np.all(np.abs(local) < 0.5 * np.asarray(config.board.size), axis=1)
    return int(bad.sum())


@pytest.mark.parametrize("scene", ["surf", "surf-free", "surf-paper"])
@pytest.mark.parametrize("overrides", [[], ["physics.h=0.04"], ["physics.smoothing_ratio=1.3"]])
def test_no_fluid_of_the_surfing_scenes_starts_under_the_ramp_or_inside_a_wall(scene, overrides):
    """The block fills the channel 0.08 m deep over the whole rise; what lies under the ramp's
    surface (2,235 of its 3,600 lattice points at h = 0.02) is not built, at any spacing and
    smoothing ratio. The water left is the sheet over the bed: at the far end the ramp has
    risen 0.148 m, above the block's top, so no fluid starts there."""
    config = load_scene(scene, overrides)
    state = build_particles(config)
    assert _fluid_inside_a_solid(config, state) == 0
    fluid = state.pos[state.kind == 0]
    assert len(fluid) > 0
    assert fluid[:, 2].max() < -0.9 + 0.08 / np.tan(0.155)  # where the surface passes 0.08 m


def test_the_surf_block_loses_exactly_its_lattice_points_under_the_ramp():
    """At h = dx = 0.02 the block 0.3 x 0.08 x 1.2 m is 15 x 4 x 60 = 3,600 points; the ramp's
    surface y_s(z) = tan(0.155) (z + 0.9) on the rise covers a point (k + 1/2) dx high where
    y_s > that height, counted here column by column; the points left are those above it,
    less those within 3/4 dx of a bed or wall particle."""
    from surfview.physics.particles import lattice_axis
    from surfview.scene.build import fluid_inside_solids

    config = load_scene("surf")
    zs = lattice_axis(-1.1, 0.1, DX)
    ys = lattice_axis(0.0, 0.08, DX)
    surface = np.tan(0.155) * np.clip(zs + 0.9, 0.0, 0.95)
    under = sum(int((ys < s).sum()) for s in surface) * 15
    assert fluid_inside_solids(config) == [(0, "walls.0 (ramp)", under, 3600)]
    assert under == 2235


def _overlapping_scene(tmp_path):
    scene = tmp_path / "overlap.yaml"
    scene.write_text("""
scene: {name: overlap}
domain: {min: [-0.2, -0.2, -0.2], max: [0.6, 0.6, 0.6]}
fluid:
  - {min: [0, 0, 0], max: [0.2, 0.2, 0.2]}
walls:
  - {kind: tank, min: [0, 0, 0], max: [0.4, 0.4, 0.4]}
  - {kind: slab, min: [0.1, 0, 0], max: [0.2, 0.2, 0.2]}
board: {size: [0.06, 0.04, 0.06], center: [0.05, 0.1, 0.1], pitch: 0.3, rocker: 0.01}
""")
    return scene


def test_a_slab_and_the_board_take_their_room_from_a_block(tmp_path):
    """A 10 x 10 x 10 block whose far half (x > 0.1) a slab fills: 500 points inside it; the
    board, pitched and rockered, inside the other half, takes the points inside its box; no
    fluid particle is built inside either, and every board particle lies inside the board's
    own box (the test the build applies to the fluid)."""
    from surfview.physics.particles import BODY
    from surfview.scene.build import fluid_inside_solids, inside_board

    config = load_scene(str(_overlapping_scene(tmp_path)))
    overlaps = fluid_inside_solids(config)
    assert overlaps[0] == (0, "walls.1 (slab)", 500, 1000)
    assert overlaps[1][:2] == (0, "board") and overlaps[1][2] > 0
    state = build_particles(config)
    assert _fluid_inside_a_solid(config, state) == 0
    assert inside_board(config, state.pos[state.kind == BODY]).all()


def test_check_names_the_block_and_the_solid_it_overlaps(cli, tmp_path):
    proc = cli("check", str(_overlapping_scene(tmp_path)))
    assert proc.returncode == 0, proc.stderr
    assert ("note: fluid.0 overlaps walls.1 (slab): 500 of its 1,000 lattice points lie inside "
            "it and are left out") in proc.stdout
    assert "note: fluid.0 overlaps board:" in proc.stdout
    clean = cli("check", "dambreak")
    assert "overlaps" not in clean.stdout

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

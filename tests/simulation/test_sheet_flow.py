"""A supercritical sheet running up a ramp, as in the surfing scene, against Bernoulli: over a
smooth bed and without wall friction the head y_surface + v^2 / 2g is carried up the ramp, and
the sheet slows as v^2 = v_0^2 - 2 g (rise)."""

from __future__ import annotations

import numpy as np
import pytest

from surfview.physics.particles import FLUID
from surfview.scene.build import ramp_surface, wall_points
from surfview.scene.loader import load_scene
from surfview.simulation.simulation import Simulation

G = 9.81
SPEED = 2.5
DEPTH = 0.06
RISE_START, RISE_END, SLOPE = 0.3, 0.6, 0.2

SHEET = f"""
scene: {{name: sheet}}
physics: {{h: 0.02, sound_speed: 20.0, wall_viscosity: 0.0}}
time: {{stepping: fixed, dt: 0.0005}}
domain: {{min: [-0.1, -0.2, -0.2], max: [0.2, 0.5, 1.0]}}
fluid:
  - {{min: [0, 0, 0], max: [0.1, {DEPTH}, 0.3], velocity: [0, 0, {SPEED}]}}
walls:
  - {{kind: ramp, min: [-0.04, 0, -0.1], max: [0.14, 0, 0.9],
      rise_start: {RISE_START}, rise_end: {RISE_END}, slope: {SLOPE}}}
  - {{kind: slab, min: [-0.04, -0.04, -0.1], max: [0.0, 0.3, 0.9]}}
  - {{kind: slab, min: [0.1, -0.04, -0.1], max: [0.14, 0.3, 0.9]}}
inflow: {{z: 0.0, x: [0.0, 0.1], y: [0.0, {DEPTH}], speed: {SPEED}}}
free_boundary: {{min: [0.0, -0.1, 0.0], max: [0.1, 0.5, 0.8]}}
"""


def test_a_ramp_bed_is_smooth_and_keeps_the_lattice_on_its_flat_parts():
    config = load_scene("surf")
    ramp = next(w for w in config.walls if w.kind == "ramp")
    dx = config.physics.h
    points = wall_points(ramp, dx)
    depth_below_surface = ramp_surface(ramp, points[:, 2]) - points[:, 1]
    layers = np.round(depth_below_surface / dx - 0.5)
    assert set(layers) == set(range(ramp.layers))
    np.testing.assert_allclose(depth_below_surface, (layers + 0.5) * dx, atol=1e-12)
    # the top layer, column by column along the flow: no step higher than the slope makes
    top = points[layers == 0]
    top = top[np.argsort(top[:, 2])]
    one_row = top[np.isclose(top[:, 0], top[0, 0])]
    assert np.diff(one_row[:, 1]).max() <= dx * np.tan(ramp.slope) + 1e-12
    # before the rise, the bed is the fluid lattice's own grid, one spacing below the fluid
    flat = points[points[:, 2] < ramp.rise_start - dx]
    np.testing.assert_allclose(np.sort(np.unique(np.round(flat[:, 1], 12))),
                               ramp.max[1] - (np.arange(ramp.layers)[::-1] + 0.5) * dx)


WIDTH = 0.1


@pytest.fixture(scope="module")
def sheet_profile(tmp_path_factory):
    """Depth and mean speed along the flow, in 5-cm bins averaged over the last 0.3 s of 1.2 s.
    The depth is the bin's water volume (particles x dx^3) over its plan area: at three
    particles deep, the top particle's height would be too coarse a surface."""
    path = tmp_path_factory.mktemp("sheet") / "sheet.yaml"
    path.write_text(SHEET)
    config = load_scene(str(path))
    ramp = config.walls[0]
    dx = config.physics.h
    sim = Simulation(config)
    edges = np.arange(0.1, 0.76, 0.05)
    depth, speed = [], []
    while sim.time < 1.2:
        sim.step()
        if sim.time < 0.9:
            continue
        s = sim.stepper.state
        fluid = s.kind == FLUID
        cell = np.digitize(s.pos[fluid, 2], edges) - 1
        vz = s.vel[fluid, 2]
        counts = np.bincount(cell[cell >= 0], minlength=len(edges))[: len(edges) - 1]
        depth.append(counts * dx**3 / (WIDTH * np.diff(edges)))
        speed.append([vz[cell == i].mean() for i in range(len(edges) - 1)])
    centres = 0.5 * (edges[1:] + edges[:-1])
    return centres, ramp_surface(ramp, centres), np.mean(depth, axis=0), np.mean(speed, axis=0)


def test_the_sheet_keeps_its_head_up_a_smooth_ramp(sheet_profile):
    """The head bed + depth + v^2/2g on the flat top is the inflow's, within 5 %, and the sheet
    stays supercritical all the way. (Around the toe of the ramp the pressure field reaches
    a few depths upstream and the local head dips by up to 10 % at this resolution; it comes
    back on the slope.)"""
    centres, bed, depth, speed = sheet_profile
    head = bed + depth + speed**2 / (2 * G)
    inflow_head = DEPTH + SPEED**2 / (2 * G)
    on_top = centres > RISE_END + 0.03
    assert head[on_top].mean() == pytest.approx(inflow_head, rel=0.05), head
    # the water the inlet feeds passes every section: depth x speed is the inflow's flux
    np.testing.assert_allclose(depth * speed, DEPTH * SPEED, rtol=0.03)
    assert (speed / np.sqrt(G * depth) > 2.0).all()


def test_the_sheet_slows_up_the_ramp_as_bernoulli_says(sheet_profile):
    centres, bed, depth, speed = sheet_profile
    before = centres < RISE_START - 0.1
    on_top = centres > RISE_END + 0.03
    rise = np.tan(SLOPE) * (RISE_END - RISE_START)
    expected_top = np.sqrt(speed[before].mean() ** 2 - 2 * G * rise)
    assert speed[on_top].mean() == pytest.approx(expected_top, rel=0.03)
    assert speed[on_top].mean() < speed[before].mean() - 0.1

"""Invariants of the discrete equations: momentum of an isolated fluid."""

import numpy as np

from surfview.run.loop import Simulation
from surfview.scene.loader import load_scene


def test_total_momentum_conserved_without_gravity(tmp_path):
    """A blob of fluid with random velocities, no gravity and nothing to push against: the
    pairwise-antisymmetric pressure and viscous forces conserve total momentum to round-off."""
    scene = tmp_path / "blob.yaml"
    scene.write_text(
        "scene: {name: blob}\n"
        "physics: {gravity: [0, 0, 0], viscosity_alpha: 0.1, density_diffusion: fourtakas}\n"
        "domain: {min: [-0.5, -0.5, -0.5], max: [0.7, 0.7, 0.7]}\n"
        "fluid:\n  - {min: [0, 0, 0], max: [0.2, 0.2, 0.2], hydrostatic: false}\n"
    )
    sim = Simulation(load_scene(str(scene)))
    rng = np.random.default_rng(0)
    sim.state.vel[:] = rng.normal(0.0, 0.5, sim.state.vel.shape)
    p0 = (sim.state.mass[:, None] * sim.state.vel).sum(axis=0)
    scale = (sim.state.mass[:, None] * np.abs(sim.state.vel)).sum()
    for _ in range(200):
        sim.step()
    p1 = (sim.state.mass[:, None] * sim.state.vel).sum(axis=0)
    assert np.abs(p1 - p0).max() < 1e-12 * scale * 200
    assert np.abs(sim.state.vel).max() > 0.1  # the blob really moved


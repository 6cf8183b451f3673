"""Invariants of the discrete equations: momentum and angular momentum of an isolated fluid."""

import numpy as np
import pytest

from surfview.scene.loader import load_scene
from surfview.simulation.simulation import Simulation


@pytest.mark.parametrize("scheme", ["monaghan", "riemann"])
def test_total_momentum_and_angular_momentum_conserved_without_gravity(tmp_path, scheme):
    """A blob of fluid with random velocities, no gravity and nothing to push against. The
    pressure and viscous forces of a pair (or its Riemann problem's interface pressure) are
    equal, opposite and along r_ij, so the kick conserves P = sum m u and L = sum m x x u
    exactly; the drift x += dt u^{n+1} leaves L unchanged too (u x u = 0). Both hold to
    round-off over 200 steps, while the forces change every particle's velocity by far more
    than that."""
    scene = tmp_path / "blob.yaml"
    scene.write_text(
        "scene: {name: blob}\n"
        "physics: {gravity: [0, 0, 0], viscosity_alpha: 0.1, density_diffusion: fourtakas, "
        f"scheme: {scheme}}}\n"
        "domain: {min: [-0.5, -0.5, -0.5], max: [0.7, 0.7, 0.7]}\n"
        "fluid:\n  - {min: [0, 0, 0], max: [0.2, 0.2, 0.2], hydrostatic: false}\n"
    )
    sim = Simulation(load_scene(str(scene)))
    rng = np.random.default_rng(0)
    s = sim.state
    s.vel[:] = rng.normal(0.0, 0.5, s.vel.shape)
    by_id = np.argsort(s.ids)
    v0 = s.vel[by_id].copy()
    x0 = s.pos[by_id].copy()
    m = s.mass[:, None]
    p0 = (m * s.vel).sum(axis=0)
    l0 = (m * np.cross(s.pos, s.vel)).sum(axis=0)
    scale = (m * np.abs(s.vel)).sum()
    for _ in range(200):
        sim.step()
    s = sim.state
    m = s.mass[:, None]
    p1 = (m * s.vel).sum(axis=0)
    l1 = (m * np.cross(s.pos, s.vel)).sum(axis=0)
    assert np.abs(p1 - p0).max() < 1e-12 * scale * 200
    assert np.abs(l1 - l0).max() < 1e-12 * scale * 1.0 * 200  # lever arms under 1 m
    # the forces acted: every particle's velocity changed by much more than the drift alone
    by_id = np.argsort(s.ids)
    dv = np.linalg.norm(s.vel[by_id] - v0, axis=1)
    assert np.median(dv) > 0.1
    assert np.abs(s.pos[by_id] - x0).max() > 0.02

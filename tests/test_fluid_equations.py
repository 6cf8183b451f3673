"""The numba momentum and continuity kernels against a naive O(N^2) NumPy transcription."""

import numpy as np
import pytest

from surfview.physics import fluid
from surfview.physics.kernel import kernel_gradients
from surfview.physics.neighbours import FLUID, WALL, NeighbourGrid

H, RHO0, C, GAMMA = 0.02, 1000.0, 20.0, 7.0
B = C**2 * RHO0 / GAMMA
G = np.array([0.0, -9.81, 0.0])


@pytest.fixture
def particles():
    rng = np.random.default_rng(7)
    k = np.arange(8)
    x, y, z = np.meshgrid(k, k, k, indexing="ij")
    pos = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1) * H
    pos += rng.normal(0, 0.1 * H, pos.shape)
    n = len(pos)
    vel = rng.normal(0, 0.3, (n, 3))
    rho = RHO0 * (1 + rng.normal(0, 0.005, n))
    kind = np.where(pos[:, 1] < 1.5 * H, WALL, FLUID).astype(np.int8)
    vel[kind == WALL] = 0.0
    rho[kind == WALL] = np.maximum(rho[kind == WALL], RHO0)
    mass = np.full(n, RHO0 * H**3)
    return pos, vel, rho, mass, kind


def pairs(pos):
    rij = pos[:, None, :] - pos[None, :, :]
    r = np.sqrt((rij**2).sum(axis=2))
    grad = kernel_gradients(rij.reshape(-1, 3), H).reshape(rij.shape)
    return rij, r, grad


def naive_momentum(pos, vel, rho, mass, kind, alpha, beta):
    rij, r, grad = pairs(pos)
    p = B * ((rho / RHO0) ** GAMMA - 1)
    P = p / rho**2
    vij = vel[:, None, :] - vel[None, :, :]
    vr = (vij * rij).sum(axis=2)
    mu = H * vr / (r**2 + 0.01 * H**2)
    rho_bar = 0.5 * (rho[:, None] + rho[None, :])
    visc = np.where(vr < 0, (-alpha * C * mu + beta * mu**2) / rho_bar, 0.0)
    mixed = (kind[:, None] != FLUID) | (kind[None, :] != FLUID)
    visc = np.where(mixed, visc * 1.0, visc)  # wall_viscosity = 1 in this test
    # against a solid only positive pressures act
    press = np.where(mixed, np.maximum(P[:, None], 0) + np.maximum(P[None, :], 0),
                     P[:, None] + P[None, :])
    coef = mass[None, :] * (press + visc)
    np.fill_diagonal(coef, 0.0)
    acc = -(coef[:, :, None] * grad).sum(axis=1) + G
    acc[kind != FLUID] = 0.0
    return acc


def naive_continuity(pos, vel, rho, mass, kind, diffusion, delta):
    rij, r, grad = pairs(pos)
    vij = vel[:, None, :] - vel[None, :, :]
    vol = mass / rho
    both_walls = (kind[:, None] != FLUID) & (kind[None, :] != FLUID)
    div = np.where(both_walls, 0.0, vol[None, :] * (vij * grad).sum(axis=2))
    drho = rho * div.sum(axis=1)
    if diffusion != "none":
        rji = -rij
        drho_ji = rho[None, :] - rho[:, None]
        if diffusion == "fourtakas":
            drho_ji = drho_ji - RHO0 * ((1 + RHO0 * (rji @ G) / B) ** (1 / GAMMA) - 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            psi = (rji * grad).sum(axis=2) / (r**2 + 0.01 * H**2)
        fluid_pair = (kind[:, None] == FLUID) & (kind[None, :] == FLUID)
        term = np.where(fluid_pair & (r > 0), drho_ji * psi * vol[None, :], 0.0)
        drho += 2 * delta * H * C * term.sum(axis=1)
    return drho


def test_momentum_matches_naive(particles):
    pos, vel, rho, mass, kind = particles
    grid = NeighbourGrid(pos.min(0), pos.max(0), H, len(pos))
    grid.build(pos, kind)
    P, volume = np.zeros(len(pos)), np.zeros(len(pos))
    fluid.pressure_terms(rho, mass, RHO0, B, GAMMA, P, volume)
    acc = np.zeros_like(pos)
    fluid.momentum(pos, vel, rho, mass, kind, P, grid.order, grid.pairs, grid.count, grid.chunk_len,
                   H, C, 0.1, 0.2, 1.0, G, acc, False, np.zeros_like(acc))
    expected = naive_momentum(pos, vel, rho, mass, kind, 0.1, 0.2)
    assert np.allclose(acc, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


@pytest.mark.parametrize("diffusion", ["none", "molteni", "fourtakas"])
def test_continuity_matches_naive(particles, diffusion):
    pos, vel, rho, mass, kind = particles
    grid = NeighbourGrid(pos.min(0), pos.max(0), H, len(pos))
    grid.build(pos, kind)
    drho = np.zeros(len(pos))
    fluid.continuity(pos, vel, rho, mass / rho, kind, grid.order, grid.pairs, grid.count,
                     grid.chunk_len, H, C, RHO0, G, fluid.DIFFUSION_CODES[diffusion], 0.1, drho)
    expected = naive_continuity(pos, vel, rho, mass, kind, diffusion, 0.1)
    # The kernel uses the first-order form of Fourtakas' hydrostatic density difference.
    tol = 1e-3 if diffusion == "fourtakas" else 1e-9
    assert np.allclose(drho, expected, rtol=tol, atol=tol * np.abs(expected).max())

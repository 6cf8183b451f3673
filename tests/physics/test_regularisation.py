"""Antuono's density diffusion and particle shifting against naive O(N^2) transcriptions and
against what each is for.

The sums of :func:`surfview.physics.regularisation.particle_moments` (the renormalisation
matrix L_i, the raw density gradient, grad C, div r) and what ``finish_moments`` makes of them
are checked pair by pair on a jittered block with walls, a board and ghosts, written from the
formulas of :mod:`surfview.physics.fluid`'s docstring. Then the physics: the renormalised
gradient is exact for a linear density field, so Antuono's term leaves any such field (water at
rest among them) untouched where Molteni's does not; shifting evens out a disordered block and
leaves a free surface's particles where they are.
"""

import numpy as np
import pytest
from helpers.reference import kernel_gradients, mixed_block

from surfview.physics import fluid
from surfview.physics import regularisation as reg
from surfview.physics.neighbours import NeighbourGrid
from surfview.physics.particles import FLUID, GHOST, WALL

H, RHO0, C, GAMMA = 0.02, 1000.0, 20.0, 7.0
G = (0.0, -9.81, 0.0)
DELTA = 0.1
DT = 2e-4


def constants(diffusion="antuono", shifting=0.0, shift_limit=0.1 * H):
    return fluid.FluidConstants(h=H, rho0=RHO0, c=C, b=C**2 * RHO0 / GAMMA, gamma=GAMMA,
                                gravity=G, alpha=0.05, beta=0.0, wall_viscosity=1.0,
                                diffusion=fluid.DIFFUSION_CODES[diffusion], delta=DELTA,
                                shifting=shifting, shift_limit=shift_limit)


@pytest.fixture
def particles():
    """An 8^3 lattice, jittered: two layers of bed, a slab of board, a row of ghosts."""
    rng = np.random.default_rng(11)
    pos, kind = mixed_block(rng, H)
    vel = rng.normal(0, 0.3, pos.shape)
    rho = RHO0 * (1 + rng.normal(0.002, 0.004, len(pos)))
    mass = np.full(len(pos), RHO0 * H**3)
    return pos, vel, rho, mass, kind


def grid_of(pos, kind):
    grid = NeighbourGrid(pos.min(0), pos.max(0), H, len(pos))
    grid.build(pos, kind)
    return grid


def kernel_moments(pos, rho, volume, kind):
    grid = grid_of(pos, kind)
    moments = np.zeros((len(pos), reg.N_MOMENTS))
    reg.particle_moments(pos, rho, volume, kind, grid.order, grid.pairs, grid.count,
                           grid.solid_from, grid.chunk_len, H, moments)
    return grid, moments


def naive_moments(pos, rho, volume, kind):
    """L_i, g_i over fluid and ghost neighbours; grad C_i, div r_i over every neighbour (a pair
    is listed when one end is fluid; the particle itself has a zero gradient)."""
    rij = pos[:, None, :] - pos[None, :, :]
    grad = kernel_gradients(rij.reshape(-1, 3), H).reshape(rij.shape)
    rji = -rij
    water = (kind == FLUID) | (kind == GHOST)
    V = volume[None, :, None]
    W = water[None, :, None]
    L = np.einsum("ija,ijb->iab", np.where(W, V * rji, 0.0), grad)
    g = (np.where(W, V, 0.0) * (rho[None, :] - rho[:, None])[:, :, None] * grad).sum(axis=1)
    grad_c = (V * grad).sum(axis=1)
    div_r = (V[:, :, 0] * (rji * grad).sum(axis=2)).sum(axis=1)
    return L, g, grad_c, div_r


def test_moments_match_naive(particles):
    pos, _, rho, mass, kind = particles
    volume = mass / rho
    _, moments = kernel_moments(pos, rho, volume, kind)
    L, g, grad_c, div_r = naive_moments(pos, rho, volume, kind)
    f = kind == FLUID
    cols = [reg.M_XX, reg.M_XY, reg.M_XZ, reg.M_YY, reg.M_YZ, reg.M_ZZ]
    expected_l = np.stack([L[:, 0, 0], L[:, 0, 1], L[:, 0, 2], L[:, 1, 1], L[:, 1, 2],
                           L[:, 2, 2]], axis=1)
    assert np.allclose(moments[f][:, cols], expected_l[f], atol=1e-12)
    assert np.allclose(L, np.transpose(L, (0, 2, 1)), atol=1e-12)  # symmetric, as stored
    g_cols = slice(reg.M_GRAD_RHO, reg.M_GRAD_RHO + 3)
    assert np.abs(g[f]).max() > 1.0  # the densities vary: there is a gradient to check
    assert np.allclose(moments[f][:, g_cols], g[f], rtol=1e-9, atol=1e-9)
    c_cols = slice(reg.M_GRAD_C, reg.M_GRAD_C + 3)
    assert np.allclose(moments[f][:, c_cols], grad_c[f], atol=1e-9)
    assert np.allclose(moments[f][:, reg.M_DIV_R], div_r[f], atol=1e-9)
    assert np.all(moments[~f] == 0.0)
    # inside the water (full support) div r is about 3; the top layers are a free surface
    top = f & (pos[:, 1] > 6.5 * H)
    assert div_r[top].max() < reg.FREE_SURFACE_DIV_R


def test_renormalised_gradient_and_shift_match_naive(particles):
    pos, vel, rho, mass, kind = particles
    volume = mass / rho
    _, moments = kernel_moments(pos, rho, volume, kind)
    L, g, grad_c, div_r = naive_moments(pos, rho, volume, kind)
    k = constants(shifting=2.0, shift_limit=1.0)  # (a limit that does not bind)
    gradient, shift = np.zeros_like(pos), np.zeros_like(pos)
    largest = reg.finish_moments(moments, vel, kind, k, DT, gradient, shift)
    f = kind == FLUID
    valid = f & (np.linalg.det(L) > reg.SINGULAR_L)
    assert valid.sum() > 0.8 * f.sum()
    expected = np.zeros_like(pos)
    expected[valid] = np.linalg.solve(L[valid], g[valid][:, :, None])[:, :, 0]
    assert np.allclose(gradient, expected, rtol=1e-8, atol=1e-8)
    surface = np.clip((div_r - 2.75) / 0.25, 0.0, 1.0)
    expected_shift = np.where(
        f[:, None], -2.0 * H * np.linalg.norm(vel, axis=1)[:, None] * DT * surface[:, None]
        * grad_c, 0.0)
    assert np.abs(expected_shift).max() > 0  # some particles are shifted
    assert np.allclose(shift, expected_shift, atol=1e-15)
    assert largest == pytest.approx(np.linalg.norm(expected_shift, axis=1).max())
    # the free surface's particles are not shifted
    assert np.all(shift[f & (div_r < reg.FREE_SURFACE_DIV_R)] == 0.0)
    # and a binding limit caps each shift's length, not its direction
    capped = np.zeros_like(pos)
    limit = 0.3 * largest
    reg.finish_moments(moments, vel, kind, constants(shifting=2.0, shift_limit=limit), DT,
                         gradient, capped)
    size = np.linalg.norm(capped, axis=1)
    assert size.max() == pytest.approx(limit)
    big = np.linalg.norm(expected_shift, axis=1) > limit
    assert np.allclose(capped[big] * np.linalg.norm(expected_shift[big], axis=1)[:, None],
                       expected_shift[big] * limit)


def continuity_rate(pos, rho, mass, kind, diffusion):
    """The continuity rate at rest (the diffusion term alone), Antuono's with its gradient."""
    volume = mass / rho
    grid, moments = kernel_moments(pos, rho, volume, kind)
    gradient, shift = np.zeros_like(pos), np.zeros_like(pos)
    reg.finish_moments(moments, np.zeros_like(pos), kind, constants(diffusion), DT, gradient,
                         shift)
    drho = np.zeros(len(pos))
    fluid.continuity(pos, np.zeros_like(pos), rho, volume, gradient, kind, grid.order,
                     grid.pairs, grid.count, grid.chunk_len, constants(diffusion), drho)
    return drho, gradient


def naive_antuono_rate(pos, rho, mass, kind, gradient):
    """D_i = delta h c sum_j [2 (rho_j - rho_i) - (<grad rho>_i + <grad rho>_j) . r_ji]
    (r_ji . grad_i W_ij)/(|r_ij|^2 + 0.01 h^2) V_j over fluid pairs."""
    rij = pos[:, None, :] - pos[None, :, :]
    grad = kernel_gradients(rij.reshape(-1, 3), H).reshape(rij.shape)
    rji = -rij
    r2 = (rij**2).sum(axis=2)
    psi = 2 * (rho[None, :] - rho[:, None]) - ((gradient[:, None, :] + gradient[None, :, :])
                                              * rji).sum(axis=2)
    pair = (kind[:, None] == FLUID) & (kind[None, :] == FLUID)
    term = np.where(pair, psi * (rji * grad).sum(axis=2) / (r2 + 0.01 * H**2)
                    * (mass / rho)[None, :], 0.0)
    return np.where(kind == FLUID, DELTA * H * C * term.sum(axis=1), 0.0)


def test_antuono_diffusion_matches_naive(particles):
    pos, _, rho, mass, kind = particles
    drho, gradient = continuity_rate(pos, rho, mass, kind, "antuono")
    expected = naive_antuono_rate(pos, rho, mass, kind, gradient)
    f = kind == FLUID
    assert np.abs(expected[f]).max() > 1.0
    assert np.allclose(drho[f], expected[f], rtol=1e-9, atol=1e-9 * np.abs(expected).max())


@pytest.mark.parametrize("field", ["hydrostatic", "tilted"])
def test_antuono_leaves_a_linear_density_field_untouched(particles, field):
    """At rest, a density linear in position: water at rest (rho0 + rho0 g (H - y)/c^2), and a
    field tilted along x and z as well. The renormalised gradient is exact for it, so every
    fluid particle whose neighbours all have an invertible L_i gets no diffusion, where
    Molteni's term diffuses both and Fourtakas' cancels only the hydrostatic one."""
    pos, _, _, mass, kind = particles
    slope = np.array([0.0, -RHO0 * 9.81 / C**2, 0.0])
    if field == "tilted":
        slope += [3.0, 0.0, -2.0]
    rho = RHO0 + (pos - 0.1) @ slope
    antuono, gradient = continuity_rate(pos, rho, mass, kind, "antuono")
    molteni, _ = continuity_rate(pos, rho, mass, kind, "molteni")
    fourtakas, _ = continuity_rate(pos, rho, mass, kind, "fourtakas")
    f = kind == FLUID
    exact = f & np.all(np.isclose(gradient, slope, rtol=1e-8, atol=1e-8), axis=1)
    assert exact.sum() > 0.8 * f.sum()  # the gradient is the field's wherever L is invertible
    # particles all of whose fluid neighbours have the exact gradient
    r = np.sqrt(((pos[:, None, :] - pos[None, :, :]) ** 2).sum(axis=2))
    near = (r < 2 * H) & f[None, :]
    inside = f & ~np.any(near & ~exact[None, :], axis=1)
    assert inside.sum() > 50
    scale = np.abs(molteni[inside]).max()
    assert scale > 1e-3
    assert np.abs(antuono[inside]).max() < 1e-8 * scale
    tilted_error = np.abs(fourtakas[inside]).max()
    if field == "tilted":
        assert tilted_error > 0.1 * scale  # Fourtakas' form knows only gravity
    else:
        assert tilted_error < 1e-8 * scale


def nearest_spacing_spread(pos):
    """Relative spread (std/mean) of each particle's distance to its nearest neighbour."""
    r = np.sqrt(((pos[:, None, :] - pos[None, :, :]) ** 2).sum(axis=2))
    np.fill_diagonal(r, np.inf)
    nearest = r.min(axis=1)
    return nearest.std() / nearest.mean()


def test_shifting_evens_out_a_disordered_block_and_keeps_its_free_surface():
    """A 10^3 block of fluid jittered by 0.2 dx inside a box of walls (two layers each side,
    no lid), moving at 1 m/s so that it is shifted; 60 shifts with no other motion. The spread
    of nearest-neighbour distances in the interior falls by at least a third (0.17 to 0.05),
    while the top layer, where div r is below 2.75, stays where it was."""
    rng = np.random.default_rng(3)
    k = np.arange(-2, 12)
    x, y, z = np.meshgrid(k, k, k, indexing="ij")
    lattice = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    inside = np.all((lattice >= 0) & (lattice <= 9), axis=1)
    wall = ~inside & (lattice[:, 1] <= 9)  # the walls reach no higher than the water
    pos = (lattice * H).astype(np.float64)
    keep = inside | wall
    pos, lattice = pos[keep], lattice[keep]
    kind = np.where(inside[keep], FLUID, WALL).astype(np.int8)
    f = kind == FLUID
    pos[f] += rng.normal(0, 0.2 * H, (f.sum(), 3))
    vel = np.zeros_like(pos)
    vel[f] = [1.0, 0.0, 0.0]
    rho = np.full(len(pos), RHO0)
    mass = np.full(len(pos), RHO0 * H**3)
    top = f & (lattice[:, 1] == 9)
    interior = f & np.all((lattice >= 3) & (lattice <= 6), axis=1)
    before = pos.copy()
    spread_before = nearest_spacing_spread(pos[interior])
    k = constants("fourtakas", shifting=2.0)
    gradient, shift = np.zeros_like(pos), np.zeros_like(pos)
    for _ in range(60):
        _, moments = kernel_moments(pos, rho, mass / rho, kind)
        reg.finish_moments(moments, vel, kind, k, DT * 10, gradient, shift)
        reg.apply_shift(pos, shift, kind)
    assert np.all(pos[~f] == before[~f])  # walls never move
    spread_after = nearest_spacing_spread(pos[interior])
    assert spread_after < 0.67 * spread_before, (spread_before, spread_after)
    moved = np.linalg.norm(pos - before, axis=1)
    assert moved[interior].max() > 0.2 * H  # the interior was rearranged
    # the free surface is not: its particles barely move and none is thrown above it
    assert moved[top].max() < 0.2 * moved[interior].max()
    assert abs(pos[top, 1].mean() - before[top, 1].mean()) < 0.01 * H
    assert pos[f, 1].max() <= before[f, 1].max() + 1e-12


def test_the_renormalised_gradient_is_zero_where_det_l_is_under_one_hundredth():
    """Antuono's <grad rho>_i = L_i^-1 g_i only where L_i can be inverted safely: a full kernel
    support gives det L_i near 1, a splash's few neighbours a det L_i near 0, where L_i^-1 would
    blow g_i up. On the edge, L_i = a I with a^3 = det L_i just under and just over 0.01: the
    gradient is 0, then g_i / a."""
    k = constants("antuono")
    g = np.array([30.0, -20.0, 10.0])
    moments = np.zeros((2, reg.N_MOMENTS))
    for row, det in enumerate((0.0099, 0.0101)):
        a = det ** (1.0 / 3.0)
        moments[row, [reg.M_XX, reg.M_YY, reg.M_ZZ]] = a
        moments[row, reg.M_GRAD_RHO:reg.M_GRAD_RHO + 3] = g
    gradient, shift = np.zeros((2, 3)), np.zeros((2, 3))
    kind = np.array([FLUID, FLUID], dtype=np.int8)
    reg.finish_moments(moments, np.zeros((2, 3)), kind, k, DT, gradient, shift)
    assert np.all(gradient[0] == 0.0)
    assert np.allclose(gradient[1], g / 0.0101 ** (1.0 / 3.0), rtol=1e-12)


def test_the_moments_pass_runs_for_antuono_s_diffusion_or_for_shifting_each_alone():
    """fluid.moments_needed, which the step-by-step stepper and the compiled steps both read:
    the pass is run with Antuono's diffusion, with shifting, with both, and with neither not."""
    assert fluid.moments_needed(constants("antuono"))
    assert fluid.moments_needed(constants("fourtakas", shifting=2.0))
    assert fluid.moments_needed(constants("antuono", shifting=2.0))
    assert not fluid.moments_needed(constants("fourtakas"))
    assert not fluid.moments_needed(constants("none"))

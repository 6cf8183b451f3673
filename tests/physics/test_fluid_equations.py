"""The numba kernels against naive O(N^2) NumPy transcriptions of the equations they implement.

The fixture has every kind of particle a run has (fluid, two wall layers, a block of board
particles moving with the board's velocity, a few ghosts), random velocities and densities, and
a wall friction other than 1, so that no term of a kernel can be wrong without a difference
far above round-off. Each transcription is written from the formulas in
:mod:`surfview.physics.fluid`'s docstring, pair by pair, not from the kernels.
"""

import numpy as np
import pytest
from helpers.reference import close, kernel_gradients, kernel_values, mixed_block

from surfview.physics import fluid
from surfview.physics.neighbours import NeighbourGrid
from surfview.physics.particles import BODY, FLUID, GHOST, WALL

H, RHO0, C, GAMMA = 0.02, 1000.0, 20.0, 7.0
B = C**2 * RHO0 / GAMMA
G = np.array([0.0, -9.81, 0.0])
ALPHA, BETA = 0.1, 0.2
WALL_VISCOSITY = 0.3
DELTA = 0.1
# the board's motion, for its extrapolated pressure: centre-of-mass acceleration, angular
# acceleration, angular velocity, centre of mass (each board particle's own acceleration)
BODY_MOTION = np.array([1.5, -4.0, 2.5, 30.0, -12.0, 8.0, 5.0, 2.0, -3.0, 0.07, 0.08, 0.09])


def constants(diffusion: str = "none", wall_viscosity: float = WALL_VISCOSITY):
    return fluid.FluidConstants(h=H, rho0=RHO0, c=C, b=B, gamma=GAMMA, gravity=tuple(G),
                                alpha=ALPHA, beta=BETA, wall_viscosity=wall_viscosity,
                                diffusion=fluid.DIFFUSION_CODES[diffusion], delta=DELTA)


@pytest.fixture
def particles():
    rng = np.random.default_rng(7)
    pos, kind = mixed_block(rng, H)  # a bed, a slab of board, a row of ghosts, fluid
    n = len(pos)
    vel = rng.normal(0, 0.3, (n, 3))
    vel[kind == WALL] = 0.0
    vel[kind == BODY] = [0.2, -0.1, 0.4]
    rho = RHO0 * (1 + rng.normal(0.002, 0.004, n))  # mostly compressed, some in tension
    solid = (kind == WALL) | (kind == BODY)
    rho[solid] = np.maximum(rho[solid], RHO0)
    mass = np.full(n, RHO0 * H**3)
    assert {FLUID, WALL, BODY, GHOST} <= set(kind.tolist())
    return pos, vel, rho, mass, kind


def grid_of(pos, kind):
    grid = NeighbourGrid(pos.min(0), pos.max(0), H, len(pos))
    grid.build(pos, kind)
    return grid


def pairs(pos):
    """r_ij = r_i - r_j, |r_ij|, grad_i W_ij for every ordered pair, and which pairs interact
    (at least one fluid particle, not the particle with itself)."""
    rij = pos[:, None, :] - pos[None, :, :]
    r = np.sqrt((rij**2).sum(axis=2))
    grad = kernel_gradients(rij.reshape(-1, 3), H).reshape(rij.shape)
    return rij, r, grad


def listed(kind):
    """Pairs the neighbour list holds: at least one fluid particle; never a particle with
    itself (its kernel gradient is zero anyway)."""
    fluid_i = kind == FLUID
    both = fluid_i[:, None] | fluid_i[None, :]
    np.fill_diagonal(both, False)
    return both


def tait(rho):
    return B * ((rho / RHO0) ** GAMMA - 1)


def naive_momentum(pos, vel, rho, mass, kind):
    """du_i/dt = -sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2 + Pi_ij) grad_i W_ij + g for fluid;
    the same sum, without gravity, for board particles; nothing for walls and ghosts. Against a
    solid, viscosity is scaled by the wall friction and only positive pressures act."""
    rij, r, grad = pairs(pos)
    P = tait(rho) / rho**2
    vij = vel[:, None, :] - vel[None, :, :]
    vr = (vij * rij).sum(axis=2)
    mu = H * vr / (r**2 + 0.01 * H**2)
    rho_bar = 0.5 * (rho[:, None] + rho[None, :])
    visc = np.where(vr < 0, (-ALPHA * C * mu + BETA * mu**2) / rho_bar, 0.0)
    solid = (kind == WALL) | (kind == BODY)
    against_solid = solid[:, None] | solid[None, :]  # a ghost is water, not a solid
    visc = np.where(against_solid, WALL_VISCOSITY * visc, visc)
    press = np.where(against_solid, np.maximum(P[:, None], 0) + np.maximum(P[None, :], 0),
                     P[:, None] + P[None, :])
    coef = np.where(listed(kind), mass[None, :] * (press + visc), 0.0)
    acc = -(coef[:, :, None] * grad).sum(axis=1)
    acc[kind == FLUID] += G
    acc[(kind == WALL) | (kind == GHOST)] = 0.0
    # paper Eq. 20's sum on board particles: -sum_j m_j p_j/rho_j^2 grad W over fluid j
    fluid_j = (kind[None, :] == FLUID) & (kind[:, None] == BODY)
    body_pressure = -((np.where(fluid_j, mass[None, :] * P[None, :], 0.0))[:, :, None]
                      * grad).sum(axis=1)
    return acc, body_pressure


def hydrostatic_difference(rji, first_order=True):
    """rho^H_ji of Fourtakas et al. (2019): exact, or its first-order form rho0 g . r_ji/c^2."""
    if first_order:
        return RHO0 * (rji @ G) / C**2
    return RHO0 * ((1 + RHO0 * (rji @ G) / B) ** (1 / GAMMA) - 1)


def naive_continuity(pos, vel, rho, mass, kind, diffusion):
    """drho_i/dt = rho_i sum_j (m_j/rho_j) u_ij . grad_i W_ij + D_i, D_i between fluid pairs."""
    rij, r, grad = pairs(pos)
    vij = vel[:, None, :] - vel[None, :, :]
    vol = mass / rho
    div = np.where(listed(kind), vol[None, :] * (vij * grad).sum(axis=2), 0.0)
    drho = rho * div.sum(axis=1)
    if diffusion != "none":
        rji = -rij
        drho_ji = rho[None, :] - rho[:, None]
        if diffusion == "fourtakas":
            drho_ji = drho_ji - hydrostatic_difference(rji)
        with np.errstate(invalid="ignore", divide="ignore"):
            psi = (rji * grad).sum(axis=2) / (r**2 + 0.01 * H**2)
        fluid_pair = (kind[:, None] == FLUID) & (kind[None, :] == FLUID) & (r > 0)
        term = np.where(fluid_pair, drho_ji * psi * vol[None, :], 0.0)
        drho += 2 * DELTA * H * C * term.sum(axis=1)
    return drho


def naive_boundary_pressure(pos, rho, kind):
    """Adami et al. (2012): p_w = [sum_f p_f W_wf + (g - a_w) . sum_f rho_f (r_w - r_f) W_wf]
    / sum_f W_wf over fluid f, clamped at 0; rho_w from the Tait EOS; rho0 with no fluid near."""
    rwf = pos[:, None, :] - pos[None, :, :]
    dist = np.sqrt((rwf**2).sum(axis=2))
    W = kernel_values(dist.ravel(), H).reshape(dist.shape)
    W = np.where(kind[None, :] == FLUID, W, 0.0)
    a, alpha, omega, center = BODY_MOTION.reshape(4, 3)
    r = pos - center
    rigid = a + np.cross(alpha, r) + np.cross(omega, np.cross(omega, r))
    acc = np.where((kind == BODY)[:, None], rigid, 0.0)
    weight = W.sum(axis=1)
    p_sum = (tait(rho)[None, :] * W).sum(axis=1)
    g_sum = (rho[None, :] * W * ((G[None, None, :] - acc[:, None, :]) * rwf).sum(axis=2)).sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = np.maximum((p_sum + g_sum) / weight, 0.0)
    new_rho = np.where(weight > 0, RHO0 * (p / B + 1) ** (1 / GAMMA), RHO0)
    solid = (kind == WALL) | (kind == BODY)
    return np.where(solid, new_rho, rho)


def kernel_momentum(pos, vel, rho, mass, kind, paper_coupling=True):
    grid = grid_of(pos, kind)
    P = tait(rho) / rho**2  # p/rho^2, which the symmetric momentum equation sums
    acc, body_pressure = np.zeros_like(pos), np.zeros_like(pos)
    fluid.momentum(pos, vel, rho, mass, kind, P, grid.order, grid.pairs, grid.count,
                   grid.solid_from, grid.chunk_len, constants(), acc)
    if paper_coupling:
        fluid.paper_body_pressure(pos, mass, kind, P, grid.order, grid.pairs, grid.count,
                                  grid.solid_from, grid.chunk_len, H, body_pressure)
    return acc, body_pressure


NO_GRADIENT = np.zeros((1, 3))  # (read only with Antuono's diffusion)


def kernel_continuity(pos, vel, rho, mass, kind, diffusion):
    grid = grid_of(pos, kind)
    drho = np.zeros(len(pos))
    fluid.continuity(pos, vel, rho, mass / rho, NO_GRADIENT, kind, grid.order, grid.pairs,
                     grid.count, grid.chunk_len, constants(diffusion), drho)
    return drho


def test_momentum_matches_naive(particles):
    pos, vel, rho, mass, kind = particles
    acc, body_pressure = kernel_momentum(pos, vel, rho, mass, kind)
    expected, expected_body = naive_momentum(pos, vel, rho, mass, kind)
    assert close(acc, expected)
    assert close(body_pressure[kind == BODY], expected_body[kind == BODY])
    assert np.abs(acc[kind == BODY]).max() > 1.0  # the board particles really felt the fluid


def test_momentum_feels_the_wall_friction(particles):
    """Between fluid and solids the viscosity is scaled by ``wall_viscosity``: 0 and 1 give
    different accelerations next to the bed, and the same in the fluid far from it."""
    pos, vel, rho, mass, kind = particles
    grid = grid_of(pos, kind)
    P = tait(rho) / rho**2  # p/rho^2, which the symmetric momentum equation sums
    out = []
    for friction in (0.0, 1.0):
        acc = np.zeros_like(pos)
        fluid.momentum(pos, vel, rho, mass, kind, P, grid.order, grid.pairs, grid.count,
                       grid.solid_from, grid.chunk_len, constants(wall_viscosity=friction), acc)
        out.append(acc)
    solid = (kind == WALL) | (kind == BODY)
    dist = np.sqrt(((pos[:, None, :] - pos[None, solid, :]) ** 2).sum(axis=2)).min(axis=1)
    near_solid = (kind == FLUID) & (dist < 2 * H)
    far = (kind == FLUID) & (dist > 2 * H)
    assert near_solid.sum() > 50 and far.sum() > 20
    assert np.abs(out[1] - out[0])[near_solid].max() > 0.1
    assert np.abs(out[1] - out[0])[far].max() < 1e-12


@pytest.mark.parametrize("diffusion", ["none", "molteni", "fourtakas"])
def test_continuity_matches_naive(particles, diffusion):
    pos, vel, rho, mass, kind = particles
    drho = kernel_continuity(pos, vel, rho, mass, kind, diffusion)
    expected = naive_continuity(pos, vel, rho, mass, kind, diffusion)
    fluid_i = kind == FLUID  # the only densities the update reads
    assert close(drho[fluid_i], expected[fluid_i])
    assert np.all(drho[~fluid_i] == 0.0)  # walls, board and ghosts get theirs elsewhere


@pytest.mark.parametrize("diffusion", ["molteni", "fourtakas"])
def test_density_diffusion_at_rest_matches_naive(particles, diffusion):
    """At zero velocity the continuity rate is the diffusion term alone."""
    pos, _, rho, mass, kind = particles
    vel = np.zeros_like(pos)
    drho = kernel_continuity(pos, vel, rho, mass, kind, diffusion)
    expected = naive_continuity(pos, vel, rho, mass, kind, diffusion)
    fluid_i = kind == FLUID
    assert close(drho[fluid_i], expected[fluid_i])


def test_fourtakas_leaves_water_at_rest_in_hydrostatic_balance(particles):
    """Density stratified as p = rho0 g (H - y) in its first-order form, rho = rho0 + p/c^2,
    and at rest: Fourtakas' correction cancels the density difference of every pair, so the
    rate is zero to round-off, where Molteni's term diffuses the stratification away."""
    pos, _, _, mass, kind = particles
    vel = np.zeros_like(pos)
    rho = RHO0 + RHO0 * 9.81 * (0.2 - pos[:, 1]) / C**2
    fourtakas = kernel_continuity(pos, vel, rho, mass, kind, "fourtakas")
    molteni = kernel_continuity(pos, vel, rho, mass, kind, "molteni")
    fluid_i = kind == FLUID
    scale = np.abs(molteni[fluid_i]).max()
    assert scale > 1e-3  # Molteni moves it: there is something to cancel
    assert np.abs(fourtakas[fluid_i]).max() < 1e-9 * scale


def test_fourtakas_first_order_form_is_within_a_few_thousandths_of_the_exact_one():
    """The kernel's rho0 g . r_ji / c^2 against rho0 ((1 + rho0 g . r_ji / B)^(1/gamma) - 1)
    over a kernel support at c = 20 m/s: 3e-3 at |r_ji| = 2h, as the module docstring says."""
    rji = np.array([[0.0, dy, 0.0] for dy in np.linspace(-2 * H, 2 * H, 41) if dy != 0])
    exact = hydrostatic_difference(rji, first_order=False)
    first = hydrostatic_difference(rji, first_order=True)
    assert np.abs(first / exact - 1).max() < 3e-3


def test_boundary_pressure_matches_naive(particles):
    pos, vel, rho, mass, kind = particles
    grid = grid_of(pos, kind)
    n = len(pos)
    rho_out = rho.copy()
    P, volume = np.zeros(n), np.zeros(n)
    fluid.boundary_pressure(pos, rho_out, kind, grid.order, grid.pairs, grid.count,
                            grid.solid_from, grid.chunk_len, constants(), BODY_MOTION, np.zeros(n),
                            np.zeros(n), np.zeros(n), P, volume, mass)
    expected = naive_boundary_pressure(pos, rho, kind)
    solid = (kind == WALL) | (kind == BODY)
    assert np.allclose(rho_out[solid], expected[solid], rtol=1e-12, atol=0)
    assert np.array_equal(rho_out[~solid], rho[~solid])  # fluid and ghosts untouched
    # the pressures are really extrapolated: pushing walls and board, not all at rho0
    assert (rho_out[kind == WALL] > RHO0 * 1.001).sum() > 20
    assert (rho_out[kind == BODY] > RHO0 * 1.001).sum() >= 3
    assert np.allclose(P[solid], tait(rho_out[solid]) / rho_out[solid] ** 2, rtol=1e-12)
    assert np.allclose(volume[solid], mass[solid] / rho_out[solid], rtol=1e-12)
    # the step's first pass: it also gives fluid and ghosts their p/rho^2 and m/rho, which
    # nothing else computes
    assert np.allclose(P[~solid], tait(rho[~solid]) / rho[~solid] ** 2, rtol=1e-12)
    assert np.allclose(volume[~solid], mass[~solid] / rho[~solid], rtol=1e-12)


def test_boundary_pressure_of_a_wall_under_water_at_rest_is_hydrostatic():
    """A wall particle one spacing below a column of water in hydrostatic balance, at rest:
    its extrapolated pressure is the fluid's continued to its depth, rho0 g (H - y_w), within
    the kernel-weighted error of the first-order density (a few Pa of 2 kPa)."""
    k = np.arange(-3, 4)
    x, y, z = np.meshgrid(k, np.arange(0, 12), k, indexing="ij")
    pos = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1) * H
    depth = 0.24
    kind = np.full(len(pos), FLUID, dtype=np.int8)
    kind[pos[:, 1] < 0.5 * H] = WALL
    p = RHO0 * 9.81 * (depth - pos[:, 1])
    rho = RHO0 * (p / B + 1) ** (1 / GAMMA)
    grid = grid_of(pos, kind)
    n = len(pos)
    out = rho.copy()
    fluid.boundary_pressure(pos, out, kind, grid.order, grid.pairs, grid.count,
                            grid.solid_from, grid.chunk_len, constants(), np.zeros(12),
                            np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n),
                            np.full(n, RHO0 * H**3))
    centre = (kind == WALL) & (np.abs(pos[:, 0]) < 1e-9) & (np.abs(pos[:, 2]) < 1e-9)
    p_wall = tait(out[centre])[0]
    assert p_wall == pytest.approx(RHO0 * 9.81 * depth, rel=2e-3)


def test_the_kick_and_the_drift_update_only_what_they_own(particles):
    """The kick moves fluid velocities only; the drift
    integrates fluid density and position, lets ghosts drift at their fixed density and leaves
    walls and board particles to the boundary pressure and the rigid body; its statistics are
    the fluid's."""
    pos, vel, rho, mass, kind = particles
    n, dt = len(pos), 1e-3
    rng = np.random.default_rng(3)
    acc = rng.normal(0, 5.0, (n, 3))
    drho = rng.normal(0, 50.0, n)
    v1 = vel.copy()
    fluid.kick(v1, acc, kind, dt)
    moved = kind == FLUID
    assert np.allclose(v1[moved], vel[moved] + dt * acc[moved], rtol=1e-14)
    assert np.array_equal(v1[~moved], vel[~moved])
    x1, r1 = pos.copy(), rho.copy()
    lower, upper = pos.min(0) + 0.02, pos.max(0)  # some fluid lies outside this box
    stats = fluid.drift_and_update(x1, v1, acc, r1, drho, kind, dt, lower, upper, 4)
    ghost, solid = kind == GHOST, (kind == WALL) | (kind == BODY)
    assert np.allclose(r1[moved], rho[moved] + dt * drho[moved], rtol=1e-14)
    assert np.allclose(x1[moved | ghost], pos[moved | ghost] + dt * v1[moved | ghost], rtol=1e-14)
    assert np.array_equal(r1[ghost | solid], rho[ghost | solid])
    assert np.array_equal(x1[solid], pos[solid])
    speed2 = (v1[moved] ** 2).sum(axis=1)
    assert stats[:, fluid.STAT_MAX_SPEED2].max() == pytest.approx(speed2.max())
    assert stats[:, fluid.STAT_MAX_ACC2].max() == pytest.approx((acc[moved] ** 2).sum(1).max())
    assert stats[:, fluid.STAT_MIN_RHO].min() == pytest.approx(r1[moved].min())
    assert stats[:, fluid.STAT_MAX_RHO].max() == pytest.approx(r1[moved].max())
    outside = ((x1[moved] < lower) | (x1[moved] > upper)).sum()
    assert outside > 0 and stats[:, fluid.STAT_OUTSIDE].sum() == outside
    assert stats[:, fluid.STAT_NOT_FINITE].sum() == 0

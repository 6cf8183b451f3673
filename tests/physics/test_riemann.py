"""The Riemann-solver scheme's kernels (:mod:`surfview.physics.riemann`) against naive O(N^2)
NumPy transcriptions of Zhang, Hu & Adams (2017) as the module's docstring states it: the pair's
Riemann problem along e_ij, its U* and P*, the limiter, the walls' mirrored state.

The fixture is :mod:`tests.physics.test_fluid_equations`' block of every kind (fluid, a bed,
a board slab moving with the board's own rigid-body acceleration, ghosts), with random
velocities and densities, some in tension.
"""

import numpy as np
import pytest
from helpers.reference import close, kernel_gradients, mixed_block

from surfview.physics import fluid, riemann
from surfview.physics.neighbours import NeighbourGrid
from surfview.physics.particles import BODY, FLUID, GHOST, WALL

H, RHO0, C, GAMMA = 0.02, 1000.0, 20.0, 7.0
B = C**2 * RHO0 / GAMMA
G = np.array([0.0, -9.81, 0.0])
ETA = 3.0
# centre-of-mass acceleration, angular acceleration, angular velocity, centre of mass
BODY_MOTION = np.array([1.5, -4.0, 2.5, 30.0, -12.0, 8.0, 5.0, 2.0, -3.0, 0.07, 0.08, 0.09])


def constants():
    # viscosity and diffusion set, so that a kernel that read them would differ
    return fluid.FluidConstants(h=H, rho0=RHO0, c=C, b=B, gamma=GAMMA, gravity=tuple(G),
                                alpha=0.1, beta=0.2, wall_viscosity=0.3,
                                diffusion=fluid.DIFFUSION_FOURTAKAS, delta=0.1,
                                scheme=fluid.SCHEME_RIEMANN)


@pytest.fixture
def particles():
    rng = np.random.default_rng(11)
    pos, kind = mixed_block(rng, H)
    n = len(pos)
    vel = rng.normal(0, 0.5, (n, 3))
    vel[kind == WALL] = 0.0
    vel[kind == BODY] = [0.2, -0.1, 0.4]
    rho = RHO0 * (1 + rng.normal(0.002, 0.004, n))
    mass = np.full(n, RHO0 * H**3)
    return pos, vel, rho, mass, kind


def tait(rho):
    return B * ((rho / RHO0) ** GAMMA - 1)


def solid_of(kind):
    return (kind == WALL) | (kind == BODY)


def rigid_acceleration(pos, kind):
    a, alpha, omega, centre = BODY_MOTION.reshape(4, 3)
    r = pos - centre
    rigid = a + np.cross(alpha, r) + np.cross(omega, np.cross(omega, r))
    return np.where((kind == BODY)[:, None], rigid, 0.0)


def riemann_pairs(pos, vel, rho, kind):
    """For every ordered pair (i, j) with a fluid i: r_ij, e_ij, rho_j, P*, U*, U_L and which
    pairs interact, from the states the docstring gives (a solid j mirrors i; P*'s jump
    there is the approach along the solids' normal at i)."""
    rij = pos[:, None, :] - pos[None, :, :]
    r = np.sqrt((rij**2).sum(axis=2))
    with np.errstate(invalid="ignore", divide="ignore"):
        e = -rij / r[:, :, None]
    p = tait(rho)
    u_left = (vel[:, None, :] * e).sum(axis=2)
    u_right = (vel[None, :, :] * e).sum(axis=2)
    solid_j = solid_of(kind)[None, :] & np.ones_like(r, dtype=bool)
    # the solid's mirrored state
    a_w = rigid_acceleration(pos, kind)
    along = np.maximum(((G[None, None, :] - a_w[None, :, :]) * e).sum(axis=2), 0.0)
    p_left = np.where(solid_j, np.maximum(p[:, None], 0.0), p[:, None])
    p_right = np.where(solid_j, p_left + rho[:, None] * r * along, p[None, :])
    rho_right = np.where(solid_j, rho[:, None], rho[None, :])
    u_right = np.where(solid_j, 2 * (vel[None, :, :] * e).sum(axis=2) - u_left, u_right)
    rho_ij = 0.5 * (rho[:, None] + rho_right)
    jump = u_left - u_right
    # P*'s jump at a solid: the approach along the solids' normal at i, sum grad_i W_iw
    grad = kernel_gradients(rij.reshape(-1, 3), H).reshape(rij.shape)
    towards = (np.where(solid_j[:, :, None], grad, 0.0)).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        normal = np.nan_to_num(towards / np.linalg.norm(towards, axis=1, keepdims=True))
    approach = ((vel[:, None, :] - vel[None, :, :]) * normal[:, None, :]).sum(axis=2)
    jump_p = np.where(solid_j, 2 * approach, jump)
    beta = np.minimum(ETA * np.maximum(jump_p, 0.0), C)
    p_star = 0.5 * (p_left + p_right) + 0.5 * beta * rho_ij * jump_p
    # U*'s diffusion acts on the departure from hydrostatic: rho_ij g . r_ij between fluid
    # particles, the mirror's own rho_i |r| max(g . e, 0) at a solid
    hydro = np.where(solid_j, -rho[:, None] * r * np.maximum(e @ G, 0.0), rho_ij * (rij @ G))
    u_star = 0.5 * (u_left + u_right) + (p_left - p_right - hydro) / (2 * rho_ij * C)
    fluid_i = kind == FLUID
    interact = fluid_i[:, None] & (r > 0) & (r < 2 * H)
    return rij, e, rho_right, p_star, u_star, u_left, interact


def naive_momentum(pos, vel, rho, mass, kind):
    """du_i/dt = -2 sum_j m_j P*/(rho_i rho_j) grad_i W_ij + g on fluid i; a board particle
    gets the reaction of every fluid neighbour's pair; walls and ghosts nothing."""
    rij, _, rho_right, p_star, _, _, interact = riemann_pairs(pos, vel, rho, kind)
    grad = kernel_gradients(rij.reshape(-1, 3), H).reshape(rij.shape)
    coef = np.where(interact, -2 * mass[None, :] * p_star / (rho[:, None] * rho_right), 0.0)
    force_on_i = mass[:, None, None] * coef[:, :, None] * grad  # fluid i's force from j
    acc = force_on_i.sum(axis=1) / mass[:, None]
    acc[kind == FLUID] += G
    acc[kind != FLUID] = 0.0
    reaction = -force_on_i.sum(axis=0)  # on j, from every fluid i
    acc[kind == BODY] = reaction[kind == BODY] / mass[kind == BODY, None]
    return acc


def naive_continuity(pos, vel, rho, mass, kind):
    """drho_i/dt = 2 rho_i sum_j (m_j/rho_j) (u_i - u*_ij) . grad_i W_ij on fluid i, with
    u*_ij = U* e_ij + (u_i + u_j)/2 - (U_L + U_R)/2 e_ij (the mirrored u_j at a solid)."""
    rij, e, rho_right, _, u_star, u_left, interact = riemann_pairs(pos, vel, rho, kind)
    grad = kernel_gradients(rij.reshape(-1, 3), H).reshape(rij.shape)
    solid_j = solid_of(kind)[None, :, None]
    u_j = np.where(solid_j, 2 * (vel[None, :, :] * e).sum(axis=2)[:, :, None] * e
                   - u_left[:, :, None] * e + (vel[:, None, :] - u_left[:, :, None] * e),
                   vel[None, :, :])  # the mirror: normal part reflected, tangential kept
    u_bar = 0.5 * (vel[:, None, :] + u_j)
    u_bar_e = (u_bar * e).sum(axis=2)
    u_pair = u_star[:, :, None] * e + u_bar - u_bar_e[:, :, None] * e
    term = ((vel[:, None, :] - u_pair) * grad).sum(axis=2)
    vol = np.where(solid_of(kind)[None, :], mass[None, :] / rho_right, (mass / rho)[None, :])
    drho = 2 * rho * np.where(interact, vol * term, 0.0).sum(axis=1)
    return np.where(kind == FLUID, drho, 0.0)


def grid_of(pos, kind):
    grid = NeighbourGrid(pos.min(0), pos.max(0), H, len(pos))
    grid.build(pos, kind)
    return grid


def kernel_rates(pos, vel, rho, mass, kind):
    grid = grid_of(pos, kind)
    p_over_rho2 = tait(rho) / rho**2
    acc, drho, normal = np.zeros_like(pos), np.zeros(len(pos)), np.zeros_like(pos)
    riemann.wall_normals(pos, kind, grid.order, grid.pairs, grid.count, grid.solid_from,
                         grid.chunk_len, H, normal)
    riemann.momentum(pos, vel, rho, mass, kind, p_over_rho2, grid.order, grid.pairs, grid.count,
                     grid.solid_from, grid.chunk_len, constants(), BODY_MOTION, normal, acc)
    riemann.continuity(pos, vel, rho, mass, mass / rho, p_over_rho2, kind, grid.order,
                       grid.pairs, grid.count, grid.chunk_len, constants(), BODY_MOTION, drho)
    return acc, drho


def test_riemann_momentum_and_continuity_match_naive(particles):
    pos, vel, rho, mass, kind = particles
    acc, drho = kernel_rates(pos, vel, rho, mass, kind)
    assert close(acc, naive_momentum(pos, vel, rho, mass, kind))
    fluid_i = kind == FLUID
    assert close(drho[fluid_i], naive_continuity(pos, vel, rho, mass, kind)[fluid_i])
    assert np.all(drho[~fluid_i] == 0.0)
    assert np.abs(acc[kind == BODY]).max() > 1.0  # the board felt the fluid
    assert np.all(acc[(kind == WALL) | (kind == GHOST)] == 0.0)


def test_the_limiter_and_the_pressure_diffusion_act(particles):
    """The dissipation is there and is the solver's: with the velocities scaled up past the
    limiter's knee (|U_L - U_R| > c/3) the momentum's dissipative part grows as the jump, not
    its square; at rest, with a density spread, the continuity rate is the pressure diffusion
    alone, non-zero, and it brings each pair's pressures together."""
    pos, vel, rho, mass, kind = particles
    still = np.zeros_like(vel)
    acc0, _ = kernel_rates(pos, still, rho, mass, kind)
    dissipative = []
    for scale in (1.0, 2.0, 40.0, 80.0):
        acc, _ = kernel_rates(pos, scale * vel, rho, mass, kind)
        dissipative.append(np.abs(acc - acc0)[kind == FLUID].sum())
    assert dissipative[1] / dissipative[0] == pytest.approx(4.0, rel=0.35)  # quadratic
    assert dissipative[3] / dissipative[2] == pytest.approx(2.0, rel=0.15)  # linear, limited
    _, drho = kernel_rates(pos, still, rho, mass, kind)
    inner = (kind == FLUID) & (pos[:, 1] > 3 * H) & (pos[:, 1] < 5 * H)
    # a particle denser than its neighbours loses density, a lighter one gains
    excess = rho - rho[kind == FLUID].mean()
    assert np.corrcoef(excess[inner], drho[inner])[0, 1] < -0.5


def column_on_a_bed():
    """A lattice column 13.5 spacings deep on a bed two layers thick, in hydrostatic balance
    (dp/dy = -rho(p) g, Tait's rho(p)), and its core away from the free surface and the open
    sides."""
    k = np.arange(-4, 5)
    x, y, z = np.meshgrid(k, np.arange(-2, 14), k, indexing="ij")
    pos = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1) * H
    kind = np.full(len(pos), FLUID, dtype=np.int8)
    kind[pos[:, 1] < -0.5 * H] = WALL
    head = RHO0 * 9.81 * (13.5 * H - pos[:, 1])
    p = B * ((1 + (GAMMA - 1) / (GAMMA * B) * head) ** (GAMMA / (GAMMA - 1)) - 1)
    rho = RHO0 * (p / B + 1) ** (1 / GAMMA)
    core = ((kind == FLUID) & (np.abs(pos[:, 0]) < 1.5 * H) & (np.abs(pos[:, 2]) < 1.5 * H)
            & (pos[:, 1] < 9.5 * H))
    return pos, rho, kind, core


def test_water_sliding_along_a_bed_feels_no_drag():
    """The column moving as one at 3 m/s along its bed: every pair of fluid is at rest
    relative to the other, and along the bed's normal the water neither approaches nor leaves
    it, so no dissipation acts and the bed pulls nothing back (free slip): the core's
    acceleration is what the column at rest has. Along each pair's e_ij instead, the water
    approaches every bed particle ahead of it at up to 3 m/s, and the limiter's dissipation
    would hold it back by hundreds of m/s^2."""
    pos, rho, kind, core = column_on_a_bed()
    n = len(pos)
    mass = np.full(n, RHO0 * H**3)
    vel = np.zeros((n, 3))
    still, _ = kernel_rates(pos, vel, rho, mass, kind)
    vel[kind == FLUID, 0] = 3.0
    sliding, _ = kernel_rates(pos, vel, rho, mass, kind)
    bottom = core & (pos[:, 1] < 0.5 * H)
    assert bottom.sum() == 9
    assert np.abs(sliding[core] - still[core]).max() < 1e-9 * 9.81


def test_still_water_on_a_bed_is_in_balance():
    """A lattice column in hydrostatic balance on a wall, at rest: the mirrored wall pressure
    p_f + rho_f g |r| continues the column into the bed, so inside the column (away from its
    free surface and its open sides) the pressure gradient holds the weight, du/dt = 0 to
    1 % of g, and the continuity rate is zero."""
    pos, rho, kind, core = column_on_a_bed()
    n = len(pos)
    acc, drho = kernel_rates(pos, np.zeros((n, 3)), rho, np.full(n, RHO0 * H**3), kind)
    assert core.sum() >= 90
    assert np.abs(acc[core]).max() < 0.02 * 9.81
    # one side of the bed's share alone is rho0 g / c a neighbour (490 kg/m^3/s): 1 % of it
    assert np.abs(drho[core]).max() < 0.01 * RHO0 * 9.81 / C

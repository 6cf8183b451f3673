"""Weakly compressible SPH: Tait EOS, momentum with artificial viscosity, continuity with delta-SPH.

All functions work on flat arrays over the neighbour list of :mod:`surfview.physics.neighbours`
and know nothing of scenes or outputs. Indices: i the particle, j its neighbour,
r_ij = r_i - r_j, grad_i W_ij = r_ij (dW/dr)/r.

* Tait equation of state, paper Eq. 12 (Monaghan 1994):
      p_i = c^2 rho0 / gamma * ((rho_i/rho0)^gamma - 1)
* Momentum, paper Eq. 11 (symmetric form, Monaghan & Lattanzio 1985), with Monaghan's artificial
  viscosity Pi_ij (Monaghan 1992) as the paper's "numerical viscosity":
      du_i/dt = - sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2 + Pi_ij) grad_i W_ij + g
      Pi_ij = (-alpha c mu_ij + beta mu_ij^2) / rho_ij   if u_ij . r_ij < 0, else 0
  (times ``wall_viscosity`` between fluid and a wall or the board: 1 wall friction, 0 free slip;
  between fluid and a solid only positive pressures act, so a solid never pulls fluid onto it)
      mu_ij = h u_ij . r_ij / (|r_ij|^2 + 0.01 h^2),  rho_ij = (rho_i + rho_j)/2
  (the paper prints p_i/rho_i; the dimensionally consistent symmetric form has rho^2, as its
  own Eq. 20 does).
* Continuity, paper Eq. 10, plus an optional delta-SPH diffusion term D_i:
      drho_i/dt = rho_i sum_j (m_j/rho_j) u_ij . grad_i W_ij + D_i
      D_i = 2 delta h c sum_j (rho_j - rho_i - rho^H_ji) (r_ji . grad_i W_ij)/|r_ij|^2 m_j/rho_j
  Molteni & Colagrossi (2009) has rho^H_ji = 0; Fourtakas et al. (2019) subtracts the
  hydrostatic density difference rho^H_ji = rho0 ((1 + rho0 g . r_ji / B)^(1/gamma) - 1),
  B = c^2 rho0/gamma, so that water at rest is not diffused toward uniform density. Over a
  kernel support rho0 g . r_ji / B is below 1e-2, so we use its first-order form
  rho^H_ji = rho0 g . r_ji / c^2 (relative difference under 3e-3 at c = 20 m/s, of a term that
  is itself small), which saves a power per pair. Antuono et al. (2010) subtract the
  renormalised density gradients' difference instead, ``density_diffusion: antuono``:
      rho_j - rho_i - rho^H_ji  ->  rho_j - rho_i - (<grad rho>_i + <grad rho>_j) . r_ji / 2
      <grad rho>_i = L_i^-1 sum_j (rho_j - rho_i) grad_i W_ij V_j
      L_i = sum_j r_ji (x) grad_i W_ij V_j
  (:mod:`surfview.physics.regularisation`), which is Fourtakas' term for water at rest and
  vanishes for any linear density field. The term acts between fluid particles only, as in
  DualSPHysics.
* Particle shifting (Lind et al. 2012, in the form of DualSPHysics' Crespo et al. 2015,
  :mod:`surfview.physics.regularisation`), an optional displacement added to the drift that
  evens out the particles' spacing:
      delta r_i = -A h |u_i| dt f_i grad C_i,   grad C_i = sum_j V_j grad_i W_ij
  with A = ``physics.shifting``, f_i = clamp((div r_i - 2.75)/(3 - 2.75), 0, 1) from
  div r_i = sum_j V_j r_ji . grad_i W_ij (3 inside the water, less at a free surface, where a
  particle is not shifted out of it), the sums over every neighbour, walls included (so that a
  wall is not a free surface), and |delta r_i| capped at ``shift_limit`` (0.1 dx).
* Walls and the board are boundary particles whose pressure is extrapolated from the fluid
  around them every step (Adami, Hu & Adams 2012, :func:`boundary_pressure`), and their density
  is the one the Tait EOS gives for it; the continuity equation is integrated for fluid
  particles only. An extrapolated pressure is clamped at 0, so walls push but never pull.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from .kernel import cubic_dwdr_over_r, cubic_w
from .particles import BODY, FLUID, GHOST, WALL
from .rigid_body import body_motion_at, rigid_acceleration

DIFFUSION_NONE = 0
DIFFUSION_MOLTENI = 1
DIFFUSION_FOURTAKAS = 2
DIFFUSION_ANTUONO = 3
DIFFUSION_CODES = {"none": DIFFUSION_NONE, "molteni": DIFFUSION_MOLTENI,
                   "fourtakas": DIFFUSION_FOURTAKAS, "antuono": DIFFUSION_ANTUONO}

# physics.scheme: the equations above, or the Riemann solver's (:mod:`surfview.physics.riemann`)
SCHEME_MONAGHAN = 0
SCHEME_RIEMANN = 1
SCHEME_CODES = {"monaghan": SCHEME_MONAGHAN, "riemann": SCHEME_RIEMANN}


class FluidConstants(NamedTuple):
    """The fluid model's constants as the kernels take them (one argument, not a dozen)."""

    h: float  # smoothing length [m]
    rho0: float  # reference density [kg/m^3]
    c: float  # numerical sound speed [m/s]
    b: float  # Tait B = c^2 rho0 / gamma [Pa]
    gamma: float  # Tait exponent
    gravity: tuple  # (gx, gy, gz) [m/s^2]
    alpha: float  # artificial viscosity, linear term
    beta: float  # artificial viscosity, quadratic term
    wall_viscosity: float  # factor of the viscosity between fluid and a solid
    diffusion: int  # DIFFUSION_* code
    delta: float  # delta-SPH coefficient
    shifting: float = 0.0  # particle shifting coefficient A (0: none)
    shift_limit: float = 0.0  # the largest shift of a step [m]
    scheme: int = SCHEME_MONAGHAN  # SCHEME_* code: these equations, or the Riemann solver's

    @property
    def needs_moments(self) -> bool:
        """Whether a step runs the kernel sums of :mod:`surfview.physics.regularisation`
        (:func:`moments_needed`, its Python function: no compiled call a step)."""
        return moments_needed.py_func(self)


@nb.njit(cache=True, nogil=True)
def moments_needed(k) -> bool:
    """Whether a step with the constants ``k`` runs the kernel sums of
    :mod:`surfview.physics.regularisation`: Antuono's diffusion needs their gradient (in the
    present scheme: the Riemann scheme reads no diffusion), shifting their grad C and div r,
    either alone."""
    antuono = k.diffusion == DIFFUSION_ANTUONO and k.scheme == SCHEME_MONAGHAN
    return antuono or k.shifting > 0.0


@nb.njit(inline="always")
def coloured_chunks(n, chunk_len, colour):
    """How many chunks of ``chunk_len`` slots have this colour (0: even chunks, 1: odd).

    The force loops scatter each pair into both of its particles. A pair found in chunk c
    touches only chunks c and c + 1 (see :mod:`surfview.physics.neighbours`), so the even
    chunks run in parallel, then the odd ones, and no two threads write the same particle::

        for colour in range(2):
            for q in nb.prange(coloured_chunks(n, chunk_len, colour)):
                for s in range(*chunk_slots(q, colour, chunk_len, n)):
    """
    return ((n + chunk_len - 1) // chunk_len - colour + 1) // 2


@nb.njit(inline="always")
def chunk_slots(q, colour, chunk_len, n):
    """First and past-the-last slot of the q-th chunk of this colour."""
    chunk = 2 * q + colour
    return chunk * chunk_len, min(n, (chunk + 1) * chunk_len)


@nb.njit(inline="always", cache=True, fastmath=True)
def tait_pressure(rho: float, rho0: float, b: float, gamma: float) -> float:
    """Paper Eq. 12 with B = c^2 rho0 / gamma."""
    return b * ((rho / rho0) ** gamma - 1.0)


@nb.njit(inline="always")
def _feels_force(k) -> bool:
    return k == FLUID or k == BODY


# -- pair formulas ---------------------------------------------------------------------------
# Scalars in, scalars out: the CPU kernels below (pairwise scatter over the neighbour list) and
# the GPU kernels of :mod:`surfview.physics.cuda` (per-particle gather over cells) both
# call these, so each equation is written once.


@nb.njit(inline="always", cache=True, fastmath=True)
def offset_to(xi, yi, zi, pos, j):
    """r_ij = r_i - r_j and |r_ij|^2 from particle i at (xi, yi, zi) to row j of ``pos``."""
    dx = xi - pos[j, 0]
    dy = yi - pos[j, 1]
    dz = zi - pos[j, 2]
    return dx, dy, dz, dx * dx + dy * dy + dz * dz


@nb.njit(inline="always", cache=True, fastmath=True)
def momentum_pair(r2, vr, rho_i, rho_j, p_i, p_j, solid, h, c, alpha, beta, wall_viscosity,
                  eta2):
    """S_ij (dW/dr)/r of one pair, so that i receives -m_j S_ij (dW/dr)/r r_ij (paper Eq. 11
    with Monaghan's Pi_ij). ``vr`` = u_ij . r_ij, ``p_i`` = p_i/rho_i^2, ``solid``: one end is
    a wall or the board."""
    f = cubic_dwdr_over_r(math.sqrt(r2), h)
    # Viscosity acts only on approaching pairs: min(vr, 0), not a branch that would mispredict
    # half the time.
    mu = h * min(vr, 0.0) / (r2 + eta2)
    visc = (-alpha * c * mu + beta * mu * mu) * 2.0 / (rho_i + rho_j)
    press = p_i + p_j
    if solid:
        # (a ghost is water beyond the open boundary, not a solid)
        visc *= wall_viscosity
        # a wall or the board never pulls fluid: against a solid, the fluid's own tension
        # (p < 0) is dropped, else a particle sticks to it
        press = max(p_i, 0.0) + max(p_j, 0.0)
    return (press + visc) * f


@nb.njit(inline="always", cache=True, fastmath=True)
def hydrostatic_diffusion_factor(diffusion, rho0, c):
    """rho0/c^2 for Fourtakas' diffusion (rho^H_ji = rho0 g . r_ji / c^2), else 0."""
    hydro = rho0 / (c * c) if diffusion == DIFFUSION_FOURTAKAS else 0.0
    return hydro


@nb.njit(inline="always", cache=True, fastmath=True)
def diffusion_pair(rho_i, rho_j, g_dot_r, f, r2, eta2):
    """(rho_j - rho_i - rho^H_ji) psi_ij of the delta-SPH term, psi_ij = (r_ji . grad_i W_ij)
    /(|r_ij|^2 + eta^2) = -f r2/(r2 + eta2); ``g_dot_r`` = (rho0/c^2) g . r_ij (0 for
    Molteni), so that -rho^H_ji = +g_dot_r."""
    psi = -f * r2 / (r2 + eta2)
    return (rho_j - rho_i + g_dot_r) * psi


@nb.njit(inline="always", cache=True, fastmath=True)
def boundary_state(weight, p_sum, g_sum, rho0, b, inv_gamma):
    """The density a wall or board particle takes from its extrapolated pressure p (clamped at
    0: walls push, never pull), and p/rho^2; rho0 and 0 with no fluid within 2h. (p is the
    pressure the Tait EOS gives for that density, so it is not computed again from it.)"""
    if weight > 0.0:
        p = max((p_sum + g_sum) / weight, 0.0)
        rho = rho0 * (p / b + 1.0) ** inv_gamma
        return rho, p / (rho * rho)
    return rho0, 0.0


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def momentum(pos, vel, rho, mass, kind, p_over_rho2, order, pairs, count, solid_from, chunk_len,
             k, acc):
    """Acceleration of every fluid particle (paper Eq. 11 plus artificial viscosity).

    Each listed pair (i, j) is evaluated once: with S_ij = p_i/rho_i^2 + p_j/rho_j^2 + Pi_ij,
    symmetric in i and j, and grad_j W_ji = -grad_i W_ij, particle i receives
    -m_j S_ij grad_i W_ij and j receives +m_i S_ij grad_i W_ij. Walls and ghosts receive nothing;
    board particles receive the same SPH term (without gravity), so that the force on the board,
    mass times that acceleration, is exactly the reaction of what the fluid receives from it.
    ``k`` is the :class:`FluidConstants`. Slots run in coloured chunks (:func:`coloured_chunks`);
    a slot's pairs with a solid end are those from ``solid_from`` on (:mod:`neighbours`).
    """
    n = pos.shape[0]
    h, c, alpha, beta, wall_viscosity = k.h, k.c, k.alpha, k.beta, k.wall_viscosity
    gravity = k.gravity
    for i in nb.prange(n):
        fluid_i = kind[i] == FLUID
        acc[i, 0] = gravity[0] if fluid_i else 0.0
        acc[i, 1] = gravity[1] if fluid_i else 0.0
        acc[i, 2] = gravity[2] if fluid_i else 0.0
    eta2 = 0.01 * h * h
    for colour in range(2):
        for q in nb.prange(coloured_chunks(n, chunk_len, colour)):
            for s in range(*chunk_slots(q, colour, chunk_len, n)):
                i = order[s]
                xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
                ui, vi, wi = vel[i, 0], vel[i, 1], vel[i, 2]
                rho_i = rho[i]
                pi = p_over_rho2[i]
                m_i = mass[i]
                ax = 0.0
                ay = 0.0
                az = 0.0
                ends = (solid_from[s], count[s])  # pairs of fluid, then with a solid end
                for part in range(2):
                    solid = part == 1
                    for slot in range(0 if part == 0 else ends[0], ends[part]):
                        j = pairs[s, slot]
                        dx, dy, dz, r2 = offset_to(xi, yi, zi, pos, j)
                        vr = ((ui - vel[j, 0]) * dx + (vi - vel[j, 1]) * dy
                              + (wi - vel[j, 2]) * dz)
                        sij = momentum_pair(r2, vr, rho_i, rho[j], pi, p_over_rho2[j], solid, h,
                                            c, alpha, beta, wall_viscosity, eta2)
                        sj = mass[j] * sij
                        ax -= sj * dx
                        ay -= sj * dy
                        az -= sj * dz
                        if _feels_force(kind[j]):
                            si = m_i * sij
                            acc[j, 0] += si * dx
                            acc[j, 1] += si * dy
                            acc[j, 2] += si * dz
                if _feels_force(kind[i]):
                    acc[i, 0] += ax
                    acc[i, 1] += ay
                    acc[i, 2] += az


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def paper_body_pressure(pos, mass, kind, p_over_rho2, order, pairs, count, solid_from, chunk_len,
                        h, body_pressure):
    """The pressure sum of paper Eq. 20 on every board particle, from its fluid neighbours:

        body_pressure_i = - sum_j m_j p_j / rho_j^2 grad_i W_ij

    (zero on the other particles). Only ``board.coupling: paper`` uses it, so it is a pass
    of its own that the default coupling never runs.
    """
    n = pos.shape[0]
    for i in nb.prange(n):
        body_pressure[i, 0] = 0.0
        body_pressure[i, 1] = 0.0
        body_pressure[i, 2] = 0.0
    for colour in range(2):
        for q in nb.prange(coloured_chunks(n, chunk_len, colour)):
            for s in range(*chunk_slots(q, colour, chunk_len, n)):
                i = order[s]
                for slot in range(solid_from[s], count[s]):  # (the pairs with a solid end)
                    j = pairs[s, slot]
                    if kind[i] == BODY:
                        b, f = i, j
                    elif kind[j] == BODY:
                        b, f = j, i
                    else:
                        continue
                    if kind[f] != FLUID:
                        continue
                    dx = pos[b, 0] - pos[f, 0]
                    dy = pos[b, 1] - pos[f, 1]
                    dz = pos[b, 2] - pos[f, 2]
                    sp = mass[f] * p_over_rho2[f] * cubic_dwdr_over_r(
                        math.sqrt(dx * dx + dy * dy + dz * dz), h)
                    body_pressure[b, 0] -= sp * dx
                    body_pressure[b, 1] -= sp * dy
                    body_pressure[b, 2] -= sp * dz


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def continuity(pos, vel, rho, volume, density_gradient, kind, order, pairs, count, chunk_len, k,
               drho):
    """Density rate of every fluid particle (paper Eq. 10 plus delta-SPH); the other kinds'
    densities come from :func:`boundary_pressure` (walls, board) or stay fixed (ghosts), so
    their rows of ``drho`` are left at 0.

    ``volume`` is m/rho of every particle, computed once per step. Each pair is evaluated once:
    u_ij . grad_i W_ij and the diffusion factor psi_ij = (r_ji . grad_i W_ij)/|r_ij|^2 are the
    same seen from j, so i gains rho_i V_j u_ij.grad W + D-term and j gains rho_j V_i u_ij.grad W
    with the opposite density difference. ``k`` is the :class:`FluidConstants`;
    ``density_gradient`` [n, 3] is <grad rho> of :func:`surfview.physics.regularisation.
    finish_moments`, read with Antuono's
    diffusion only (any array otherwise).
    """
    n = pos.shape[0]
    h, c, rho0, gravity, diffusion, delta = k.h, k.c, k.rho0, k.gravity, k.diffusion, k.delta
    antuono = diffusion == DIFFUSION_ANTUONO
    for i in nb.prange(n):
        drho[i] = 0.0
    eta2 = 0.01 * h * h
    diff_coef = 2.0 * delta * h * c
    hydro = hydrostatic_diffusion_factor(diffusion, rho0, c)
    gx, gy, gz = gravity[0] * hydro, gravity[1] * hydro, gravity[2] * hydro
    for colour in range(2):
        for q in nb.prange(coloured_chunks(n, chunk_len, colour)):
            for s in range(*chunk_slots(q, colour, chunk_len, n)):
                i = order[s]
                xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
                ui, vi, wi = vel[i, 0], vel[i, 1], vel[i, 2]
                rho_i = rho[i]
                vol_i = volume[i]
                fluid_i = kind[i] == FLUID
                diffuse = diffusion != DIFFUSION_NONE and fluid_i
                gi0 = gi1 = gi2 = 0.0
                if antuono:
                    gi0 = density_gradient[i, 0]
                    gi1 = density_gradient[i, 1]
                    gi2 = density_gradient[i, 2]
                div_i = 0.0
                diff_i = 0.0
                for slot in range(count[s]):
                    j = pairs[s, slot]
                    dx, dy, dz, r2 = offset_to(xi, yi, zi, pos, j)
                    f = cubic_dwdr_over_r(math.sqrt(r2), h)
                    vrf = ((ui - vel[j, 0]) * dx + (vi - vel[j, 1]) * dy
                           + (wi - vel[j, 2]) * dz) * f
                    div_i += volume[j] * vrf
                    rate_j = rho[j] * vol_i * vrf
                    if diffuse and kind[j] == FLUID:
                        if antuono:  # (<grad rho>_i + <grad rho>_j) . r_ij / 2
                            g_dot_r = 0.5 * ((gi0 + density_gradient[j, 0]) * dx
                                             + (gi1 + density_gradient[j, 1]) * dy
                                             + (gi2 + density_gradient[j, 2]) * dz)
                        else:
                            g_dot_r = gx * dx + gy * dy + gz * dz
                        d_ji = diffusion_pair(rho_i, rho[j], g_dot_r, f, r2, eta2)
                        diff_i += d_ji * volume[j]
                        rate_j -= diff_coef * d_ji * vol_i
                    if kind[j] == FLUID:
                        drho[j] += rate_j
                if fluid_i:
                    drho[i] += rho_i * div_i + diff_coef * diff_i


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def boundary_pressure(pos, rho, kind, order, pairs, count, solid_from, chunk_len, k, body_motion,
                      weight, p_sum, g_sum, p_over_rho2, volume, mass):
    """Pressure of wall and board particles extrapolated from the fluid (Adami et al. 2012):

        p_w = [sum_f p_f W_wf + (g - a_w) . sum_f rho_f (r_w - r_f) W_wf] / sum_f W_wf

    clamped at 0 (walls push, never pull), and the density that the Tait EOS gives for it.
    a_w is 0 for walls and, for a board particle at r = x_w - X_c from the board's centre of
    mass, its own rigid-body acceleration

        a_w = A + alpha x r + omega x (omega x r)

    with ``body_motion`` the :class:`surfview.physics.rigid_body.BodyMotion` stored flat: the
    centre of mass's acceleration A and the angular acceleration alpha over the last step, the
    angular velocity omega and the centre X_c now. (Using A alone for every particle misses the
    ends' alpha x r, as large as g when the weight shift saturates.) A boundary particle with no
    fluid within 2h keeps rho0. Unlike a density integrated by the continuity equation (dynamic
    boundary particles), this leaves no gap between fluid and boundary, so a submerged body
    feels rho0 V g. ``k`` is the :class:`FluidConstants`.

    It is the first pass over the particles in a step, so it also sets p/rho^2 and the volume
    m/rho of the fluid and ghost particles from their densities (p from :func:`tait_pressure`):
    nothing else computes them, so a step needs no refresh of them after particles
    were removed, added, reordered or had their density reset.
    """
    n = pos.shape[0]
    h, rho0, b, gamma, gravity = k.h, k.rho0, k.b, k.gamma, k.gravity
    for i in nb.prange(n):
        weight[i] = 0.0
        p_sum[i] = 0.0
        g_sum[i] = 0.0
        if kind[i] == FLUID or kind[i] == GHOST:
            r = rho[i]
            p_over_rho2[i] = tait_pressure(r, rho0, b, gamma) / (r * r)
            volume[i] = mass[i] / r
    for colour in range(2):
        for q in nb.prange(coloured_chunks(n, chunk_len, colour)):
            for s in range(*chunk_slots(q, colour, chunk_len, n)):
                i = order[s]
                ki = kind[i]
                # only the pairs of fluid and a wall or board particle (a ghost's none)
                for slot in range(solid_from[s], count[s]):
                    j = pairs[s, slot]
                    if ki == FLUID:
                        w, f = j, i
                    else:
                        w, f = i, j
                    xw, yw, zw = pos[w, 0], pos[w, 1], pos[w, 2]
                    dx, dy, dz, r2 = offset_to(xw, yw, zw, pos, f)
                    wk = cubic_w(math.sqrt(r2), h)
                    ax, ay, az = 0.0, 0.0, 0.0
                    if kind[w] == BODY:
                        # (read here: a parallel loop cannot take a tuple of tuples in)
                        ax, ay, az = rigid_acceleration(body_motion_at(body_motion, 0), xw, yw,
                                                        zw)
                    rf = rho[f]
                    weight[w] += wk
                    # (the fluid's p/rho^2, set above: no power per pair)
                    p_sum[w] += p_over_rho2[f] * rf * rf * wk
                    g_sum[w] += rf * wk * ((gravity[0] - ax) * dx + (gravity[1] - ay) * dy
                                           + (gravity[2] - az) * dz)
    inv_gamma = 1.0 / gamma
    for i in nb.prange(n):
        if kind[i] == WALL or kind[i] == BODY:
            r, p_r2 = boundary_state(weight[i], p_sum[i], g_sum[i], rho0, b, inv_gamma)
            rho[i] = r
            p_over_rho2[i] = p_r2
            volume[i] = mass[i] / r


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def kick(vel, acc, kind, dt):
    """u <- u + dt a for fluid particles."""
    for i in nb.prange(vel.shape[0]):
        if kind[i] == FLUID:
            vel[i, 0] += dt * acc[i, 0]
            vel[i, 1] += dt * acc[i, 1]
            vel[i, 2] += dt * acc[i, 2]


# Columns of the per-step statistics returned by drift_and_update.
STAT_MAX_SPEED2 = 0
STAT_MAX_ACC2 = 1
STAT_MIN_RHO = 2
STAT_MAX_RHO = 3
STAT_NOT_FINITE = 4
STAT_OUTSIDE = 5
N_STATS = 6


@nb.njit(inline="always", cache=True)
def no_stats():
    """The statistics of no particle, in the STAT_* order: what :func:`fluid_step` folds into."""
    return 0.0, 0.0, math.inf, -math.inf, 0.0, 0.0


@nb.njit(inline="always", cache=True)
def drift(i, pos, vel, dt):
    """x_i <- x_i + dt u_i (a ghost: fixed density and velocity; it drifts and stays a
    neighbour)."""
    for d in range(3):
        pos[i, d] += dt * vel[i, d]


@nb.njit(inline="always", cache=True)
def fluid_step(i, pos, vel, acc, rho, drho, dt, lower, upper, stats):
    """rho_i <- rho_i + dt drho_i and x_i <- x_i + dt u_i of fluid particle i; ``stats``
    (STAT_* order) with it folded in: |u|^2 and |a|^2 into their maxima, rho into
    the min and max, a non-finite value and each coordinate outside lower..upper counted. Both
    backends' updates call it; only how they reduce the statistics differs (the CPU per chunk
    of particles, the GPU per block in shared memory)."""
    r = rho[i] + dt * drho[i]
    rho[i] = r
    s2 = 0.0
    a2 = 0.0
    outside = 0.0
    for d in range(3):
        x = pos[i, d] + dt * vel[i, d]
        pos[i, d] = x
        s2 += vel[i, d] * vel[i, d]
        a2 += acc[i, d] * acc[i, d]
        if x < lower[d] or x > upper[d]:
            outside += 1.0
    bad = 0.0 if math.isfinite(s2) and math.isfinite(a2) and math.isfinite(r) else 1.0
    return (max(stats[STAT_MAX_SPEED2], s2), max(stats[STAT_MAX_ACC2], a2),
            min(stats[STAT_MIN_RHO], r), max(stats[STAT_MAX_RHO], r),
            stats[STAT_NOT_FINITE] + bad, stats[STAT_OUTSIDE] + outside)


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=False)
def drift_and_update(pos, vel, acc, rho, drho, kind, dt, lower, upper, n_chunks):
    """rho <- rho + dt drho for fluid, x <- x + dt u for fluid and ghosts (ghosts keep their
    density). Walls and board particles take their density from :func:`boundary_pressure`
    and are placed by the rigid body, not here; p/rho^2 and m/rho of the new densities are
    computed where the next step first reads them (:func:`boundary_pressure`).

    Returns per-chunk statistics [n_chunks, N_STATS] over the fluid: max speed^2, max |a|^2,
    min and max density, the number of non-finite values and of particles outside the domain.
    (``fastmath`` is off here so that the NaN test is not optimised away.)
    """
    n = pos.shape[0]
    stats = np.zeros((n_chunks, N_STATS))
    chunk = (n + n_chunks - 1) // n_chunks
    for ch in nb.prange(n_chunks):
        folded = no_stats()
        for i in range(ch * chunk, min(n, (ch + 1) * chunk)):
            kd = kind[i]
            if kd == GHOST:
                drift(i, pos, vel, dt)
            elif kd == FLUID:  # (walls and the board: boundary_pressure and the rigid body)
                folded = fluid_step(i, pos, vel, acc, rho, drho, dt, lower, upper, folded)
        for q in range(N_STATS):
            stats[ch, q] = folded[q]
    return stats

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
  rho^H_ji = rho0 g . r_ji / c^2 (relative difference < 1e-3 of a term that is itself small),
  which saves a power per pair. The term acts between fluid particles only, as in DualSPHysics.
* Walls are dynamic boundary particles (Crespo et al. 2007): fixed in place, their density follows
  the continuity equation from the fluid around them and their pressure the same EOS, so an
  approaching fluid particle compresses the wall and is pushed back by ordinary SPH pressure. A
  wall density is not allowed below rho0, so walls push but never pull.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .kernel import cubic_dwdr_over_r
from .neighbours import FLUID, WALL

DIFFUSION_NONE = 0
DIFFUSION_MOLTENI = 1
DIFFUSION_FOURTAKAS = 2
DIFFUSION_CODES = {"none": DIFFUSION_NONE, "molteni": DIFFUSION_MOLTENI,
                   "fourtakas": DIFFUSION_FOURTAKAS}


@nb.njit(inline="always", cache=True, fastmath=True)
def tait_pressure(rho: float, rho0: float, b: float, gamma: float) -> float:
    """Paper Eq. 12 with B = c^2 rho0 / gamma."""
    return b * ((rho / rho0) ** gamma - 1.0)


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def pressure_terms(rho, mass, rho0, b, gamma, p_over_rho2, volume):
    """p_i / rho_i^2, which the symmetric momentum equation sums, and the volume m_i / rho_i."""
    for i in nb.prange(rho.shape[0]):
        r = rho[i]
        p_over_rho2[i] = tait_pressure(r, rho0, b, gamma) / (r * r)
        volume[i] = mass[i] / r


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def momentum(pos, vel, rho, mass, kind, p_over_rho2, neighbours, count, h, c, alpha, beta,
             gravity, acc):
    """Acceleration of every fluid particle (paper Eq. 11 plus artificial viscosity)."""
    eta2 = 0.01 * h * h
    for i in nb.prange(pos.shape[0]):
        if kind[i] != FLUID:
            acc[i, 0] = 0.0
            acc[i, 1] = 0.0
            acc[i, 2] = 0.0
            continue
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        ui, vi, wi = vel[i, 0], vel[i, 1], vel[i, 2]
        rho_i = rho[i]
        pi = p_over_rho2[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(count[i]):
            j = neighbours[i, k]
            dx = xi - pos[j, 0]
            dy = yi - pos[j, 1]
            dz = zi - pos[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            f = cubic_dwdr_over_r(math.sqrt(r2), h)
            vr = (ui - vel[j, 0]) * dx + (vi - vel[j, 1]) * dy + (wi - vel[j, 2]) * dz
            # Viscosity acts only on approaching pairs: min(vr, 0) instead of a branch that
            # would mispredict half the time.
            mu = h * min(vr, 0.0) / (r2 + eta2)
            s = pi + p_over_rho2[j] + (-alpha * c * mu + beta * mu * mu) * 2.0 / (rho_i + rho[j])
            s *= mass[j] * f
            ax -= s * dx
            ay -= s * dy
            az -= s * dz
        acc[i, 0] = ax + gravity[0]
        acc[i, 1] = ay + gravity[1]
        acc[i, 2] = az + gravity[2]


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def continuity(pos, vel, rho, volume, kind, neighbours, count, h, c, rho0, gravity, diffusion,
               delta, drho):
    """Density rate of every fluid and wall particle (paper Eq. 10 plus delta-SPH).

    ``volume`` is m/rho of every particle, computed once per step.
    """
    eta2 = 0.01 * h * h
    diff_coef = 2.0 * delta * h * c
    hydro = rho0 / (c * c)
    gx, gy, gz = gravity[0] * hydro, gravity[1] * hydro, gravity[2] * hydro
    if diffusion != DIFFUSION_FOURTAKAS:
        gx, gy, gz = 0.0, 0.0, 0.0
    for i in nb.prange(pos.shape[0]):
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        ui, vi, wi = vel[i, 0], vel[i, 1], vel[i, 2]
        rho_i = rho[i]
        diffuse = diffusion != DIFFUSION_NONE and kind[i] == FLUID
        div = 0.0
        diff = 0.0
        for k in range(count[i]):
            j = neighbours[i, k]
            dx = xi - pos[j, 0]
            dy = yi - pos[j, 1]
            dz = zi - pos[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            f = cubic_dwdr_over_r(math.sqrt(r2), h)
            vf = volume[j] * f
            vr = (ui - vel[j, 0]) * dx + (vi - vel[j, 1]) * dy + (wi - vel[j, 2]) * dz
            div += vr * vf
            if diffuse:
                # rho_j - rho_i (- rho0 g . r_ji / c^2 for Fourtakas, r_ji = -(dx, dy, dz)),
                # times (r_ji . grad_i W)/|r|^2 = -f r2/(r2 + eta2); fluid pairs only.
                drho_ji = rho[j] - rho_i + gx * dx + gy * dy + gz * dz
                diff -= (kind[j] == FLUID) * drho_ji * vf * r2 / (r2 + eta2)
        drho[i] = rho_i * div + diff_coef * diff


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


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=False)
def drift_and_update(pos, vel, acc, rho, drho, mass, kind, p_over_rho2, volume, dt, rho0, b,
                     gamma, lower, upper, n_chunks):
    """rho <- rho + dt drho (walls kept >= rho0), x <- x + dt u for fluid, the new p/rho^2 and
    volume m/rho.

    Returns per-chunk statistics [n_chunks, N_STATS] over the fluid: max speed^2, max |a|^2,
    min and max density, the number of non-finite values and of particles outside the domain.
    (``fastmath`` is off here so that the NaN test is not optimised away.)
    """
    n = pos.shape[0]
    stats = np.zeros((n_chunks, N_STATS))
    chunk = (n + n_chunks - 1) // n_chunks
    for ch in nb.prange(n_chunks):
        vmax2 = 0.0
        amax2 = 0.0
        rmin = np.inf
        rmax = -np.inf
        bad = 0.0
        outside = 0.0
        for i in range(ch * chunk, min(n, (ch + 1) * chunk)):
            r = rho[i] + dt * drho[i]
            if kind[i] == WALL:
                r = max(r, rho0)
            rho[i] = r
            p_over_rho2[i] = tait_pressure(r, rho0, b, gamma) / (r * r)
            volume[i] = mass[i] / r
            if kind[i] != FLUID:
                continue
            s2 = 0.0
            a2 = 0.0
            for d in range(3):
                x = pos[i, d] + dt * vel[i, d]
                pos[i, d] = x
                s2 += vel[i, d] * vel[i, d]
                a2 += acc[i, d] * acc[i, d]
                if x < lower[d] or x > upper[d]:
                    outside += 1.0
            if not (math.isfinite(s2) and math.isfinite(a2) and math.isfinite(r)):
                bad += 1.0
            vmax2 = max(vmax2, s2)
            amax2 = max(amax2, a2)
            rmin = min(rmin, r)
            rmax = max(rmax, r)
        stats[ch, STAT_MAX_SPEED2] = vmax2
        stats[ch, STAT_MAX_ACC2] = amax2
        stats[ch, STAT_MIN_RHO] = rmin
        stats[ch, STAT_MAX_RHO] = rmax
        stats[ch, STAT_NOT_FINITE] = bad
        stats[ch, STAT_OUTSIDE] = outside
    return stats

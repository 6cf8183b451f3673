"""The kernel sums behind two of delta-SPH's remedies, in one pass over the pairs: Antuono et
al.'s (2010) renormalised density gradient, which their density diffusion subtracts
(``physics.density_diffusion: antuono``), and Lind et al.'s (2012) particle shifting
(``physics.shifting``), each step's displacement toward where the particles are sparser. The
equations are in :mod:`surfview.physics.fluid`'s docstring; a step runs
:func:`particle_moments`, then :func:`finish_moments`, before the continuity equation (which
reads the gradient) and :func:`apply_shift` before the drift.
"""

from __future__ import annotations

import math

import numba as nb

from .fluid import DIFFUSION_ANTUONO, chunk_slots, coloured_chunks
from .kernel import cubic_dwdr_over_r
from .particles import FLUID

# Columns of particle_moments' rows: L_i's six distinct entries (it is symmetric), the raw
# density gradient, grad C and div r.
M_XX, M_XY, M_XZ, M_YY, M_YZ, M_ZZ = 0, 1, 2, 3, 4, 5
M_GRAD_RHO = 6
M_GRAD_C = 9
M_DIV_R = 12
N_MOMENTS = 13
FREE_SURFACE_DIV_R = 2.75  # div r below which a particle is at the free surface (3-D)
SINGULAR_L = 1e-2  # det L_i below which <grad rho>_i is taken as 0 (a splash's few neighbours)


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def particle_moments(pos, rho, volume, kind, order, pairs, count, solid_from, chunk_len, h,
                     moments):
    """Kernel sums over each fluid particle's neighbours, into ``moments`` [n, N_MOMENTS]:

        L_i        = sum_j V_j r_ji (x) grad_i W_ij           (fluid and ghost neighbours)
        g_i        = sum_j V_j (rho_j - rho_i) grad_i W_ij    (fluid and ghost neighbours)
        grad C_i   = sum_j V_j grad_i W_ij                    (every neighbour)
        div r_i    = sum_j V_j r_ji . grad_i W_ij             (every neighbour)

    L_i and g_i give Antuono et al.'s (2010) renormalised gradient <grad rho>_i = L_i^-1 g_i,
    grad C_i and div r_i the shifting of Lind et al. (2012) (:func:`finish_moments`). With
    grad_i W_ij = f r_ij, L_i = -sum_j V_j f r_ij (x) r_ij is symmetric, and each pair adds
    the same L and g terms to both ends (r_ji and grad W both change sign, as does rho_j -
    rho_i, with it), grad C the opposite one; rows of other kinds are left at 0.
    """
    n = pos.shape[0]
    for i in nb.prange(n):
        for c in range(N_MOMENTS):
            moments[i, c] = 0.0
    for colour in range(2):
        for q in nb.prange(coloured_chunks(n, chunk_len, colour)):
            for s in range(*chunk_slots(q, colour, chunk_len, n)):
                i = order[s]
                fluid_i = kind[i] == FLUID
                xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
                rho_i = rho[i]
                vol_i = volume[i]
                lxx = lxy = lxz = lyy = lyz = lzz = 0.0
                g0 = g1 = g2 = c0 = c1 = c2 = div = 0.0
                ends = (solid_from[s], count[s])  # pairs of fluid, then with a solid end
                for part in range(2):
                    for slot in range(0 if part == 0 else ends[0], ends[part]):
                        j = pairs[s, slot]
                        fluid_j = kind[j] == FLUID
                        if not (fluid_i or fluid_j):
                            continue
                        dx = xi - pos[j, 0]
                        dy = yi - pos[j, 1]
                        dz = zi - pos[j, 2]
                        r2 = dx * dx + dy * dy + dz * dz
                        f = cubic_dwdr_over_r(math.sqrt(r2), h)
                        drho = rho[j] - rho_i
                        if fluid_i:
                            vf = volume[j] * f
                            c0 += vf * dx
                            c1 += vf * dy
                            c2 += vf * dz
                            div -= vf * r2
                            if part == 0:
                                lxx -= vf * dx * dx
                                lxy -= vf * dx * dy
                                lxz -= vf * dx * dz
                                lyy -= vf * dy * dy
                                lyz -= vf * dy * dz
                                lzz -= vf * dz * dz
                                g0 += drho * vf * dx
                                g1 += drho * vf * dy
                                g2 += drho * vf * dz
                        if fluid_j:
                            vf = vol_i * f
                            row = moments[j]
                            row[M_GRAD_C] -= vf * dx
                            row[M_GRAD_C + 1] -= vf * dy
                            row[M_GRAD_C + 2] -= vf * dz
                            row[M_DIV_R] -= vf * r2
                            if part == 0:
                                row[M_XX] -= vf * dx * dx
                                row[M_XY] -= vf * dx * dy
                                row[M_XZ] -= vf * dx * dz
                                row[M_YY] -= vf * dy * dy
                                row[M_YZ] -= vf * dy * dz
                                row[M_ZZ] -= vf * dz * dz
                                row[M_GRAD_RHO] += drho * vf * dx
                                row[M_GRAD_RHO + 1] += drho * vf * dy
                                row[M_GRAD_RHO + 2] += drho * vf * dz
                if fluid_i:
                    row = moments[i]
                    row[M_XX] += lxx
                    row[M_XY] += lxy
                    row[M_XZ] += lxz
                    row[M_YY] += lyy
                    row[M_YZ] += lyz
                    row[M_ZZ] += lzz
                    row[M_GRAD_RHO] += g0
                    row[M_GRAD_RHO + 1] += g1
                    row[M_GRAD_RHO + 2] += g2
                    row[M_GRAD_C] += c0
                    row[M_GRAD_C + 1] += c1
                    row[M_GRAD_C + 2] += c2
                    row[M_DIV_R] += div


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def finish_moments(moments, vel, kind, k, dt, density_gradient, shift):
    """From :func:`particle_moments`' sums, for every fluid particle: Antuono's renormalised
    gradient <grad rho>_i = L_i^-1 g_i into ``density_gradient`` (0 where det L_i is below
    SINGULAR_L, a splash's few neighbours, and with another diffusion), and the shift

        delta r_i = -A h |u_i| dt f_i grad C_i,  f_i = clamp((div r_i - 2.75) / 0.25, 0, 1)

    capped at |delta r_i| <= k.shift_limit, into ``shift`` (0 with A = 0). ``vel`` is the
    kicked velocity the drift moves the particle with. Returns the largest |delta r_i|.
    """
    n = moments.shape[0]
    antuono = k.diffusion == DIFFUSION_ANTUONO
    coef = k.shifting * k.h * dt
    limit = k.shift_limit
    for i in nb.prange(n):
        density_gradient[i, 0] = 0.0
        density_gradient[i, 1] = 0.0
        density_gradient[i, 2] = 0.0
        shift[i, 0] = 0.0
        shift[i, 1] = 0.0
        shift[i, 2] = 0.0
        if kind[i] != FLUID:
            continue
        if antuono:
            a, b, c = moments[i, M_XX], moments[i, M_XY], moments[i, M_XZ]
            d, e, f = moments[i, M_YY], moments[i, M_YZ], moments[i, M_ZZ]
            # the inverse of the symmetric [[a b c] [b d e] [c e f]] by its cofactors
            c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
            det = a * c00 + b * c01 + c * c02
            if det > SINGULAR_L:
                c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
                g0, g1, g2 = (moments[i, M_GRAD_RHO], moments[i, M_GRAD_RHO + 1],
                              moments[i, M_GRAD_RHO + 2])
                density_gradient[i, 0] = (c00 * g0 + c01 * g1 + c02 * g2) / det
                density_gradient[i, 1] = (c01 * g0 + c11 * g1 + c12 * g2) / det
                density_gradient[i, 2] = (c02 * g0 + c12 * g1 + c22 * g2) / det
        if coef > 0.0:
            surface = min(max((moments[i, M_DIV_R] - FREE_SURFACE_DIV_R)
                              / (3.0 - FREE_SURFACE_DIV_R), 0.0), 1.0)
            speed = math.sqrt(vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2)
            scale = -coef * speed * surface
            s0 = scale * moments[i, M_GRAD_C]
            s1 = scale * moments[i, M_GRAD_C + 1]
            s2 = scale * moments[i, M_GRAD_C + 2]
            size = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
            if size > limit:
                s0, s1, s2 = s0 * limit / size, s1 * limit / size, s2 * limit / size
            shift[i, 0] = s0
            shift[i, 1] = s1
            shift[i, 2] = s2
    largest = 0.0
    if coef > 0.0:
        for i in range(n):
            largest = max(largest, shift[i, 0] ** 2 + shift[i, 1] ** 2 + shift[i, 2] ** 2)
    return math.sqrt(largest)


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def apply_shift(pos, shift, kind):
    """x <- x + delta r for fluid particles (:func:`finish_moments`' shift)."""
    for i in nb.prange(pos.shape[0]):
        if kind[i] == FLUID:
            pos[i, 0] += shift[i, 0]
            pos[i, 1] += shift[i, 1]
            pos[i, 2] += shift[i, 2]

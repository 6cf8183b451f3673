"""Weakly compressible SPH on a low-dissipation Riemann solver, ``physics.scheme: riemann``.

Zhang, Hu & Adams (2017), "A weakly compressible SPH method based on a low-dissipation Riemann
solver", J. Comput. Phys. 335, 605-620, the scheme SPHinXsys runs. Indices and flat arrays as in
:mod:`surfview.physics.fluid`: r_ij = r_i - r_j, grad_i W_ij = f r_ij with f = (dW/dr)/r.

* Between particles i and j, along e_ij = -r_ij/|r_ij| (from i to j), a one-dimensional
  Riemann problem with the left state (rho_i, U_L = u_i . e_ij, p_i) and the right state
  (rho_j, U_R = u_j . e_ij, p_j), solved by its linearised (acoustic) solution, with the
  limiter beta on the pressure's dissipation only (their Eqs. 14-16 and 22):
      U* = (U_L + U_R)/2 + (p_i - p_j) / (2 rho_ij c)
      P* = (p_i + p_j)/2 + beta rho_ij (U_L - U_R) / 2,   beta = min(eta max(U_L - U_R, 0), c)
  with rho_ij = (rho_i + rho_j)/2, c the numerical sound speed and eta = 3: P* dissipates
  only where the pair approaches, and in proportion to its approach speed squared below
  U_L - U_R = c/3, which is what keeps the scheme's dissipation low.
* Momentum and continuity (their Eqs. 9 and 10):
      du_i/dt   = -2 sum_j m_j P* / (rho_i rho_j) grad_i W_ij + g
      drho_i/dt = 2 rho_i sum_j (m_j/rho_j) (u_i - u*_ij) . grad_i W_ij,
      u*_ij = U* e_ij + (u_i + u_j)/2 - (U_L + U_R)/2 e_ij.
  grad_i W_ij lies along e_ij, so only U* reaches the continuity equation:
      (u_i - u*_ij) . grad_i W_ij = f [u_ij . r_ij + |r_ij| (p_i - p_j) / (rho_ij c)] / 2,
  the present equation's divergence plus a diffusion of the pressure (of the density, through
  the equation of state) that the Riemann problem brings with it, unlimited. It acts on the
  pressure's departure from hydrostatic, p_i - p_j - rho_ij g . r_ij, in U* only (P* keeps
  the whole pressures), as Fourtakas et al. (2019) correct Molteni's density diffusion: with
  the whole difference the free surface, whose neighbours all lie below it, gains density
  without end (`python studies/mutations.py --only 87` plants it; the still column's test
  catches it), and `surfview run still-tank --duration 2.5` rose 21 % over hydrostatic with
  it; with rho0 for rho_ij the bed's particles, where water in balance has dp/dy = -rho g,
  not -rho0 g, gained 2 kg/m^3 a second. At a solid the departure is taken from the mirrored
  state's own hydrostatic part, max(g . e, 0) (walls above a particle push nothing): taken
  from g . e unclamped, the side walls' upper particles fed the tank 16 % of pressure in
  2.5 s. (These three figures are of those variants, measured while the scheme was written;
  no option of the code makes them.)
  There is no artificial viscosity and no delta-SPH term: the solver's dissipation stands in
  for both, so ``viscosity_alpha``, ``viscosity_beta``, ``wall_viscosity``, ``density_diffusion``
  and ``delta`` are not read. (Particle shifting, a correction of the drift, still applies.)
* Walls and the board (their Sec. 3.3): a one-sided Riemann problem between fluid particle f
  and solid particle w, whose state mirrors the fluid's, e = (r_w - r_f)/|r_fw|:
      rho_w = rho_f,   U_R = 2 u_w . e - U_L,
      p_w = p_f + rho_f |r_fw| max((g - a_w) . e, 0)
  so U_L - U_R = 2 (u_f - u_w) . e (the normal velocity reflected), and p_w is the fluid's
  pressure carried into the wall by the acceleration the wall does not share (a_w a board
  particle's rigid-body acceleration A + alpha x r + omega x (omega x r), 0 for walls). As in
  the present scheme a solid never pulls fluid: p_f enters clamped at 0. The walls'
  extrapolated pressure of :func:`surfview.physics.fluid.boundary_pressure` is not read
  here. Each such pair's force acts on the fluid and, reversed, on a board particle, so the
  board feels exactly the reaction of what the fluid receives. The jump that P*'s dissipation
  takes is the approach along the wall's normal n_f at the fluid particle,
      U_L - U_R = 2 max((u_f - u_w) . n_f, 0),   n_f = sum_w grad_f W_fw / |sum_w grad_f W_fw|
  (pointing into the solids, :func:`wall_normals`), as SPHinXsys takes it: along each pair's
  e, a fluid sliding along a bed approaches every bed particle ahead of it, and the
  dissipation, which acts on approach only, held SPHERIC Test 2's surge back by 0.2 s (20
  particles over the column, h = 1.6 dx; `--only 86` plants that variant and the sliding
  test catches it).

The time integration, the neighbour list and the equation of state are the present scheme's
(:mod:`surfview.physics.stepper`); the paper's own position-Verlet integration and density
re-initialisation are not used.
"""

from __future__ import annotations

import math

import numba as nb

from .fluid import _feels_force, chunk_slots, coloured_chunks, offset_to
from .kernel import cubic_dwdr_over_r
from .particles import BODY, FLUID, WALL
from .rigid_body import body_motion_at, rigid_acceleration

LIMITER = 3.0  # eta of beta = min(eta max(U_L - U_R, 0), c) (Zhang et al. 2017)


@nb.njit(inline="always", cache=True, fastmath=True)
def twice_interface_pressure(p_left, p_right, rho_ij, jump, c):
    """2 P* = p_L + p_R + rho_ij (U_L - U_R) min(eta max(U_L - U_R, 0), c): the dissipation
    only where the pair approaches (``jump`` = U_L - U_R > 0)."""
    approach = max(jump, 0.0)
    return p_left + p_right + rho_ij * approach * min(LIMITER * approach, c)


@nb.njit(inline="always", cache=True)
def _is_solid(kind_value) -> bool:
    return kind_value == WALL or kind_value == BODY


@nb.njit(inline="always", cache=True, fastmath=True)
def wall_acceleration_along(i_is_fluid, dx, dy, dz, r, gx, gy, gz, kind_w, body_motion, xw, yw,
                            zw):
    """max((g - a_w) . e, 0) of a fluid-solid pair, e = (r_w - r_f)/|r_fw| from the fluid to
    the solid; (dx, dy, dz) = r_i - r_j and ``i_is_fluid`` says which end the fluid is."""
    ax, ay, az = 0.0, 0.0, 0.0
    if kind_w == BODY:
        ax, ay, az = rigid_acceleration(body_motion_at(body_motion, 0), xw, yw, zw)
    towards = -1.0 / r if i_is_fluid else 1.0 / r  # r_w - r_f = -r_ij or +r_ij
    return max(((gx - ax) * dx + (gy - ay) * dy + (gz - az) * dz) * towards, 0.0)


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def wall_normals(pos, kind, order, pairs, count, solid_from, chunk_len, h, normal):
    """n_f = sum_w grad_f W_fw / |...| of every fluid particle over its wall and board
    neighbours: the solids' normal at it, pointing into them (0 with none near)."""
    n = pos.shape[0]
    for i in nb.prange(n):
        normal[i, 0] = 0.0
        normal[i, 1] = 0.0
        normal[i, 2] = 0.0
    for colour in range(2):
        for q in nb.prange(coloured_chunks(n, chunk_len, colour)):
            for s in range(*chunk_slots(q, colour, chunk_len, n)):
                i = order[s]
                i_is_fluid = kind[i] == FLUID
                for slot in range(solid_from[s], count[s]):  # (the pairs with a solid end)
                    j = pairs[s, slot]
                    dx, dy, dz, r2 = offset_to(pos[i, 0], pos[i, 1], pos[i, 2], pos, j)
                    f = cubic_dwdr_over_r(math.sqrt(r2), h)
                    fl = i if i_is_fluid else j
                    sign = 1.0 if i_is_fluid else -1.0  # grad_f W_fw = f r_fw
                    normal[fl, 0] += sign * f * dx
                    normal[fl, 1] += sign * f * dy
                    normal[fl, 2] += sign * f * dz
    for i in nb.prange(n):
        size = math.sqrt(normal[i, 0] ** 2 + normal[i, 1] ** 2 + normal[i, 2] ** 2)
        if size > 0.0:
            normal[i, 0] /= size
            normal[i, 1] /= size
            normal[i, 2] /= size


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def momentum(pos, vel, rho, mass, kind, p_over_rho2, order, pairs, count, solid_from, chunk_len,
             k, body_motion, normal, acc):
    """Acceleration of every fluid particle, du_i/dt = -2 sum_j m_j P*/(rho_i rho_j) grad_i
    W_ij + g, and of every board particle (the same sum, without gravity); walls and ghosts
    receive nothing. Each listed pair is evaluated once and acts on both ends, equal and
    opposite (the loop of :func:`surfview.physics.fluid.momentum`); ``p_over_rho2`` is p/rho^2
    of the fluid and ghosts (:func:`~surfview.physics.fluid.boundary_pressure` sets it),
    ``body_motion`` the board's motion for a_w, ``normal`` the walls' normals of
    :func:`wall_normals`. ``k`` is the :class:`~surfview.physics.fluid.FluidConstants`."""
    n = pos.shape[0]
    h, c = k.h, k.c
    gx, gy, gz = k.gravity
    for i in nb.prange(n):
        fluid_i = kind[i] == FLUID
        acc[i, 0] = gx if fluid_i else 0.0
        acc[i, 1] = gy if fluid_i else 0.0
        acc[i, 2] = gz if fluid_i else 0.0
    for colour in range(2):
        for q in nb.prange(coloured_chunks(n, chunk_len, colour)):
            for s in range(*chunk_slots(q, colour, chunk_len, n)):
                i = order[s]
                xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
                ui, vi, wi = vel[i, 0], vel[i, 1], vel[i, 2]
                rho_i = rho[i]
                p_i = p_over_rho2[i] * rho_i * rho_i
                m_i = mass[i]
                i_is_fluid = kind[i] == FLUID
                ax = 0.0
                ay = 0.0
                az = 0.0
                ends = (solid_from[s], count[s])  # pairs of fluid, then with a solid end
                for part in range(2):
                    for slot in range(0 if part == 0 else ends[0], ends[part]):
                        j = pairs[s, slot]
                        dx, dy, dz, r2 = offset_to(xi, yi, zi, pos, j)
                        r = math.sqrt(r2)
                        vr = ((ui - vel[j, 0]) * dx + (vi - vel[j, 1]) * dy
                              + (wi - vel[j, 2]) * dz)
                        f = cubic_dwdr_over_r(r, h)
                        if part == 0:  # fluid (or a ghost, water too) on both ends
                            rho_j = rho[j]
                            p_j = p_over_rho2[j] * rho_j * rho_j
                            two_p = twice_interface_pressure(p_i, p_j, 0.5 * (rho_i + rho_j),
                                                             -vr / r, c)
                            sij = two_p / (rho_i * rho_j) * f
                        else:  # the solid's state mirrors the fluid's
                            w = j if i_is_fluid else i
                            fl = i if i_is_fluid else j
                            rho_f = rho[fl]
                            p_f = max(p_over_rho2[fl] * rho_f * rho_f, 0.0)
                            along = wall_acceleration_along(i_is_fluid, dx, dy, dz, r, gx, gy,
                                                            gz, kind[w], body_motion, pos[w, 0],
                                                            pos[w, 1], pos[w, 2])
                            nx, ny, nz = normal[fl, 0], normal[fl, 1], normal[fl, 2]
                            approach = ((vel[fl, 0] - vel[w, 0]) * nx
                                        + (vel[fl, 1] - vel[w, 1]) * ny
                                        + (vel[fl, 2] - vel[w, 2]) * nz)
                            two_p = twice_interface_pressure(p_f, p_f + rho_f * r * along,
                                                             rho_f, 2.0 * approach, c)
                            sij = two_p / (rho_f * rho_f) * f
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
def continuity(pos, vel, rho, mass, volume, p_over_rho2, kind, order, pairs, count, chunk_len,
               k, body_motion, drho):
    """Density rate of every fluid particle, drho_i/dt = 2 rho_i sum_j V_j (u_i - u*_ij) .
    grad_i W_ij (the module docstring); the other kinds' rows of ``drho`` are left at 0.

    Between fluid particles (a ghost is water), with V_j = m_j/rho_j (``volume``):
        i gains rho_i V_j f [u_ij . r_ij + |r_ij| (p_i - p_j - rho_ij g . r_ij)/(rho_ij c)]
    and j the same with i and j swapped. Against a solid w, whose density mirrors the
    fluid's (V_w = m_w/rho_f), e = (r_w - r_f)/|r_fw|, fluid f gains
        2 m_w f [u_fw . r_fw - |r_fw|^2 (max((g - a_w) . e, 0) - max(g . e, 0)) / (2 c)]
    (twice the present equation's divergence, as the mirrored velocity doubles the jump, and
    the mirrored pressure's departure from its own hydrostatic part, 0 at a wall: the board's
    acceleration's alone).
    """
    n = pos.shape[0]
    h, c = k.h, k.c
    gx, gy, gz = k.gravity
    for i in nb.prange(n):
        drho[i] = 0.0
    for colour in range(2):
        for q in nb.prange(coloured_chunks(n, chunk_len, colour)):
            for s in range(*chunk_slots(q, colour, chunk_len, n)):
                i = order[s]
                xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
                ui, vi, wi = vel[i, 0], vel[i, 1], vel[i, 2]
                rho_i = rho[i]
                p_i = p_over_rho2[i] * rho_i * rho_i
                vol_i = volume[i]
                i_is_fluid = kind[i] == FLUID
                rate_i = 0.0
                for slot in range(count[s]):
                    j = pairs[s, slot]
                    dx, dy, dz, r2 = offset_to(xi, yi, zi, pos, j)
                    r = math.sqrt(r2)
                    f = cubic_dwdr_over_r(r, h)
                    vr = ((ui - vel[j, 0]) * dx + (vi - vel[j, 1]) * dy
                          + (wi - vel[j, 2]) * dz)
                    kj = kind[j]
                    g_dot_r = gx * dx + gy * dy + gz * dz  # g . r_ij
                    if _is_solid(kj) or _is_solid(kind[i]):
                        w = j if i_is_fluid else i
                        along = wall_acceleration_along(i_is_fluid, dx, dy, dz, r, gx, gy, gz,
                                                        kind[w], body_motion, pos[w, 0],
                                                        pos[w, 1], pos[w, 2])
                        # the mirrored pressure's own hydrostatic part, max(g . e, 0): what
                        # departs from it is the board's acceleration alone
                        at_rest = max((g_dot_r if i_is_fluid else -g_dot_r) / -r, 0.0)
                        gain = 2.0 * mass[w] * f * (vr - r2 * (along - at_rest) / (2.0 * c))
                        if i_is_fluid:
                            rate_i += gain
                        else:
                            drho[j] += gain
                        continue
                    rho_j = rho[j]
                    p_j = p_over_rho2[j] * rho_j * rho_j
                    rho_ij = 0.5 * (rho_i + rho_j)
                    spread = r * (p_i - p_j - rho_ij * g_dot_r) / (rho_ij * c)
                    rate_i += rho_i * volume[j] * f * (vr + spread)
                    if kj == FLUID:
                        drho[j] += rho_j * vol_i * f * (vr - spread)
                if i_is_fluid:
                    drho[i] += rate_i

"""The SPH terms, the board, the open boundary and the removals as cuda kernels: each a
per-particle gather over the rows of cells around it, calling the pair formulas of
:mod:`surfview.physics.fluid` (see :mod:`surfview.physics.cuda`)."""

from __future__ import annotations

import math

import numpy as np
from numba import cuda

from .. import fluid, particles, rigid_body
from ..fluid import (
    DIFFUSION_NONE,
    N_STATS,
    STAT_MAX_ACC2,
    STAT_MAX_RHO,
    STAT_MAX_SPEED2,
    STAT_MIN_RHO,
    STAT_NOT_FINITE,
    STAT_OUTSIDE,
    boundary_state,
    diffusion_pair,
    hydrostatic_diffusion_factor,
    momentum_pair,
    no_stats,
    tait_pressure,
)
from ..kernel import cubic_dwdr_over_r, cubic_w
from ..open_boundary import free_boundary_rule
from ..particles import BODY, FLUID, GHOST, WALL
from ..rigid_body import POSE_CENTRE, rigid_acceleration
from .binning import row_cells, row_slots
from .launch import MOTION_AT, REDUCE_THREADS, THREADS, on_device

# the per-particle bodies the CPU kernels call too, over arrays (launch.on_device)
add_load = on_device(rigid_body.add_load)
body_motion_at = on_device(rigid_body.body_motion_at)
drift = on_device(fluid.drift)
fluid_step = on_device(fluid.fluid_step)
move_row = on_device(particles.move_row)
offset_to = on_device(fluid.offset_to)
rigid_point = on_device(rigid_body.rigid_point)

# -- the SPH terms ---------------------------------------------------------------------------


@cuda.jit
def boundary_pressure(order, n, cap, ncell, start, fluid_count, grid, spos, srho, sp, svol,
                       skind, smass, k, frames, rho, p_over_rho2, volume):
    """Adami's extrapolated pressure on every wall and board particle (fluid.boundary_pressure),
    written to the particle and to its slot (the fluid slots the loop reads are not written).
    A board particle's own acceleration comes from its run's body motion in frames[r] (from
    MOTION_AT on). ``k`` is the :class:`surfview.physics.fluid.FluidConstants`."""
    h, rho0, b, gamma = k.h, k.rho0, k.b, k.gamma
    gx, gy, gz = k.gravity
    reach2 = 4.0 * h * h
    inv_gamma = 1.0 / gamma
    for s in range(cuda.grid(1), n, cuda.gridsize(1)):
        kw = skind[s]
        if kw != WALL and kw != BODY:
            continue
        i = order[s]
        r = i // cap
        xw, yw, zw = spos[s, 0], spos[s, 1], spos[s, 2]
        ax, ay, az = 0.0, 0.0, 0.0
        if kw == BODY:
            ax, ay, az = rigid_acceleration(body_motion_at(frames[r], MOTION_AT), xw, yw, zw)
        weight = 0.0
        p_sum = 0.0
        g_sum = 0.0
        for drow in range(9):
            c0, c1 = row_cells(grid, xw, yw, zw, drow, r * ncell)
            for c in range(c0, c1 + 1):
                for t in range(start[c], start[c] + fluid_count[c]):  # its fluid
                    dx, dy, dz, r2 = offset_to(xw, yw, zw, spos, t)
                    if r2 >= reach2:
                        continue
                    wk = cubic_w(math.sqrt(r2), h)
                    rf = srho[t]
                    weight += wk
                    p_sum += tait_pressure(rf, rho0, b, gamma) * wk
                    g_sum += rf * wk * ((gx - ax) * dx + (gy - ay) * dy + (gz - az) * dz)
        rw, p = boundary_state(weight, p_sum, g_sum, rho0, b, inv_gamma)
        v = smass[s] / rw
        rho[i] = rw
        p_over_rho2[i] = p
        volume[i] = v
        srho[s] = rw
        sp[s] = p
        svol[s] = v


@cuda.jit
def momentum(order, n, cap, ncell, start, grid, spos, svel, srho, sp, smass, skind, k, paper,
              acc, body_pressure):
    """Acceleration of every fluid and board particle (fluid.momentum, gathered): gravity plus
    -sum_j m_j S_ij grad_i W_ij over the pairs with a fluid end; walls and ghosts get 0. With
    ``paper``, board particles also get paper Eq. 20's pressure sum (fluid.paper_body_pressure)."""
    h, c, alpha, beta, wall_viscosity = k.h, k.c, k.alpha, k.beta, k.wall_viscosity
    gx, gy, gz = k.gravity
    reach2 = 4.0 * h * h
    eta2 = 0.01 * h * h
    for s in range(cuda.grid(1), n, cuda.gridsize(1)):
        i = order[s]
        ki = skind[s]
        if ki != FLUID and ki != BODY:
            for d in range(3):
                acc[i, d] = 0.0
            continue
        first_cell = (i // cap) * ncell
        fluid_i = ki == FLUID
        solid_i = ki == BODY
        xi, yi, zi = spos[s, 0], spos[s, 1], spos[s, 2]
        ui, vi, wi = svel[s, 0], svel[s, 1], svel[s, 2]
        rho_i = srho[s]
        p_i = sp[s]
        ax, ay, az = 0.0, 0.0, 0.0
        bx, by, bz = 0.0, 0.0, 0.0
        for drow in range(9):
            lo, hi = row_slots(start, grid, xi, yi, zi, drow, first_cell)
            for t in range(lo, hi):
                kj = skind[t]
                if t == s or (not fluid_i and kj != FLUID):
                    continue
                dx, dy, dz, r2 = offset_to(xi, yi, zi, spos, t)
                if r2 >= reach2:
                    continue
                vr = (ui - svel[t, 0]) * dx + (vi - svel[t, 1]) * dy + (wi - svel[t, 2]) * dz
                sij = momentum_pair(r2, vr, rho_i, srho[t], p_i, sp[t],
                                    solid_i or kj == WALL or kj == BODY, h, c, alpha, beta,
                                    wall_viscosity, eta2)
                sj = smass[t] * sij
                ax -= sj * dx
                ay -= sj * dy
                az -= sj * dz
                if paper and solid_i:
                    sp_j = smass[t] * sp[t] * cubic_dwdr_over_r(math.sqrt(r2), h)
                    bx -= sp_j * dx
                    by -= sp_j * dy
                    bz -= sp_j * dz
        if fluid_i:
            ax += gx
            ay += gy
            az += gz
        acc[i, 0] = ax
        acc[i, 1] = ay
        acc[i, 2] = az
        if paper:
            body_pressure[i, 0] = bx
            body_pressure[i, 1] = by
            body_pressure[i, 2] = bz


@cuda.jit
def kick(order, n, cap, vel, acc, skind, svel, dts, runs, stats):
    """u <- u + dt_r a for fluid particles, and the kicked velocities into slot order; resets
    every run's statistics for :func:`update`."""
    for r in range(cuda.grid(1), runs, cuda.gridsize(1)):
        stats[r, STAT_MAX_SPEED2] = 0.0
        stats[r, STAT_MAX_ACC2] = 0.0
        stats[r, STAT_MIN_RHO] = math.inf
        stats[r, STAT_MAX_RHO] = -math.inf
        stats[r, STAT_NOT_FINITE] = 0.0
        stats[r, STAT_OUTSIDE] = 0.0
    for s in range(cuda.grid(1), n, cuda.gridsize(1)):
        i = order[s]
        if skind[s] == FLUID:
            dt = dts[i // cap]
            for d in range(3):
                vel[i, d] += dt * acc[i, d]
        for d in range(3):
            svel[s, d] = vel[i, d]


@cuda.jit
def continuity(order, n, cap, ncell, start, grid, spos, svel, srho, svol, skind, k, drho):
    """Density rate of every fluid particle (fluid.continuity, gathered); 0 for the others."""
    h, rho0, c, diffusion, delta = k.h, k.rho0, k.c, k.diffusion, k.delta
    reach2 = 4.0 * h * h
    eta2 = 0.01 * h * h
    diff_coef = 2.0 * delta * h * c
    hydro = hydrostatic_diffusion_factor(diffusion, rho0, c)
    gx, gy, gz = k.gravity[0] * hydro, k.gravity[1] * hydro, k.gravity[2] * hydro
    for s in range(cuda.grid(1), n, cuda.gridsize(1)):
        i = order[s]
        if skind[s] != FLUID:
            drho[i] = 0.0
            continue
        first_cell = (i // cap) * ncell
        xi, yi, zi = spos[s, 0], spos[s, 1], spos[s, 2]
        ui, vi, wi = svel[s, 0], svel[s, 1], svel[s, 2]
        rho_i = srho[s]
        div_i = 0.0
        diff_i = 0.0
        for drow in range(9):
            lo, hi = row_slots(start, grid, xi, yi, zi, drow, first_cell)
            for t in range(lo, hi):
                if t == s:
                    continue
                dx, dy, dz, r2 = offset_to(xi, yi, zi, spos, t)
                if r2 >= reach2:
                    continue
                f = cubic_dwdr_over_r(math.sqrt(r2), h)
                vrf = ((ui - svel[t, 0]) * dx + (vi - svel[t, 1]) * dy
                       + (wi - svel[t, 2]) * dz) * f
                div_i += svol[t] * vrf
                if diffusion != DIFFUSION_NONE and skind[t] == FLUID:
                    diff_i += diffusion_pair(rho_i, srho[t], gx * dx + gy * dy + gz * dz, f,
                                             r2, eta2) * svol[t]
        drho[i] = rho_i * div_i + diff_coef * diff_i


@cuda.jit
def update(cap, n_of, pos, vel, acc, rho, drho, mass, kind, p_over_rho2, volume, dts, k, domain,
           stats):
    """fluid.drift_and_update: the density and position of fluid particles (fluid.fluid_step),
    ghosts drift; each run's statistics over its fluid reduced in shared memory, then once per
    block into ``stats[r]`` (every block serves one run; max and min are exact whatever the
    order, the counts are whole numbers)."""
    rho0, b, gamma = k.rho0, k.b, k.gamma
    red = cuda.shared.array((N_STATS, THREADS), dtype=np.float64)
    lower, upper = domain[:3], domain[3:6]
    folded = no_stats()
    first, run = cuda.grid(2)
    dt = dts[run]
    for j in range(first, n_of[run], cuda.gridsize(2)[0]):
        i = run * cap + j
        kd = kind[i]
        if kd == GHOST:
            drift(i, pos, vel, dt)
        elif kd == FLUID:
            folded = fluid_step(i, pos, vel, acc, rho, drho, dt, lower, upper, folded)
        else:
            continue
        # (the CPU sets these in the next step's boundary pass; here the same kernel does)
        r = rho[i]
        p_over_rho2[i] = tait_pressure(r, rho0, b, gamma) / (r * r)
        volume[i] = mass[i] / r
    t = cuda.threadIdx.x
    for q in range(N_STATS):
        red[q, t] = folded[q]
    cuda.syncthreads()
    half = cuda.blockDim.x // 2
    while half > 0:
        if t < half:
            red[STAT_MAX_SPEED2, t] = max(red[STAT_MAX_SPEED2, t], red[STAT_MAX_SPEED2, t + half])
            red[STAT_MAX_ACC2, t] = max(red[STAT_MAX_ACC2, t], red[STAT_MAX_ACC2, t + half])
            red[STAT_MIN_RHO, t] = min(red[STAT_MIN_RHO, t], red[STAT_MIN_RHO, t + half])
            red[STAT_MAX_RHO, t] = max(red[STAT_MAX_RHO, t], red[STAT_MAX_RHO, t + half])
            red[STAT_NOT_FINITE, t] += red[STAT_NOT_FINITE, t + half]
            red[STAT_OUTSIDE, t] += red[STAT_OUTSIDE, t + half]
        cuda.syncthreads()
        half //= 2
    if t == 0:
        cuda.atomic.max(stats, (run, STAT_MAX_SPEED2), red[STAT_MAX_SPEED2, 0])
        cuda.atomic.max(stats, (run, STAT_MAX_ACC2), red[STAT_MAX_ACC2, 0])
        cuda.atomic.min(stats, (run, STAT_MIN_RHO), red[STAT_MIN_RHO, 0])
        cuda.atomic.max(stats, (run, STAT_MAX_RHO), red[STAT_MAX_RHO, 0])
        cuda.atomic.add(stats, (run, STAT_NOT_FINITE), red[STAT_NOT_FINITE, 0])
        cuda.atomic.add(stats, (run, STAT_OUTSIDE), red[STAT_OUTSIDE, 0])


@cuda.jit
def pressure_terms(cap, n_of, rho, mass, k, p_over_rho2, volume):
    """p/rho^2 and the volume of every live particle of every run."""
    rho0, b, gamma = k.rho0, k.b, k.gamma
    first, r = cuda.grid(2)
    for j in range(first, n_of[r], cuda.gridsize(2)[0]):
        i = r * cap + j
        rr = rho[i]
        p_over_rho2[i] = tait_pressure(rr, rho0, b, gamma) / (rr * rr)
        volume[i] = mass[i] / rr


@cuda.jit
def pressure_terms_of(first, count, rho, mass, k, p_over_rho2, volume):
    """The same for the rows first .. first + count (a new inflow layer)."""
    rho0, b, gamma = k.rho0, k.b, k.gamma
    for k in range(cuda.grid(1), count, cuda.gridsize(1)):
        i = first + k
        rr = rho[i]
        p_over_rho2[i] = tait_pressure(rr, rho0, b, gamma) / (rr * rr)
        volume[i] = mass[i] / rr


# -- the board -------------------------------------------------------------------------------


@cuda.jit
def place_body(body_index, count, cap, local, frames, pos, vel):
    """rigid_body.place_points on the device, run r's pose in frames[r] (rigid_body.store_pose)."""
    for k in range(cuda.grid(1), count, cuda.gridsize(1)):
        i = body_index[k]
        (pos[i, 0], pos[i, 1], pos[i, 2], vel[i, 0], vel[i, 1],
         vel[i, 2]) = rigid_point(frames[i // cap], local[i, 0], local[i, 1], local[i, 2])


@cuda.jit
def body_resultant(body_index, body_start, values, mass, weighted, pos, frames, out):
    """rigid_body.resultant on the device, one block per run in a fixed order (the same sums
    every run): out[r, :3] = sum f_k, out[r, 3:] = sum (x_k - X_c) x f_k over run r's board,
    f_k = (m_k) v_k, X_c its centre of mass (in frames[r])."""
    red = cuda.shared.array((6, REDUCE_THREADS), dtype=np.float64)
    r = cuda.blockIdx.x
    t = cuda.threadIdx.x
    sums = cuda.local.array(6, dtype=np.float64)
    for d in range(6):
        sums[d] = 0.0
    cx, cy, cz = frames[r, POSE_CENTRE], frames[r, POSE_CENTRE + 1], frames[r, POSE_CENTRE + 2]
    for k in range(body_start[r] + t, body_start[r + 1], cuda.blockDim.x):
        i = body_index[k]
        w = mass[i] if weighted else 1.0
        add_load(sums, w * values[i, 0], w * values[i, 1], w * values[i, 2], pos[i, 0] - cx,
                 pos[i, 1] - cy, pos[i, 2] - cz)
    for d in range(6):
        red[d, t] = sums[d]
    cuda.syncthreads()
    half = cuda.blockDim.x // 2
    while half > 0:
        if t < half:
            for d in range(6):
                red[d, t] += red[d, t + half]
        cuda.syncthreads()
        half //= 2
    if t == 0:
        for d in range(6):
            out[r, d] = red[d, 0]


# -- open boundary and removals --------------------------------------------------------------


@cuda.jit
def free_boundary(cap, n_of, pos, kind, rho, mass, regions, k, keep, counts, p_over_rho2,
                   volume):
    """open_boundary.apply_free_boundary on the device, run r's region, h and inflow buffer in
    regions[r] = (lower xyz, upper xyz, h, buffer_z_min): counts[r] = (converted, removed). A
    new ghost's p/rho^2 and volume follow its reset density at once (the next step reads them).
    Every row of a run's share past its live particles is marked not kept, for the compaction's
    scan."""
    rho0, b, gamma = k.rho0, k.b, k.gamma
    first, r = cuda.grid(2)
    n = n_of[r]
    region = (regions[r, 0], regions[r, 1], regions[r, 2], regions[r, 3], regions[r, 4],
              regions[r, 5])
    h, buffer_z_min = regions[r, 6], regions[r, 7]
    for j in range(first, cap, cuda.gridsize(2)[0]):
        i = r * cap + j
        if j >= n:
            keep[i] = 0
            continue
        kd = kind[i]
        new_kind, reset, stays = free_boundary_rule(pos[i, 0], pos[i, 1], pos[i, 2], kd, region,
                                                    h, buffer_z_min)
        keep[i] = 1 if stays else 0
        if new_kind != kd:
            kind[i] = new_kind
            cuda.atomic.add(counts, (r, 0), 1)
        if reset:
            rho[i] = rho0
            p_over_rho2[i] = tait_pressure(rho0, rho0, b, gamma) / (rho0 * rho0)
            volume[i] = mass[i] / rho0
        if not stays:
            cuda.atomic.add(counts, (r, 1), 1)


@cuda.jit
def flag_fluid(cap, n_of, pos, rho, kind, which, band, domain, keep, counts):
    """keep[i] = 0 for run ``which``'s fluid whose density is outside band = (lo, hi) or (when
    domain[6] > 0) whose position is outside domain[0:3]..domain[3:6]; counts[which, 1] counts
    them. The other runs keep their live particles; rows past a run's live ones are not kept."""
    check_domain = domain[6] > 0.0
    first, r = cuda.grid(2)
    n = n_of[r]
    for j in range(first, cap, cuda.gridsize(2)[0]):
        i = r * cap + j
        if j >= n:
            keep[i] = 0
            continue
        stays = True
        if r == which and kind[i] == FLUID:
            rr = rho[i]
            if rr < band[0] or rr > band[1]:
                stays = False
            if check_domain:
                for d in range(3):
                    if pos[i, d] < domain[d] or pos[i, d] > domain[3 + d]:
                        stays = False
        keep[i] = 1 if stays else 0
        if not stays:
            cuda.atomic.add(counts, (r, 1), 1)


@cuda.jit
def compact(cap, n_of, keep, index, n_after, pos, vel, rho, mass, kind, ids, local, pos2, vel2,
             rho2, mass2, kind2, ids2, local2):
    """Every field's kept row i of run r to row r cap + index[i] - index[r cap] of the second
    set (``index`` the exclusive scan of ``keep`` over all rows): each run keeps its share and
    its order. n_after[r] = the run's particles kept."""
    first, r = cuda.grid(2)
    base = r * cap
    if first == 0:
        n_after[r] = index[base + cap] - index[base]
    for j in range(first, n_of[r], cuda.gridsize(2)[0]):
        i = base + j
        if keep[i]:
            move_row(i, base + index[i] - index[base], pos, vel, rho, mass, kind, ids, local, pos2,
                     vel2, rho2, mass2, kind2, ids2, local2)


@cuda.jit
def remap(body_index, count, cap, index):
    for k in range(cuda.grid(1), count, cuda.gridsize(1)):
        i = body_index[k]
        base = (i // cap) * cap
        body_index[k] = base + index[i] - index[base]

"""The fluid step on an NVIDIA GPU with numba-cuda (``physics.backend: cuda``).

The same WCSPH step as :class:`surfview.physics.stepper.FluidStepper` (kick, continuity with the
kicked velocities, drift; boundary pressure extrapolated onto walls and the board), with the
same equations: every pair formula is one of :mod:`surfview.physics.fluid`'s ``@njit`` scalar
functions, which numba-cuda compiles as device functions. What differs is how the pairs are
found and summed, as a GPU wants it:

* **A sorted cell list, rebuilt every step.** Cells have side 2h (a particle's partners lie in
  its own and the 26 cells around it). Each particle's cell is counted with an atomic add, the
  counts are scanned into cell starts, each particle is scattered to its slot and the slots of
  a cell are put in particle order (so the sums do not depend on the atomics' order), and the
  fields the pair loops read are copied into slot order. The cells of a row (ix-1..ix+1, iy, iz)
  are then one contiguous run of slots.
* **Per-particle gather, no atomics on the hot path.** One thread per slot walks the 9 rows
  around its particle and sums over them; every pair is evaluated from both ends (twice the
  arithmetic of the CPU's scatter, which a GPU has to spare) and no two threads write the same
  particle. The results agree with the CPU's to round-off (``tests/test_cuda_backend.py``).
* **Device-resident.** Positions, velocities, densities and the rest stay on the device from
  step to step. Per step the host sends the board's pose (kernel arguments) and receives six
  statistics (for the time step and the watchdog) and the board's force and torque (six more).
  The host's :class:`ParticleState` is brought up to date only when something reads
  :attr:`CudaFluidStepper.state` (an observer, the viewer, the recorder).
* **Open boundary, removals and the board on the device.** The free-boundary rules
  (:func:`surfview.physics.open_boundary.free_boundary_rule`), the watchdog's removals and the
  compaction after them (a scan of keep flags), the board's placement and its force and torque
  reduction are kernels too. Only a new inflow layer (a few hundred particles, every dx/V_f
  seconds) is built on the host and copied up.

Launches per step, counted by :attr:`CudaFluidStepper.launches`: 13 for the fluid (binning 8:
clear, count, a scan of 3, scatter, in-cell sort, slot copy; then boundary pressure, momentum,
kick, continuity, update), 2 for a board (placement, force and torque), 1 for an open boundary,
and 5 in a step that removes particles (a scan of 3, the copy, the pressure terms; 6 with a
board, whose indices shift), after 1 that flags them for the density band or the domain.
Three small copies come back per step: the statistics, the board's loads, the open boundary's
counts.

Every kernel loops over its items with a grid stride, so any launch shape is correct: on a GPU
blocks of :data:`THREADS` threads, under numba-cuda's simulator (``NUMBA_ENABLE_CUDASIM=1``,
which runs each thread as a Python thread) a handful of threads, so that the tests run on any
machine.
"""

from __future__ import annotations

import math
import time

import numba as nb
import numpy as np
from numba import cuda

from .fluid import (
    DIFFUSION_NONE,
    N_STATS,
    STAT_MAX_ACC2,
    STAT_MAX_RHO,
    STAT_MAX_SPEED2,
    STAT_MIN_RHO,
    STAT_NOT_FINITE,
    STAT_OUTSIDE,
    boundary_density,
    diffusion_pair,
    hydrostatic_diffusion_factor,
    momentum_pair,
    rigid_acceleration,
    tait_pressure,
)
from .kernel import cubic_dwdr_over_r, cubic_w
from .open_boundary import free_boundary_rule
from .particles import BODY, FLUID, GHOST, WALL, ParticleState
from .rigid_body import place_points
from .stepper import StepStats

THREADS = 128  # threads per block on a GPU
REDUCE_THREADS = 256  # threads of the one-block reductions (a power of two)
SCAN_WIDTH = 1024  # chunks of a scan: one block scans their totals in shared memory
FLUID_LAST = 1 << 40  # sort key offset that puts a cell's other particles after its fluid


def simulated() -> bool:
    """True under numba-cuda's simulator (NUMBA_ENABLE_CUDASIM=1), which runs kernels on the
    CPU, one Python thread per GPU thread."""
    from numba import config

    return bool(getattr(config, "ENABLE_CUDASIM", 0))


# -- launch shapes ---------------------------------------------------------------------------


class Launch:
    """Launch shapes for n items: blocks of ``threads`` threads, at most ``max_blocks`` of them
    (the kernels stride over the rest). Under the simulator a few threads in two blocks."""

    def __init__(self, simulator: bool):
        self.simulator = simulator
        self.threads = 4 if simulator else THREADS
        self.max_blocks = 2 if simulator else 65535
        self.reduce_threads = 4 if simulator else REDUCE_THREADS
        self.scan_width = 4 if simulator else SCAN_WIDTH

    def over(self, n: int) -> tuple[int, int]:
        blocks = max(1, min(self.max_blocks, (n + self.threads - 1) // self.threads))
        return blocks, self.threads


# -- binning ---------------------------------------------------------------------------------


# Index arithmetic is plain @njit too: a device function on a GPU, compiled CPU code under the
# simulator, where every line of a kernel itself runs as Python.


@nb.njit(inline="always", cache=True)
def _cell_coordinate(x, origin, inv, cells):
    return min(max(int(math.floor((x - origin) * inv)), 0), cells - 1)


@cuda.jit
def _clear_cells(n, cell_count, fluid_count):
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        cell_count[i] = 0
        fluid_count[i] = 0


@cuda.jit
def _count_cells(pos, kind, n, grid, cell_of, rank, cell_count, fluid_count):
    """Cell of every particle (clamped into the grid, x fastest), its rank among the particles
    counted into that cell so far, and each cell's fluid particles (walls and the board skip
    the cells without: most walls are dry). ``grid`` = (origin xyz, 1/cell size, nx, ny, nz)."""
    ox, oy, oz, inv = grid[0], grid[1], grid[2], grid[3]
    nx, ny, nz = int(grid[4]), int(grid[5]), int(grid[6])
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        ix = _cell_coordinate(pos[i, 0], ox, inv, nx)
        iy = _cell_coordinate(pos[i, 1], oy, inv, ny)
        iz = _cell_coordinate(pos[i, 2], oz, inv, nz)
        c = (iz * ny + iy) * nx + ix
        cell_of[i] = c
        rank[i] = cuda.atomic.add(cell_count, c, 1)
        if kind[i] == FLUID:
            cuda.atomic.add(fluid_count, c, 1)


@cuda.jit
def _scan_totals(values, n, chunk, width, totals):
    """Sum of each of the ``width`` chunks of ``chunk`` values."""
    for q in range(cuda.grid(1), width, cuda.gridsize(1)):
        total = 0
        for i in range(q * chunk, min(n, (q + 1) * chunk)):
            total += values[i]
        totals[q] = total


@cuda.jit
def _scan_offsets(totals, width):
    """Exclusive scan of the ``width`` chunk totals in place, by one block of ``width`` threads
    (Hillis-Steele in shared memory)."""
    buf = cuda.shared.array(SCAN_WIDTH, dtype=np.int64)
    t = cuda.threadIdx.x
    if t < width:
        buf[t] = totals[t]
    cuda.syncthreads()
    step = 1
    while step < width:
        v = 0
        if t < width and t >= step:
            v = buf[t - step]
        cuda.syncthreads()
        if t < width and t >= step:
            buf[t] += v
        cuda.syncthreads()
        step *= 2
    if t < width:
        totals[t] = buf[t] - totals[t]  # inclusive to exclusive


@cuda.jit
def _scan_chunks(values, n, chunk, width, offsets, out):
    """out[i] = sum of values[:i] (out[n] the total) from each chunk's offset."""
    for q in range(cuda.grid(1), width, cuda.gridsize(1)):
        running = offsets[q]
        end = min(n, (q + 1) * chunk)
        for i in range(q * chunk, end):
            out[i] = running
            running += values[i]
        if q == width - 1:  # the last chunk ends at n
            out[n] = running


@cuda.jit
def _scatter(cell_of, rank, start, n, order):
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        order[start[cell_of[i]] + rank[i]] = i


@cuda.jit
def _sort_cells(start, ncell, kind, order):
    """Put each cell's slots in order: its fluid particles first (the walls' and the board's
    sums read only those), each part in particle order (insertion sort: a cell holds a few)."""
    for c in range(cuda.grid(1), ncell, cuda.gridsize(1)):
        lo, hi = start[c], start[c + 1]
        for a in range(lo + 1, hi):
            v = order[a]
            key = v + (0 if kind[v] == FLUID else FLUID_LAST)
            b = a - 1
            while b >= lo and order[b] + (0 if kind[order[b]] == FLUID else FLUID_LAST) > key:
                order[b + 1] = order[b]
                b -= 1
            order[b + 1] = v


@cuda.jit
def _to_slots(order, n, pos, vel, rho, p_over_rho2, volume, mass, kind, spos, svel, srho, sp,
              svol, smass, skind):
    """Copy the fields the pair loops read into slot order."""
    for s in range(cuda.grid(1), n, cuda.gridsize(1)):
        i = order[s]
        for d in range(3):
            spos[s, d] = pos[i, d]
            svel[s, d] = vel[i, d]
        srho[s] = rho[i]
        sp[s] = p_over_rho2[i]
        svol[s] = volume[i]
        smass[s] = mass[i]
        skind[s] = kind[i]


@nb.njit(inline="always", cache=True)
def _row_cells(grid, x, y, z, drow):
    """First and last cell of the row (ix-1..ix+1, iy + dy, iz + dz) around (x, y, z),
    ``drow`` in 0..8 numbering (dy, dz); (0, -1) when the row is outside the grid."""
    inv = grid[3]
    nx, ny, nz = int(grid[4]), int(grid[5]), int(grid[6])
    ix = _cell_coordinate(x, grid[0], inv, nx)
    jy = _cell_coordinate(y, grid[1], inv, ny) + drow % 3 - 1
    jz = _cell_coordinate(z, grid[2], inv, nz) + drow // 3 - 1
    if jy < 0 or jy >= ny or jz < 0 or jz >= nz:
        return 0, -1
    first = (jz * ny + jy) * nx
    return first + max(ix - 1, 0), first + min(ix + 1, nx - 1)


@cuda.jit(device=True, inline=True)
def _row(start, grid, x, y, z, drow):
    """First and past-the-last slot of that row of cells (one contiguous run of slots)."""
    c0, c1 = _row_cells(grid, x, y, z, drow)
    if c1 < c0:
        return 0, 0
    return start[c0], start[c1 + 1]


# -- the SPH terms ---------------------------------------------------------------------------


@cuda.jit
def _boundary_pressure(order, n, start, fluid_count, grid, spos, srho, sp, svol, skind, smass,
                       fluid_k, motion, rho, p_over_rho2, volume):
    """Adami's extrapolated pressure on every wall and board particle (fluid.boundary_pressure),
    written to the particle and to its slot (the fluid slots the loop reads are not written)."""
    h, rho0, b, gamma = fluid_k[0], fluid_k[1], fluid_k[3], fluid_k[4]
    gx, gy, gz = fluid_k[5], fluid_k[6], fluid_k[7]
    reach2 = 4.0 * h * h
    inv_gamma = 1.0 / gamma
    for s in range(cuda.grid(1), n, cuda.gridsize(1)):
        kw = skind[s]
        if kw != WALL and kw != BODY:
            continue
        xw, yw, zw = spos[s, 0], spos[s, 1], spos[s, 2]
        ax, ay, az = 0.0, 0.0, 0.0
        if kw == BODY:
            ax, ay, az = rigid_acceleration(motion, xw, yw, zw)
        weight = 0.0
        p_sum = 0.0
        g_sum = 0.0
        for drow in range(9):
            c0, c1 = _row_cells(grid, xw, yw, zw, drow)
            for c in range(c0, c1 + 1):
                for t in range(start[c], start[c] + fluid_count[c]):  # its fluid
                    dx = xw - spos[t, 0]
                    dy = yw - spos[t, 1]
                    dz = zw - spos[t, 2]
                    r2 = dx * dx + dy * dy + dz * dz
                    if r2 >= reach2:
                        continue
                    wk = cubic_w(math.sqrt(r2), h)
                    rf = srho[t]
                    weight += wk
                    p_sum += tait_pressure(rf, rho0, b, gamma) * wk
                    g_sum += rf * wk * ((gx - ax) * dx + (gy - ay) * dy + (gz - az) * dz)
        r = boundary_density(weight, p_sum, g_sum, rho0, b, inv_gamma)
        p = tait_pressure(r, rho0, b, gamma) / (r * r)
        v = smass[s] / r
        i = order[s]
        rho[i] = r
        p_over_rho2[i] = p
        volume[i] = v
        srho[s] = r
        sp[s] = p
        svol[s] = v


@cuda.jit
def _momentum(order, n, start, grid, spos, svel, srho, sp, smass, skind, fluid_k, paper, acc,
              body_pressure):
    """Acceleration of every fluid and board particle (fluid.momentum, gathered): gravity plus
    -sum_j m_j S_ij grad_i W_ij over the pairs with a fluid end; walls and ghosts get 0. With
    ``paper``, board particles also get paper Eq. 20's pressure sum (fluid.paper_body_pressure)."""
    h, c, alpha, beta, wall_viscosity = fluid_k[0], fluid_k[2], fluid_k[8], fluid_k[9], \
        fluid_k[10]
    gx, gy, gz = fluid_k[5], fluid_k[6], fluid_k[7]
    reach2 = 4.0 * h * h
    eta2 = 0.01 * h * h
    for s in range(cuda.grid(1), n, cuda.gridsize(1)):
        i = order[s]
        ki = skind[s]
        if ki != FLUID and ki != BODY:
            for d in range(3):
                acc[i, d] = 0.0
            continue
        fluid_i = ki == FLUID
        solid_i = ki == BODY
        xi, yi, zi = spos[s, 0], spos[s, 1], spos[s, 2]
        ui, vi, wi = svel[s, 0], svel[s, 1], svel[s, 2]
        rho_i = srho[s]
        p_i = sp[s]
        ax, ay, az = 0.0, 0.0, 0.0
        bx, by, bz = 0.0, 0.0, 0.0
        for drow in range(9):
            lo, hi = _row(start, grid, xi, yi, zi, drow)
            for t in range(lo, hi):
                kj = skind[t]
                if t == s or (not fluid_i and kj != FLUID):
                    continue
                dx = xi - spos[t, 0]
                dy = yi - spos[t, 1]
                dz = zi - spos[t, 2]
                r2 = dx * dx + dy * dy + dz * dz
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
def _kick(order, n, vel, acc, skind, svel, dt, stats):
    """u <- u + dt a for fluid particles, and the kicked velocities into slot order; resets
    the step's statistics for :func:`_update`."""
    if cuda.grid(1) == 0:
        stats[STAT_MAX_SPEED2] = 0.0
        stats[STAT_MAX_ACC2] = 0.0
        stats[STAT_MIN_RHO] = math.inf
        stats[STAT_MAX_RHO] = -math.inf
        stats[STAT_NOT_FINITE] = 0.0
        stats[STAT_OUTSIDE] = 0.0
    for s in range(cuda.grid(1), n, cuda.gridsize(1)):
        i = order[s]
        if skind[s] == FLUID:
            for d in range(3):
                vel[i, d] += dt * acc[i, d]
        for d in range(3):
            svel[s, d] = vel[i, d]


@cuda.jit
def _continuity(order, n, start, grid, spos, svel, srho, svol, skind, fluid_k, drho):
    """Density rate of every fluid particle (fluid.continuity, gathered); 0 for the others."""
    h, rho0, c, diffusion, delta = fluid_k[0], fluid_k[1], fluid_k[2], int(fluid_k[11]), \
        fluid_k[12]
    reach2 = 4.0 * h * h
    eta2 = 0.01 * h * h
    diff_coef = 2.0 * delta * h * c
    hydro = hydrostatic_diffusion_factor(diffusion, rho0, c)
    gx, gy, gz = fluid_k[5] * hydro, fluid_k[6] * hydro, fluid_k[7] * hydro
    for s in range(cuda.grid(1), n, cuda.gridsize(1)):
        i = order[s]
        if skind[s] != FLUID:
            drho[i] = 0.0
            continue
        xi, yi, zi = spos[s, 0], spos[s, 1], spos[s, 2]
        ui, vi, wi = svel[s, 0], svel[s, 1], svel[s, 2]
        rho_i = srho[s]
        div_i = 0.0
        diff_i = 0.0
        for drow in range(9):
            lo, hi = _row(start, grid, xi, yi, zi, drow)
            for t in range(lo, hi):
                if t == s:
                    continue
                dx = xi - spos[t, 0]
                dy = yi - spos[t, 1]
                dz = zi - spos[t, 2]
                r2 = dx * dx + dy * dy + dz * dz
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
def _update(n, pos, vel, acc, rho, drho, mass, kind, p_over_rho2, volume, dt, fluid_k, domain,
            stats):
    """fluid.drift_and_update: the density and position of fluid particles, ghosts drift; the
    statistics over the fluid reduced in shared memory, then once per block into ``stats``
    (max and min are exact whatever the order, the counts are whole numbers)."""
    rho0, b, gamma = fluid_k[1], fluid_k[3], fluid_k[4]
    red = cuda.shared.array((N_STATS, THREADS), dtype=np.float64)
    vmax2 = 0.0
    amax2 = 0.0
    rmin = math.inf
    rmax = -math.inf
    bad = 0.0
    outside = 0.0
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        kd = kind[i]
        if kd == GHOST:
            r = rho[i]
            p_over_rho2[i] = tait_pressure(r, rho0, b, gamma) / (r * r)
            volume[i] = mass[i] / r
            for d in range(3):
                pos[i, d] += dt * vel[i, d]
            continue
        if kd != FLUID:
            continue
        r = rho[i] + dt * drho[i]
        rho[i] = r
        p_over_rho2[i] = tait_pressure(r, rho0, b, gamma) / (r * r)
        volume[i] = mass[i] / r
        s2 = 0.0
        a2 = 0.0
        for d in range(3):
            x = pos[i, d] + dt * vel[i, d]
            pos[i, d] = x
            s2 += vel[i, d] * vel[i, d]
            a2 += acc[i, d] * acc[i, d]
            if x < domain[d] or x > domain[3 + d]:
                outside += 1.0
        if not (math.isfinite(s2) and math.isfinite(a2) and math.isfinite(r)):
            bad += 1.0
        vmax2 = max(vmax2, s2)
        amax2 = max(amax2, a2)
        rmin = min(rmin, r)
        rmax = max(rmax, r)
    t = cuda.threadIdx.x
    red[STAT_MAX_SPEED2, t] = vmax2
    red[STAT_MAX_ACC2, t] = amax2
    red[STAT_MIN_RHO, t] = rmin
    red[STAT_MAX_RHO, t] = rmax
    red[STAT_NOT_FINITE, t] = bad
    red[STAT_OUTSIDE, t] = outside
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
        cuda.atomic.max(stats, STAT_MAX_SPEED2, red[STAT_MAX_SPEED2, 0])
        cuda.atomic.max(stats, STAT_MAX_ACC2, red[STAT_MAX_ACC2, 0])
        cuda.atomic.min(stats, STAT_MIN_RHO, red[STAT_MIN_RHO, 0])
        cuda.atomic.max(stats, STAT_MAX_RHO, red[STAT_MAX_RHO, 0])
        cuda.atomic.add(stats, STAT_NOT_FINITE, red[STAT_NOT_FINITE, 0])
        cuda.atomic.add(stats, STAT_OUTSIDE, red[STAT_OUTSIDE, 0])


@cuda.jit
def _pressure_terms(n, rho, mass, fluid_k, p_over_rho2, volume):
    rho0, b, gamma = fluid_k[1], fluid_k[3], fluid_k[4]
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        r = rho[i]
        p_over_rho2[i] = tait_pressure(r, rho0, b, gamma) / (r * r)
        volume[i] = mass[i] / r


# -- the board -------------------------------------------------------------------------------


@cuda.jit
def _place_body(body_index, count, local, pose, pos, vel):
    """rigid_body.place_points on the device; ``pose`` = (R row-major 9, X 3, X_c 3, U 3,
    omega 3)."""
    for k in range(cuda.grid(1), count, cuda.gridsize(1)):
        i = body_index[k]
        lx, ly, lz = local[i, 0], local[i, 1], local[i, 2]
        x = pose[9] + pose[0] * lx + pose[1] * ly + pose[2] * lz
        y = pose[10] + pose[3] * lx + pose[4] * ly + pose[5] * lz
        z = pose[11] + pose[6] * lx + pose[7] * ly + pose[8] * lz
        pos[i, 0] = x
        pos[i, 1] = y
        pos[i, 2] = z
        rx, ry, rz = x - pose[12], y - pose[13], z - pose[14]
        om0, om1, om2 = pose[18], pose[19], pose[20]
        vel[i, 0] = pose[15] + om1 * rz - om2 * ry
        vel[i, 1] = pose[16] + om2 * rx - om0 * rz
        vel[i, 2] = pose[17] + om0 * ry - om1 * rx


@cuda.jit
def _body_resultant(body_index, count, values, mass, weighted, scale, pos, center, out):
    """rigid_body.resultant on the device, by one block in a fixed order (the same sums every
    run): out[:3] = sum f_k, out[3:] = sum (x_k - center) x f_k, f_k = scale (m_k) v_k."""
    red = cuda.shared.array((6, REDUCE_THREADS), dtype=np.float64)
    t = cuda.threadIdx.x
    sums = cuda.local.array(6, dtype=np.float64)
    for d in range(6):
        sums[d] = 0.0
    for k in range(t, count, cuda.blockDim.x):
        i = body_index[k]
        w = scale * mass[i] if weighted else scale
        fx, fy, fz = w * values[i, 0], w * values[i, 1], w * values[i, 2]
        rx, ry, rz = pos[i, 0] - center[0], pos[i, 1] - center[1], pos[i, 2] - center[2]
        sums[0] += fx
        sums[1] += fy
        sums[2] += fz
        sums[3] += ry * fz - rz * fy
        sums[4] += rz * fx - rx * fz
        sums[5] += rx * fy - ry * fx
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
            out[d] = red[d, 0]


# -- open boundary and removals --------------------------------------------------------------


@cuda.jit
def _free_boundary(n, pos, kind, rho, mass, region, h, fluid_k, buffer_z_min, keep, counts,
                   p_over_rho2, volume):
    """open_boundary.apply_free_boundary on the device: counts = (converted, removed). A new
    ghost's p/rho^2 and volume follow its reset density at once (the next step reads them)."""
    rho0, b, gamma = fluid_k[1], fluid_k[3], fluid_k[4]
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        k = kind[i]
        new_kind, reset, stays = free_boundary_rule(pos[i, 0], pos[i, 1], pos[i, 2], k, region,
                                                    h, buffer_z_min)
        keep[i] = 1 if stays else 0
        if new_kind != k:
            kind[i] = new_kind
            cuda.atomic.add(counts, 0, 1)
        if reset:
            rho[i] = rho0
            p_over_rho2[i] = tait_pressure(rho0, rho0, b, gamma) / (rho0 * rho0)
            volume[i] = mass[i] / rho0
        if not stays:
            cuda.atomic.add(counts, 1, 1)


@cuda.jit
def _flag_fluid(n, pos, rho, kind, band, domain, keep, counts):
    """keep[i] = 0 for fluid whose density is outside band = (lo, hi) or (when domain[6] > 0)
    whose position is outside domain[0:3]..domain[3:6]; counts[1] counts them."""
    check_domain = domain[6] > 0.0
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        stays = True
        if kind[i] == FLUID:
            r = rho[i]
            if r < band[0] or r > band[1]:
                stays = False
            if check_domain:
                for d in range(3):
                    if pos[i, d] < domain[d] or pos[i, d] > domain[3 + d]:
                        stays = False
        keep[i] = 1 if stays else 0
        if not stays:
            cuda.atomic.add(counts, 1, 1)


@cuda.jit
def _compact(n, keep, index, pos, vel, rho, mass, kind, ids, local, pos2, vel2, rho2, mass2,
             kind2, ids2, local2):
    """Every field's row i to row index[i] of the second set where keep[i]."""
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        if keep[i]:
            j = index[i]
            for d in range(3):
                pos2[j, d] = pos[i, d]
                vel2[j, d] = vel[i, d]
                local2[j, d] = local[i, d]
            rho2[j] = rho[i]
            mass2[j] = mass[i]
            kind2[j] = kind[i]
            ids2[j] = ids[i]


@cuda.jit
def _remap(body_index, count, index):
    for k in range(cuda.grid(1), count, cuda.gridsize(1)):
        body_index[k] = index[body_index[k]]


# -- the stepper -----------------------------------------------------------------------------

# the host state's fields and the device arrays that hold them, as 2-D rows
_FIELDS = ParticleState.FIELDS


def _field_buffers(capacity: int) -> dict:
    """Device arrays for the ParticleState fields of ``capacity`` particles."""
    return {"pos": cuda.device_array((capacity, 3)), "vel": cuda.device_array((capacity, 3)),
            "rho": cuda.device_array(capacity), "mass": cuda.device_array(capacity),
            "kind": cuda.device_array(capacity, dtype=np.int8),
            "ids": cuda.device_array(capacity, dtype=np.int64),
            "local": cuda.device_array((capacity, 3))}


class CudaFluidStepper:
    """:class:`surfview.physics.stepper.FluidStepper`'s interface on the device (see the module
    docstring). ``state`` is the host's copy, brought up to date when read."""

    def __init__(self, state: ParticleState, params, lower, upper):
        self._host = state
        self.params = params
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.launch = Launch(simulated())
        p = params
        self.fluid_k = (float(p.h), float(p.rho0), float(p.sound_speed), float(p.tait_b),
                        float(p.gamma), *(float(g) for g in p.gravity),
                        float(p.viscosity_alpha), float(p.viscosity_beta),
                        float(p.wall_viscosity), float(p.diffusion), float(p.delta))
        self.cell_size = 2.0 * p.h
        dims = np.maximum(np.ceil((self.upper - self.lower) / self.cell_size).astype(np.int64), 1)
        self.dims = dims
        self.ncell = int(np.prod(dims))
        self.grid = (*(float(v) for v in self.lower), 1.0 / self.cell_size,
                     *(float(v) for v in dims))
        self.domain = (*(float(v) for v in self.lower), *(float(v) for v in self.upper), 1.0)
        self.paper_coupling = False
        self.body_motion = np.zeros(12)
        self.steps = 0
        self.launches = 0  # kernel launches since construction
        self.profile: dict[str, float] | None = None
        self._cell_count = cuda.device_array(self.ncell, dtype=np.int32)
        self._fluid_count = cuda.device_array(self.ncell, dtype=np.int32)
        self._cell_start = cuda.device_array(self.ncell + 1, dtype=np.int64)
        self._stats = cuda.device_array(N_STATS, dtype=np.float64)
        self._counts = cuda.device_array(2, dtype=np.int32)
        self._loads = cuda.device_array(6, dtype=np.float64)
        self._totals = cuda.device_array(SCAN_WIDTH, dtype=np.int64)
        self._capacity = 0
        self._upload_all()

    # -- device buffers ----------------------------------------------------------------------

    def _allocate(self, capacity: int) -> None:
        """Device buffers with room for ``capacity`` particles (fields, their slot-order copies,
        work arrays), keeping the live rows of the fields."""
        old = getattr(self, "_d", None)
        n_old = getattr(self, "n", 0)
        d = _field_buffers(capacity)
        if old is not None and n_old:
            for name in _FIELDS:
                d[name][:n_old] = old[name][:n_old]
        self._d = d
        self._spare = None  # second set for compaction, made when first needed
        w = {"acc": cuda.device_array((capacity, 3)),
             "body_pressure": cuda.device_array((capacity, 3)),
             "drho": cuda.device_array(capacity), "p_over_rho2": cuda.device_array(capacity),
             "volume": cuda.device_array(capacity),
             "cell_of": cuda.device_array(capacity, dtype=np.int64),
             "rank": cuda.device_array(capacity, dtype=np.int32),
             "order": cuda.device_array(capacity, dtype=np.int64),
             "keep": cuda.device_array(capacity, dtype=np.int32),
             "index": cuda.device_array(capacity + 1, dtype=np.int64),
             "spos": cuda.device_array((capacity, 3)), "svel": cuda.device_array((capacity, 3)),
             "srho": cuda.device_array(capacity), "sp": cuda.device_array(capacity),
             "svol": cuda.device_array(capacity), "smass": cuda.device_array(capacity),
             "skind": cuda.device_array(capacity, dtype=np.int8)}
        if old is not None and n_old:
            for name in ("p_over_rho2", "volume", "acc"):
                w[name][:n_old] = self._w[name][:n_old]
        self._w = w
        self._capacity = capacity

    def _reserve(self, total: int) -> None:
        if total > self._capacity:
            self._allocate(max(total, int(ParticleState.GROWTH * self._capacity) + 64))

    def _upload_all(self) -> None:
        """Copy the host's particles to the device (at construction)."""
        s = self._host
        self.n = s.n
        self._reserve(max(s.capacity, s.n, 1))
        for name in _FIELDS:
            if s.n:
                self._d[name][:s.n] = np.ascontiguousarray(getattr(s, name))
        self.body_index_host = np.flatnonzero(s.kind == BODY)
        self._body_local = np.ascontiguousarray(s.local[self.body_index_host])
        self._body_index = cuda.to_device(self.body_index_host.astype(np.int64)) \
            if len(self.body_index_host) else cuda.device_array(1, dtype=np.int64)
        self._launch(_pressure_terms, self.n, self.n, self._d["rho"], self._d["mass"],
                     self.fluid_k, self._w["p_over_rho2"], self._w["volume"])
        self._fresh = True

    def _launch(self, kernel, n, *args) -> None:
        """Launch over n items (the kernel strides over what the grid does not cover)."""
        self._run(kernel, self.launch.over(n), *args)

    def _run(self, kernel, shape, *args) -> None:
        kernel[shape](*args)
        self.launches += 1

    # -- the host's copy ---------------------------------------------------------------------

    @property
    def state(self) -> ParticleState:
        """The host's ParticleState, copied from the device if a step changed it since."""
        if not self._fresh:
            s = self._host
            s.resize(self.n)
            for name in _FIELDS:
                if self.n:
                    getattr(s, name)[:] = self._d[name][:self.n].copy_to_host()
            self._fresh = True
        return self._host

    def pressure(self) -> np.ndarray:
        p = self.params
        return p.tait_b * ((self.state.rho / p.rho0) ** p.gamma - 1.0)

    @property
    def body_index(self) -> np.ndarray:
        """Board particles' indices in the host's copy (board particles are never removed, and
        removal keeps the order, so their indices only shift)."""
        if len(self.body_index_host):
            self.body_index_host = self._body_index.copy_to_host()
        return self.body_index_host

    @property
    def acc(self) -> np.ndarray:
        """The last step's accelerations, copied to the host (for tests and studies)."""
        return self._w["acc"][:self.n].copy_to_host()

    def particles_changed(self) -> None:
        """Nothing to refit: the device's work arrays have the buffers' capacity."""

    def _lap(self, phase: str) -> None:
        if self.profile is not None:
            cuda.synchronize()
            now = time.perf_counter()
            self.profile[phase] = self.profile.get(phase, 0.0) + now - self._last_lap
            self._last_lap = now

    # -- the step ----------------------------------------------------------------------------

    def _bin(self) -> None:
        n, w = self.n, self._w
        self._launch(_clear_cells, self.ncell, self.ncell, self._cell_count, self._fluid_count)
        self._launch(_count_cells, n, self._d["pos"], self._d["kind"], n, self.grid, w["cell_of"],
                     w["rank"], self._cell_count, self._fluid_count)
        self._scan(self._cell_count, self.ncell, self._cell_start)
        self._launch(_scatter, n, w["cell_of"], w["rank"], self._cell_start, n, w["order"])
        self._launch(_sort_cells, self.ncell, self._cell_start, self.ncell, self._d["kind"],
                     w["order"])
        d = self._d
        self._launch(_to_slots, n, w["order"], n, d["pos"], d["vel"], d["rho"], w["p_over_rho2"],
                     w["volume"], d["mass"], d["kind"], w["spos"], w["svel"], w["srho"], w["sp"],
                     w["svol"], w["smass"], w["skind"])

    def _scan(self, values, n: int, out) -> None:
        """out[i] = sum of values[:i] for i in 0..n: chunk totals, their scan, each chunk's."""
        width = max(1, min(self.launch.scan_width, n))
        chunk = max(1, (n + width - 1) // width)
        width = max(1, (n + chunk - 1) // chunk)
        totals = self._totals
        self._launch(_scan_totals, width, values, n, chunk, width, totals)
        self._run(_scan_offsets, (1, width), totals, width)
        self._launch(_scan_chunks, width, values, n, chunk, width, totals, out)

    def compute_forces(self) -> None:
        """Binning, boundary pressure and accelerations at the current state."""
        self._last_lap = time.perf_counter()
        self._bin()
        self._lap("neighbours")
        n, d, w = self.n, self._d, self._w
        self._launch(_boundary_pressure, n, w["order"], n, self._cell_start, self._fluid_count,
                     self.grid, w["spos"],
                     w["srho"], w["sp"], w["svol"], w["skind"], w["smass"], self.fluid_k,
                     tuple(float(v) for v in self.body_motion), d["rho"], w["p_over_rho2"],
                     w["volume"])
        self._lap("boundary")
        self._launch(_momentum, n, w["order"], n, self._cell_start, self.grid, w["spos"],
                     w["svel"], w["srho"], w["sp"], w["smass"], w["skind"], self.fluid_k,
                     self.paper_coupling, w["acc"], w["body_pressure"])
        self._lap("momentum")
        self._fresh = False

    def advance(self, dt: float):
        """Kick, continuity with the kicked velocities, drift; the step's statistics."""
        self._last_lap = time.perf_counter()
        n, d, w = self.n, self._d, self._w
        self._launch(_kick, n, w["order"], n, d["vel"], w["acc"], w["skind"], w["svel"],
                     float(dt), self._stats)
        self._launch(_continuity, n, w["order"], n, self._cell_start, self.grid, w["spos"],
                     w["svel"], w["srho"], w["svol"], w["skind"], self.fluid_k, w["drho"])
        self._lap("continuity")
        self._launch(_update, n, n, d["pos"], d["vel"], w["acc"], d["rho"], w["drho"], d["mass"],
                     d["kind"], w["p_over_rho2"], w["volume"], float(dt), self.fluid_k,
                     self.domain, self._stats)
        raw = self._stats.copy_to_host()
        self._lap("update")
        self.steps += 1
        self._fresh = False
        return StepStats(
            max_speed=float(np.sqrt(raw[STAT_MAX_SPEED2])),
            max_acceleration=float(np.sqrt(raw[STAT_MAX_ACC2])),
            min_density=float(raw[STAT_MIN_RHO]), max_density=float(raw[STAT_MAX_RHO]),
            not_finite=int(raw[STAT_NOT_FINITE]), outside=int(raw[STAT_OUTSIDE]))

    def step(self, dt: float):
        self.compute_forces()
        return self.advance(dt)

    # -- the board ---------------------------------------------------------------------------

    def place_body(self, body) -> None:
        """Board particles where the body's pose says, with its rigid-body velocity."""
        count = len(self.body_index_host)
        if not count:
            return
        pose = (*(float(v) for v in np.asarray(body.rotation).ravel()),
                *(float(v) for v in body.position), *(float(v) for v in body.center_of_mass),
                *(float(v) for v in body.com_velocity), *(float(v) for v in body.omega))
        self._launch(_place_body, count, self._body_index, count, self._d["local"], pose,
                     self._d["pos"], self._d["vel"])
        self._fresh = False

    def body_resultant(self, paper: bool, scale: float, center) -> np.ndarray:
        """Force and torque about ``center`` on the board: sum of scale m_k a_k (the reaction),
        or with ``paper`` of scale times Eq. 20's pressure sum."""
        count = len(self.body_index_host)
        if not count:
            return np.zeros(6)
        values = self._w["body_pressure"] if paper else self._w["acc"]
        self._run(_body_resultant, (1, self.launch.reduce_threads), self._body_index, count,
                  values, self._d["mass"], not paper, float(scale), self._d["pos"],
                  tuple(float(v) for v in center), self._loads)
        return self._loads.copy_to_host()

    def body_points(self, body) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The board particles' positions and velocities, computed on the host from the pose
        (the same formula as the device's placement) as compact arrays, with their indices."""
        count = len(self._body_local)
        pos = np.empty((count, 3))
        vel = np.empty((count, 3))
        place_points(self._body_local, np.arange(count), body.rotation, body.position,
                     body.center_of_mass, body.com_velocity, body.omega, pos, vel)
        return pos, vel, np.arange(count)

    # -- removals and the open boundary -----------------------------------------------------

    def _compact(self, removed: int) -> None:
        """Drop the particles whose keep flag is 0, keeping the others' order."""
        n, w = self.n, self._w
        self._scan(w["keep"], n, w["index"])
        if self._spare is None:
            self._spare = _field_buffers(self._capacity)
        self._launch(_compact, n, n, w["keep"], w["index"],
                     *(self._d[name] for name in _FIELDS), *(self._spare[name] for name in _FIELDS))
        self._d, self._spare = self._spare, self._d
        count = len(self.body_index_host)
        if count:
            self._launch(_remap, count, self._body_index, count, w["index"])
        self.n = n - removed
        self._launch(_pressure_terms, self.n, self.n, self._d["rho"], self._d["mass"],
                     self.fluid_k, w["p_over_rho2"], w["volume"])
        self._fresh = False

    def _remove_fluid(self, band, domain) -> int:
        """Remove the fluid outside the density band = (lo, hi) or, when domain[6] > 0, outside
        domain[0:3]..domain[3:6] (:func:`_flag_fluid`); how many."""
        self._counts[:] = np.zeros(2, dtype=np.int32)
        self._launch(_flag_fluid, self.n, self.n, self._d["pos"], self._d["rho"],
                     self._d["kind"], band, domain, self._w["keep"], self._counts)
        removed = int(self._counts.copy_to_host()[1])
        if removed:
            self._compact(removed)
        return removed

    def remove_fluid_outside_band(self, lo: float, hi: float) -> int:
        """Remove the fluid particles whose density is outside [lo, hi]; how many."""
        return self._remove_fluid((float(lo), float(hi)), (*self.domain[:6], 0.0))

    def remove_fluid_outside_domain(self, lower, upper) -> int:
        """Remove the fluid particles outside lower..upper; how many."""
        return self._remove_fluid((-math.inf, math.inf),
                                  (*(float(v) for v in lower), *(float(v) for v in upper), 1.0))

    def update_open_boundary(self, boundary, dt: float) -> bool:
        """OpenBoundary.update on the device: the free-boundary rules, the removal of the
        ghosts beyond h, and a new inflow layer from the host when one is due."""
        self._counts[:] = np.zeros(2, dtype=np.int32)
        region = (*(float(v) for v in boundary.lower), *(float(v) for v in boundary.upper))
        self._launch(_free_boundary, self.n, self.n, self._d["pos"], self._d["kind"],
                     self._d["rho"], self._d["mass"], region, float(boundary.h), self.fluid_k,
                     float(boundary.buffer_z_min()), self._w["keep"], self._counts,
                     self._w["p_over_rho2"], self._w["volume"])
        converted, removed = (int(v) for v in self._counts.copy_to_host())
        self._fresh = False
        if removed:
            boundary.removed += removed
            self._compact(removed)
        fed = boundary.feed(_DeviceAppender(self), dt)
        return fed or removed > 0 or converted > 0

    def append(self, pos, vel, rho, mass, kind) -> None:
        """Add particles (an inflow layer) after the live ones, with fresh ids."""
        k = len(pos)
        n = self.n
        self._reserve(n + k)
        extra = dict(pos=pos, vel=vel, rho=rho, mass=mass, kind=kind,
                     ids=self._host.new_ids(k), local=np.zeros((k, 3)))
        for name in _FIELDS:
            host = np.ascontiguousarray(np.asarray(extra[name]).astype(
                self._d[name].dtype))
            self._d[name][n:n + k] = host
        self.n = n + k
        self._launch(_pressure_terms, k, self.n, self._d["rho"], self._d["mass"], self.fluid_k,
                     self._w["p_over_rho2"], self._w["volume"])
        self._fresh = False


class _DeviceAppender:
    """What OpenBoundary.feed appends to: the device's particles."""

    def __init__(self, stepper: CudaFluidStepper):
        self.stepper = stepper

    def append(self, **fields) -> None:
        self.stepper.append(**fields)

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
  step to step. Per step the host sends the board's pose and motion, the time step and the
  open boundary's region (three small arrays) and receives six statistics (for the time step
  and the watchdog), the board's force and torque (six more) and the open boundary's counts.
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

**Batches.** Every kernel serves K runs of one scene at once (:class:`CudaBatch`; a run alone
is a batch of one): run r owns rows r cap .. r cap + n_r of the particle arrays and its own
block of cells, its inputs and results are rows of the small per-run arrays, and the launches
above are made once per step for all K runs. Each run keeps its own ``Simulation`` and steps
in a thread of its own, meeting the others at a step's three device phases
(:meth:`Simulation.step`) or once for several steps (:meth:`Simulation.step_many`: the
"steps" meeting, whose steps :mod:`surfview.simulation.batch_steps` takes for all runs).

Every kernel loops over its items with a grid stride, so any launch shape is correct: on a GPU
blocks of :data:`THREADS` threads, under numba-cuda's simulator (``NUMBA_ENABLE_CUDASIM=1``,
which runs each thread as a Python thread) a handful of threads, so that the tests run on any
machine.
"""

from __future__ import annotations

import logging
import math
import threading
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
    boundary_state,
    diffusion_pair,
    hydrostatic_diffusion_factor,
    momentum_pair,
    rigid_acceleration,
    tait_pressure,
)
from .kernel import cubic_dwdr_over_r, cubic_w
from .open_boundary import free_boundary_rule
from .particles import BODY, FLUID, GHOST, WALL, ParticleState, fluid_summary
from .rigid_body import place_points
from .stepper import StepStats

THREADS = 128  # threads per block on a GPU
REDUCE_THREADS = 256  # threads of the one-block reductions (a power of two)
SCAN_WIDTH = 1024  # chunks of a scan: one block scans their totals in shared memory
FLUID_LAST = 1 << 40  # sort key offset that puts a cell's other particles after its fluid
MOTION_AT = 21  # a run's frame: the board's pose (21 numbers), then its motion (12)
FRAME = MOTION_AT + 12

log = logging.getLogger(__name__)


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

# Every kernel serves a batch of K runs of one scene (K = 1 for a single run). Run r owns the
# particle rows r cap .. r cap + n_of[r] and the cells r ncell .. (r + 1) ncell, so a neighbour
# walk never leaves its run. Kernels over particle rows are launched on a grid of (blocks, K):
# blockIdx.y is the run, the x dimension strides over its rows. Kernels over slots (the cell
# list's order, all runs' live particles packed) find a slot's run from its row.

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
def _count_cells(pos, kind, cap, n_of, grid, ncell, cell_of, rank, cell_count, fluid_count):
    """Cell of every particle (clamped into its run's grid, x fastest), its rank among the
    particles counted into that cell so far, and each cell's fluid particles (walls and the
    board skip the cells without: most walls are dry). ``grid`` = (origin xyz, 1/cell size,
    nx, ny, nz)."""
    ox, oy, oz, inv = grid[0], grid[1], grid[2], grid[3]
    nx, ny, nz = int(grid[4]), int(grid[5]), int(grid[6])
    first, r = cuda.grid(2)
    for j in range(first, n_of[r], cuda.gridsize(2)[0]):
        i = r * cap + j
        ix = _cell_coordinate(pos[i, 0], ox, inv, nx)
        iy = _cell_coordinate(pos[i, 1], oy, inv, ny)
        iz = _cell_coordinate(pos[i, 2], oz, inv, nz)
        c = r * ncell + (iz * ny + iy) * nx + ix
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
def _scatter(cell_of, rank, start, cap, n_of, order):
    first, r = cuda.grid(2)
    for j in range(first, n_of[r], cuda.gridsize(2)[0]):
        i = r * cap + j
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
def _row_cells(grid, x, y, z, drow, first_cell):
    """First and last cell of the row (ix-1..ix+1, iy + dy, iz + dz) around (x, y, z) in the
    run whose cells start at ``first_cell``, ``drow`` in 0..8 numbering (dy, dz); (0, -1) when
    the row is outside the grid."""
    inv = grid[3]
    nx, ny, nz = int(grid[4]), int(grid[5]), int(grid[6])
    ix = _cell_coordinate(x, grid[0], inv, nx)
    jy = _cell_coordinate(y, grid[1], inv, ny) + drow % 3 - 1
    jz = _cell_coordinate(z, grid[2], inv, nz) + drow // 3 - 1
    if jy < 0 or jy >= ny or jz < 0 or jz >= nz:
        return 0, -1
    first = first_cell + (jz * ny + jy) * nx
    return first + max(ix - 1, 0), first + min(ix + 1, nx - 1)


@cuda.jit(device=True, inline=True)
def _row(start, grid, x, y, z, drow, first_cell):
    """First and past-the-last slot of that row of cells (one contiguous run of slots)."""
    c0, c1 = _row_cells(grid, x, y, z, drow, first_cell)
    if c1 < c0:
        return 0, 0
    return start[c0], start[c1 + 1]


# -- the SPH terms ---------------------------------------------------------------------------


@cuda.jit
def _boundary_pressure(order, n, cap, ncell, start, fluid_count, grid, spos, srho, sp, svol,
                       skind, smass, fluid_k, frames, rho, p_over_rho2, volume):
    """Adami's extrapolated pressure on every wall and board particle (fluid.boundary_pressure),
    written to the particle and to its slot (the fluid slots the loop reads are not written).
    A board particle's own acceleration comes from its run's body motion, frames[r, 21:33]."""
    h, rho0, b, gamma = fluid_k[0], fluid_k[1], fluid_k[3], fluid_k[4]
    gx, gy, gz = fluid_k[5], fluid_k[6], fluid_k[7]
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
            m = MOTION_AT
            ax, ay, az = rigid_acceleration(
                (frames[r, m], frames[r, m + 1], frames[r, m + 2], frames[r, m + 3],
                 frames[r, m + 4], frames[r, m + 5], frames[r, m + 6], frames[r, m + 7],
                 frames[r, m + 8], frames[r, m + 9], frames[r, m + 10], frames[r, m + 11]),
                xw, yw, zw)
        weight = 0.0
        p_sum = 0.0
        g_sum = 0.0
        for drow in range(9):
            c0, c1 = _row_cells(grid, xw, yw, zw, drow, r * ncell)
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
        rw, p = boundary_state(weight, p_sum, g_sum, rho0, b, inv_gamma)
        v = smass[s] / rw
        rho[i] = rw
        p_over_rho2[i] = p
        volume[i] = v
        srho[s] = rw
        sp[s] = p
        svol[s] = v


@cuda.jit
def _momentum(order, n, cap, ncell, start, grid, spos, svel, srho, sp, smass, skind, fluid_k,
              paper, acc, body_pressure):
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
            lo, hi = _row(start, grid, xi, yi, zi, drow, first_cell)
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
def _kick(order, n, cap, vel, acc, skind, svel, dts, runs, stats):
    """u <- u + dt_r a for fluid particles, and the kicked velocities into slot order; resets
    every run's statistics for :func:`_update`."""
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
def _continuity(order, n, cap, ncell, start, grid, spos, svel, srho, svol, skind, fluid_k,
                drho):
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
        first_cell = (i // cap) * ncell
        xi, yi, zi = spos[s, 0], spos[s, 1], spos[s, 2]
        ui, vi, wi = svel[s, 0], svel[s, 1], svel[s, 2]
        rho_i = srho[s]
        div_i = 0.0
        diff_i = 0.0
        for drow in range(9):
            lo, hi = _row(start, grid, xi, yi, zi, drow, first_cell)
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
def _update(cap, n_of, pos, vel, acc, rho, drho, mass, kind, p_over_rho2, volume, dts, fluid_k,
            domain, stats):
    """fluid.drift_and_update: the density and position of fluid particles, ghosts drift; each
    run's statistics over its fluid reduced in shared memory, then once per block into
    ``stats[r]`` (every block serves one run; max and min are exact whatever the order, the
    counts are whole numbers)."""
    rho0, b, gamma = fluid_k[1], fluid_k[3], fluid_k[4]
    red = cuda.shared.array((N_STATS, THREADS), dtype=np.float64)
    vmax2 = 0.0
    amax2 = 0.0
    rmin = math.inf
    rmax = -math.inf
    bad = 0.0
    outside = 0.0
    first, run = cuda.grid(2)
    dt = dts[run]
    for j in range(first, n_of[run], cuda.gridsize(2)[0]):
        i = run * cap + j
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
        cuda.atomic.max(stats, (run, STAT_MAX_SPEED2), red[STAT_MAX_SPEED2, 0])
        cuda.atomic.max(stats, (run, STAT_MAX_ACC2), red[STAT_MAX_ACC2, 0])
        cuda.atomic.min(stats, (run, STAT_MIN_RHO), red[STAT_MIN_RHO, 0])
        cuda.atomic.max(stats, (run, STAT_MAX_RHO), red[STAT_MAX_RHO, 0])
        cuda.atomic.add(stats, (run, STAT_NOT_FINITE), red[STAT_NOT_FINITE, 0])
        cuda.atomic.add(stats, (run, STAT_OUTSIDE), red[STAT_OUTSIDE, 0])


@cuda.jit
def _pressure_terms(cap, n_of, rho, mass, fluid_k, p_over_rho2, volume):
    """p/rho^2 and the volume of every live particle of every run."""
    rho0, b, gamma = fluid_k[1], fluid_k[3], fluid_k[4]
    first, r = cuda.grid(2)
    for j in range(first, n_of[r], cuda.gridsize(2)[0]):
        i = r * cap + j
        rr = rho[i]
        p_over_rho2[i] = tait_pressure(rr, rho0, b, gamma) / (rr * rr)
        volume[i] = mass[i] / rr


@cuda.jit
def _pressure_terms_of(first, count, rho, mass, fluid_k, p_over_rho2, volume):
    """The same for the rows first .. first + count (a new inflow layer)."""
    rho0, b, gamma = fluid_k[1], fluid_k[3], fluid_k[4]
    for k in range(cuda.grid(1), count, cuda.gridsize(1)):
        i = first + k
        rr = rho[i]
        p_over_rho2[i] = tait_pressure(rr, rho0, b, gamma) / (rr * rr)
        volume[i] = mass[i] / rr


# -- the board -------------------------------------------------------------------------------


@cuda.jit
def _place_body(body_index, count, cap, local, frames, pos, vel):
    """rigid_body.place_points on the device; run r's pose is frames[r, :21] = (R row-major 9,
    X 3, X_c 3, U 3, omega 3)."""
    for k in range(cuda.grid(1), count, cuda.gridsize(1)):
        i = body_index[k]
        r = i // cap
        lx, ly, lz = local[i, 0], local[i, 1], local[i, 2]
        x = frames[r, 9] + frames[r, 0] * lx + frames[r, 1] * ly + frames[r, 2] * lz
        y = frames[r, 10] + frames[r, 3] * lx + frames[r, 4] * ly + frames[r, 5] * lz
        z = frames[r, 11] + frames[r, 6] * lx + frames[r, 7] * ly + frames[r, 8] * lz
        pos[i, 0] = x
        pos[i, 1] = y
        pos[i, 2] = z
        rx, ry, rz = x - frames[r, 12], y - frames[r, 13], z - frames[r, 14]
        om0, om1, om2 = frames[r, 18], frames[r, 19], frames[r, 20]
        vel[i, 0] = frames[r, 15] + om1 * rz - om2 * ry
        vel[i, 1] = frames[r, 16] + om2 * rx - om0 * rz
        vel[i, 2] = frames[r, 17] + om0 * ry - om1 * rx


@cuda.jit
def _body_resultant(body_index, body_start, values, mass, weighted, pos, frames, out):
    """rigid_body.resultant on the device, one block per run in a fixed order (the same sums
    every run): out[r, :3] = sum f_k, out[r, 3:] = sum (x_k - X_c) x f_k over run r's board,
    f_k = (m_k) v_k, X_c = frames[r, 12:15] its centre of mass."""
    red = cuda.shared.array((6, REDUCE_THREADS), dtype=np.float64)
    r = cuda.blockIdx.x
    t = cuda.threadIdx.x
    sums = cuda.local.array(6, dtype=np.float64)
    for d in range(6):
        sums[d] = 0.0
    cx, cy, cz = frames[r, 12], frames[r, 13], frames[r, 14]
    for k in range(body_start[r] + t, body_start[r + 1], cuda.blockDim.x):
        i = body_index[k]
        w = mass[i] if weighted else 1.0
        fx, fy, fz = w * values[i, 0], w * values[i, 1], w * values[i, 2]
        rx, ry, rz = pos[i, 0] - cx, pos[i, 1] - cy, pos[i, 2] - cz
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
            out[r, d] = red[d, 0]


# -- open boundary and removals --------------------------------------------------------------


@cuda.jit
def _free_boundary(cap, n_of, pos, kind, rho, mass, regions, fluid_k, keep, counts, p_over_rho2,
                   volume):
    """open_boundary.apply_free_boundary on the device, run r's region, h and inflow buffer in
    regions[r] = (lower xyz, upper xyz, h, buffer_z_min): counts[r] = (converted, removed). A
    new ghost's p/rho^2 and volume follow its reset density at once (the next step reads them).
    Every row of a run's share past its live particles is marked not kept, for the compaction's
    scan."""
    rho0, b, gamma = fluid_k[1], fluid_k[3], fluid_k[4]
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
        k = kind[i]
        new_kind, reset, stays = free_boundary_rule(pos[i, 0], pos[i, 1], pos[i, 2], k, region,
                                                    h, buffer_z_min)
        keep[i] = 1 if stays else 0
        if new_kind != k:
            kind[i] = new_kind
            cuda.atomic.add(counts, (r, 0), 1)
        if reset:
            rho[i] = rho0
            p_over_rho2[i] = tait_pressure(rho0, rho0, b, gamma) / (rho0 * rho0)
            volume[i] = mass[i] / rho0
        if not stays:
            cuda.atomic.add(counts, (r, 1), 1)


@cuda.jit
def _flag_fluid(cap, n_of, pos, rho, kind, which, band, domain, keep, counts):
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
def _compact(cap, n_of, keep, index, n_after, pos, vel, rho, mass, kind, ids, local, pos2, vel2,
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
            k = base + index[i] - index[base]
            for d in range(3):
                pos2[k, d] = pos[i, d]
                vel2[k, d] = vel[i, d]
                local2[k, d] = local[i, d]
            rho2[k] = rho[i]
            mass2[k] = mass[i]
            kind2[k] = kind[i]
            ids2[k] = ids[i]


@cuda.jit
def _remap(body_index, count, cap, index):
    for k in range(cuda.grid(1), count, cuda.gridsize(1)):
        i = body_index[k]
        base = (i // cap) * cap
        body_index[k] = base + index[i] - index[base]


# -- the batch -------------------------------------------------------------------------------

# the host state's fields and the device arrays that hold them, as 2-D rows
_FIELDS = ParticleState.FIELDS


def _field_buffers(capacity: int) -> dict:
    """Device arrays for the ParticleState fields of ``capacity`` particles."""
    return {"pos": cuda.device_array((capacity, 3)), "vel": cuda.device_array((capacity, 3)),
            "rho": cuda.device_array(capacity), "mass": cuda.device_array(capacity),
            "kind": cuda.device_array(capacity, dtype=np.int8),
            "ids": cuda.device_array(capacity, dtype=np.int64),
            "local": cuda.device_array((capacity, 3))}


def _work_buffers(capacity: int) -> dict:
    """The step's work arrays for ``capacity`` particle rows: rates, pressure terms, the cell
    list's bookkeeping and the slot-order copies the pair loops read."""
    return {"acc": cuda.device_array((capacity, 3)),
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


def fluid_constants(p) -> tuple:
    """The fluid parameters every kernel reads, as one tuple (``fluid_k``)."""
    return (float(p.h), float(p.rho0), float(p.sound_speed), float(p.tait_b), float(p.gamma),
            *(float(g) for g in p.gravity), float(p.viscosity_alpha), float(p.viscosity_beta),
            float(p.wall_viscosity), float(p.diffusion), float(p.delta))


def stats_vectors(raw: np.ndarray) -> np.ndarray:
    """Rows of the device's raw statistics [..., N_STATS] as :func:`reduce_stats`' six values
    [..., 6], in the order of :class:`StepStats` (speeds and accelerations, not their
    squares)."""
    out = np.empty((*raw.shape[:-1], 6))
    out[..., 0] = np.sqrt(raw[..., STAT_MAX_SPEED2])
    out[..., 1] = np.sqrt(raw[..., STAT_MAX_ACC2])
    out[..., 2] = raw[..., STAT_MIN_RHO]
    out[..., 3] = raw[..., STAT_MAX_RHO]
    out[..., 4] = raw[..., STAT_NOT_FINITE]
    out[..., 5] = raw[..., STAT_OUTSIDE]
    return out


def stats_of(raw: np.ndarray) -> StepStats:
    """A run's :class:`StepStats` from its row of the device's raw statistics."""
    return StepStats.from_vector(stats_vectors(raw))


class BatchError(RuntimeError):
    """A batch of runs cannot go on: its runs differ where they must not, or fell out of step,
    or a batched launch failed (every run of the batch ends with it)."""


class CudaBatch:
    """The device's particles of K runs of one scene, stepped by one set of launches.

    Each run is a :class:`CudaFluidStepper` (its ``Simulation`` sees only that), registered
    before :meth:`seal` allocates the device arrays: run r owns rows r cap .. r cap + n_r of
    every particle array and the cells r ncell .. (r + 1) ncell of the cell list. The runs may
    differ in anything the fluid kernels do not read (the controller, the surfer, the time
    step, the duration, the watchdog), not in the fluid's parameters or the domain.

    The runs step in lockstep, each in a thread of its own: a step's three device phases
    (``forces``: the board's placement, binning, boundary pressure, momentum and the board's
    loads; ``advance``: kick, continuity, update; ``boundary``: the free-boundary rules and the
    compaction) are each done once for all runs, by the last run to arrive at it
    (:meth:`meet`), while the others wait. What only one run does now and then (a watchdog's
    removal, a new inflow layer, a copy of its particles to the host) it does at once, under
    the device lock. A run that ends leaves the batch (:meth:`leave`) and the others go on.
    """

    def __init__(self):
        self.launch = Launch(simulated())
        self.views: list[CudaFluidStepper] = []
        self.sealed = False
        self.launches = 0  # kernel launches since construction
        self.profile: dict[str, float] | None = None
        self.version = 0  # counts the device operations that change the particles
        self.phases: dict[str, int] = {}  # how many times each phase was done (for all runs)
        self.device_lock = threading.RLock()
        self._meeting = threading.Condition()
        self._active: set[int] = set()
        self._requests: dict[int, object] = {}
        self._phase: str | None = None
        self._generation = 0
        self._results: dict[int, object] = {}
        self._error: BaseException | None = None
        self._last_lap = 0.0

    # -- joining -----------------------------------------------------------------------------

    def register(self, view: CudaFluidStepper) -> int:
        """Add a run (before :meth:`seal`); its index in the batch."""
        if self.sealed:
            raise BatchError("this batch is sealed: its device arrays exist, no run can join")
        self.views.append(view)
        return len(self.views) - 1

    def withdraw(self, view: CudaFluidStepper) -> None:
        """Remove a run registered by a Simulation that then failed to build (before seal)."""
        if not self.sealed and view in self.views:
            self.views.remove(view)
            for r, v in enumerate(self.views):
                v.run = r

    def seal(self) -> None:
        """Allocate the device arrays for the registered runs and copy their particles up."""
        if self.sealed:
            return
        if not self.views:
            raise BatchError("a batch needs at least one run")
        first = self.views[0]
        for v in self.views[1:]:
            if v.fluid_k != first.fluid_k:
                raise BatchError(f"runs {first.run} and {v.run} of a batch differ in the fluid's "
                                 f"parameters (physics.*); batch only runs that share them")
            if not (np.array_equal(v.lower, first.lower) and np.array_equal(v.upper, first.upper)):
                raise BatchError(f"runs {first.run} and {v.run} of a batch differ in "
                                 f"domain.min/max; batch only runs that share the domain")
        self.runs = len(self.views)
        self.fluid_k = first.fluid_k
        p = first.params
        self.cell_size = 2.0 * p.h
        dims = np.maximum(np.ceil((first.upper - first.lower) / self.cell_size).astype(np.int64),
                          1)
        self.dims = dims
        self.ncell = int(np.prod(dims))
        self.grid = (*(float(v) for v in first.lower), 1.0 / self.cell_size,
                     *(float(v) for v in dims))
        self.domain = (*(float(v) for v in first.lower), *(float(v) for v in first.upper), 1.0)
        k = self.runs
        cells = k * self.ncell
        self._cell_count = cuda.device_array(cells, dtype=np.int32)
        self._fluid_count = cuda.device_array(cells, dtype=np.int32)
        self._cell_start = cuda.device_array(cells + 1, dtype=np.int64)
        self._stats = cuda.device_array((k, N_STATS), dtype=np.float64)
        self._counts = cuda.device_array((k, 2), dtype=np.int32)
        self._no_counts = np.zeros((k, 2), dtype=np.int32)
        self._loads = cuda.device_array((k, 6), dtype=np.float64)
        self.frames_host = np.zeros((k, FRAME))
        self._frames = cuda.to_device(self.frames_host)
        self.dts_host = np.zeros(k)
        self._dts = cuda.to_device(self.dts_host)
        self.regions_host = np.zeros((k, 8))
        self._regions = cuda.to_device(self.regions_host)
        self._totals = cuda.device_array(SCAN_WIDTH, dtype=np.int64)
        self.counts = [v._host.n for v in self.views]
        largest = max(max(v._host.capacity, v._host.n) for v in self.views)
        cap = largest if k == 1 else max(largest, int(1.25 * max(self.counts)) + 64)
        self._layout(max(cap, 1), [v._host for v in self.views])
        self._active = set(range(k))
        self.sealed = True

    def _layout(self, cap: int, states: list[ParticleState]) -> None:
        """Device buffers with ``cap`` rows per run, filled from the host's ``states``."""
        self.cap = cap
        k = self.runs
        self._d = _field_buffers(k * cap)
        self._spare = None  # second set for compaction, made when first needed
        self._w = _work_buffers(k * cap)
        body_rows = []
        starts = [0]
        for r, s in enumerate(states):
            n = self.counts[r]
            for name in _FIELDS:
                if n:
                    self._d[name][r * cap:r * cap + n] = np.ascontiguousarray(
                        getattr(s, name)[:n])
            rows = np.flatnonzero(s.kind[:n] == BODY)
            body_rows.append(r * cap + rows)
            starts.append(starts[-1] + len(rows))
        index = np.concatenate(body_rows).astype(np.int64)
        self.body_count = len(index)
        self._body_index = cuda.to_device(index) if len(index) else \
            cuda.device_array(1, dtype=np.int64)
        self.body_start_host = np.asarray(starts, dtype=np.int64)
        self._body_start = cuda.to_device(self.body_start_host)
        self._n_of = cuda.to_device(np.asarray(self.counts, dtype=np.int64))
        self._n_after = cuda.device_array(k, dtype=np.int64)
        self._rows(_pressure_terms, max(self.counts), self.cap, self._n_of, self._d["rho"],
                   self._d["mass"], self.fluid_k, self._w["p_over_rho2"], self._w["volume"])
        self.version += 1

    def _grow(self, cap: int) -> None:
        """Room for ``cap`` particles per run (rare: a run's inflow outgrew its share): new
        buffers, every run's rows copied into its new share on the device."""
        old, old_cap, k = self._d, self.cap, self.runs
        self.cap = cap
        self._d = _field_buffers(k * cap)
        self._spare = None
        self._w = _work_buffers(k * cap)
        for r, n in enumerate(self.counts):
            if n:
                for name in _FIELDS:
                    self._d[name][r * cap:r * cap + n].copy_to_device(
                        old[name][r * old_cap:r * old_cap + n])
        if self.body_count:
            rows = self._body_index.copy_to_host()
            self._body_index = cuda.to_device((rows // old_cap) * cap + rows % old_cap)
        self._rows(_pressure_terms, max(self.counts), self.cap, self._n_of, self._d["rho"],
                   self._d["mass"], self.fluid_k, self._w["p_over_rho2"], self._w["volume"])
        self._changed()

    # -- launches ----------------------------------------------------------------------------

    def _launch(self, kernel, n, *args) -> None:
        """Launch over n items (the kernel strides over what the grid does not cover)."""
        self._run(kernel, self.launch.over(n), *args)

    def _rows(self, kernel, n, *args) -> None:
        """Launch over the particle rows of every run: a grid of (blocks, runs), n rows at most
        per run."""
        blocks, threads = self.launch.over(n)
        self._run(kernel, ((blocks, self.runs), (threads, 1)), *args)

    def _run(self, kernel, shape, *args) -> None:
        kernel[shape](*args)
        self.launches += 1

    def _lap(self, phase: str) -> None:
        if self.profile is not None:
            cuda.synchronize()
            now = time.perf_counter()
            self.profile[phase] = self.profile.get(phase, 0.0) + now - self._last_lap
            self._last_lap = now

    def _changed(self) -> None:
        self.version += 1

    def count_phase(self, phase: str) -> None:
        """One more ``phase`` done for all runs (:attr:`phases`), by a "steps" meeting."""
        self.phases[phase] = self.phases.get(phase, 0) + 1

    def _upload_counts(self) -> None:
        self._n_of.copy_to_device(np.asarray(self.counts, dtype=np.int64))

    # -- lockstep ----------------------------------------------------------------------------

    def meet(self, run: int, phase: str, request):
        """Wait for every active run to ask for ``phase``, do it for all of them at once (the
        last to arrive does the launches), and return this run's share of the result."""
        with self._meeting:
            self._check()
            generation = self._generation
            if self._phase is None:
                self._phase = phase
            elif phase != self._phase:
                self._fail(BatchError(
                    f"the runs of a batch fell out of step: run {run} asks for '{phase}' while "
                    f"others wait in '{self._phase}' (batch only runs of the same scene and "
                    f"time.stepping)"))
            self._requests[run] = request
            if self._active <= set(self._requests):
                self._execute()
            else:
                while self._generation == generation and self._error is None:
                    self._meeting.wait()
                self._check()
            return self._results.get(run)

    def leave(self, run: int) -> None:
        """A run ended: the batch goes on without it (its rows are no longer stepped)."""
        with self._meeting:
            if run not in self._active:
                return
            self._active.discard(run)
            self._requests.pop(run, None)
            if self._error is not None:
                return
            try:
                with self.device_lock:
                    self.counts[run] = 0
                    self._upload_counts()
                    self._changed()
                if self._active and self._requests and self._active <= set(self._requests):
                    self._execute()
            except BaseException as err:  # recorded: the waiting runs raise it
                self._error = self._error or err
                self._meeting.notify_all()
                log.exception("the batch failed as run %d left it", run)

    def _execute(self) -> None:
        """Do the pending phase for every run waiting (with the meeting's lock held)."""
        phase, requests = self._phase, self._requests
        try:
            with self.device_lock:
                self._results = getattr(self, f"_{phase}")(requests)
                self.phases[phase] = self.phases.get(phase, 0) + 1
        except BaseException as err:
            self._fail(err)
        finally:
            self._phase, self._requests = None, {}
            self._generation += 1
            self._meeting.notify_all()

    def _fail(self, err: BaseException) -> None:
        self._error = err
        self._meeting.notify_all()
        raise err

    def _check(self) -> None:
        if self._error is not None:
            raise BatchError(f"the batch stopped: {type(self._error).__name__}: "
                             f"{self._error}") from self._error

    # -- the phases (every run's request at once) --------------------------------------------

    def _forces(self, frames: dict) -> dict:
        """The board's placement, binning, boundary pressure, accelerations; with boards, each
        run's fluid force and torque (unscaled) about its centre of mass."""
        for r, frame in frames.items():
            self.frames_host[r] = frame
        paper = self.paper_of(frames)
        loads = self.device_forces(paper)
        if loads is None:
            return {}
        return {r: (paper, loads[r]) for r in frames}

    def device_forces(self, paper: bool) -> np.ndarray | None:
        """The forces phase of every run from the frames in :attr:`frames_host` (each run's
        board pose and motion, ``FRAME`` numbers): the board's placement, binning, boundary
        pressure, accelerations; with boards, every run's fluid force and torque (unscaled)
        about its centre of mass [runs, 6] (None without boards)."""
        self._last_lap = time.perf_counter()
        self._frames.copy_to_device(self.frames_host)
        d, w = self._d, self._w
        if self.body_count:
            self._launch(_place_body, self.body_count, self._body_index, self.body_count,
                         self.cap, d["local"], self._frames, d["pos"], d["vel"])
            self._lap("board")
        self._bin()
        self._lap("neighbours")
        n = self._slots
        self._launch(_boundary_pressure, n, w["order"], n, self.cap, self.ncell,
                     self._cell_start, self._fluid_count, self.grid, w["spos"], w["srho"],
                     w["sp"], w["svol"], w["skind"], w["smass"], self.fluid_k, self._frames,
                     d["rho"], w["p_over_rho2"], w["volume"])
        self._lap("boundary")
        self._launch(_momentum, n, w["order"], n, self.cap, self.ncell, self._cell_start,
                     self.grid, w["spos"], w["svel"], w["srho"], w["sp"], w["smass"], w["skind"],
                     self.fluid_k, paper, w["acc"], w["body_pressure"])
        self._lap("momentum")
        self._changed()
        if not self.body_count:
            return None
        values = w["body_pressure"] if paper else w["acc"]
        self._run(_body_resultant, (self.runs, self.launch.reduce_threads), self._body_index,
                  self._body_start, values, d["mass"], not paper, d["pos"], self._frames,
                  self._loads)
        loads = self._loads.copy_to_host()
        self._lap("board")
        return loads

    def paper_of(self, runs) -> bool:
        """Whether the runs ``runs`` (indices) couple their boards as the paper's Eq. 20 does
        (one choice for all of them, else BatchError)."""
        choices = {self.views[r].paper_coupling for r in runs}
        if len(choices) > 1:
            raise BatchError("the runs of a batch differ in board.coupling; batch only runs "
                             "that share it")
        return bool(choices.pop()) if choices else False

    def _bin(self) -> None:
        w, d = self._w, self._d
        cells = self.runs * self.ncell
        self._launch(_clear_cells, cells, cells, self._cell_count, self._fluid_count)
        self._rows(_count_cells, max(self.counts), d["pos"], d["kind"], self.cap, self._n_of,
                   self.grid, self.ncell, w["cell_of"], w["rank"], self._cell_count,
                   self._fluid_count)
        self._scan(self._cell_count, cells, self._cell_start)
        self._rows(_scatter, max(self.counts), w["cell_of"], w["rank"], self._cell_start,
                   self.cap, self._n_of, w["order"])
        self._launch(_sort_cells, cells, self._cell_start, cells, d["kind"], w["order"])
        # the slots binned now: the advance phase walks the same ones even if a run left the
        # batch in between (its rows are then dead, and stepping them harms no other run)
        self._slots = n = sum(self.counts)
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

    def _advance(self, dts: dict) -> dict:
        """Kick, continuity with the kicked velocities, drift, each run with its time step;
        each run's statistics."""
        for r, dt in dts.items():
            self.dts_host[r] = dt
        raw = self.device_advance()
        return {r: stats_of(raw[r]) for r in dts}

    def device_advance(self) -> np.ndarray:
        """The advance phase of every run, each with its time step in :attr:`dts_host`: kick,
        continuity with the kicked velocities, drift. Every run's raw statistics [runs,
        N_STATS] (``fluid.STAT_*``: squared speed and acceleration; :func:`stats_of`)."""
        self._last_lap = time.perf_counter()
        self._dts.copy_to_device(self.dts_host)
        d, w = self._d, self._w
        n = self._slots
        self._launch(_kick, max(n, self.runs), w["order"], n, self.cap, d["vel"], w["acc"],
                     w["skind"], w["svel"], self._dts, self.runs, self._stats)
        self._launch(_continuity, n, w["order"], n, self.cap, self.ncell, self._cell_start,
                     self.grid, w["spos"], w["svel"], w["srho"], w["svol"], w["skind"],
                     self.fluid_k, w["drho"])
        self._lap("continuity")
        self._rows(_update, max(self.counts), self.cap, self._n_of, d["pos"], d["vel"], w["acc"],
                   d["rho"], w["drho"], d["mass"], d["kind"], w["p_over_rho2"], w["volume"],
                   self._dts, self.fluid_k, self.domain, self._stats)
        raw = self._stats.copy_to_host()
        self._lap("update")
        self._changed()
        return raw

    def _boundary(self, regions: dict) -> dict:
        """The free-boundary rules of every run and one compaction for all; each run's
        (converted, removed)."""
        for r, region in regions.items():
            self.regions_host[r] = region
        counts = self.device_boundary()
        return {r: (int(counts[r, 0]), int(counts[r, 1])) for r in regions}

    def device_boundary(self) -> np.ndarray:
        """The boundary phase of every run, each with its region in :attr:`regions_host`
        (lower, upper, h, the inflow buffer's upstream end): the free-boundary rules and one
        compaction for all. Every run's (converted, removed) [runs, 2]."""
        self._regions.copy_to_device(self.regions_host)
        self._counts.copy_to_device(self._no_counts)
        d, w = self._d, self._w
        self._rows(_free_boundary, self.cap, self.cap, self._n_of, d["pos"], d["kind"], d["rho"],
                   d["mass"], self._regions, self.fluid_k, w["keep"], self._counts,
                   w["p_over_rho2"], w["volume"])
        counts = self._counts.copy_to_host()
        self._changed()
        if counts[:, 1].any():
            self._compact()
        return counts

    def _steps(self, requests: dict) -> dict:
        """Several steps of every run in one meeting: each request is (driver, ...) and the
        driver (the simulation's, :mod:`surfview.simulation.batch_steps`) takes the steps
        with the device phases above; each run's share of its result."""
        driver = next(iter(requests.values()))[0]
        return driver.execute(self, requests)

    # -- what one run does at once -----------------------------------------------------------

    def _compact(self) -> None:
        """Drop the particles whose keep flag is 0 (every row of every run flagged), each run
        keeping its share of the rows and its particles' order."""
        w = self._w
        rows = self.runs * self.cap
        self._scan(w["keep"], rows, w["index"])
        if self._spare is None:
            self._spare = _field_buffers(rows)
        self._rows(_compact, max(self.counts), self.cap, self._n_of, w["keep"], w["index"],
                   self._n_after, *(self._d[name] for name in _FIELDS),
                   *(self._spare[name] for name in _FIELDS))
        self._d, self._spare = self._spare, self._d
        if self.body_count:
            self._launch(_remap, self.body_count, self._body_index, self.body_count, self.cap,
                         w["index"])
        self._n_of, self._n_after = self._n_after, self._n_of
        self.counts = [int(v) for v in self._n_of.copy_to_host()]
        self._rows(_pressure_terms, max(self.counts), self.cap, self._n_of, self._d["rho"],
                   self._d["mass"], self.fluid_k, w["p_over_rho2"], w["volume"])
        self._changed()

    def remove_fluid(self, run: int, band, domain) -> int:
        """Remove run ``run``'s fluid outside the density band = (lo, hi) or, when
        domain[6] > 0, outside domain[0:3]..domain[3:6] (:func:`_flag_fluid`); how many."""
        with self.device_lock:
            self._counts.copy_to_device(self._no_counts)
            d = self._d
            self._rows(_flag_fluid, self.cap, self.cap, self._n_of, d["pos"], d["rho"],
                       d["kind"], run, band, domain, self._w["keep"], self._counts)
            removed = int(self._counts.copy_to_host()[run, 1])
            if removed:
                self._compact()
            return removed

    def append(self, run: int, fields: dict) -> None:
        """Add particles (an inflow layer) after run ``run``'s live ones."""
        with self.device_lock:
            k = len(fields["pos"])
            n = self.counts[run]
            if n + k > self.cap:
                self._grow(max(n + k, int(ParticleState.GROWTH * self.cap) + 64))
            first = run * self.cap + n
            for name in _FIELDS:
                host = np.ascontiguousarray(np.asarray(fields[name]).astype(
                    self._d[name].dtype))
                self._d[name][first:first + k] = host
            self.counts[run] = n + k
            self._upload_counts()
            self._launch(_pressure_terms_of, k, first, k, self._d["rho"], self._d["mass"],
                         self.fluid_k, self._w["p_over_rho2"], self._w["volume"])
            self._changed()

    def copy_to_host(self, run: int, state: ParticleState, seen: int) -> int:
        """Run ``run``'s particles into its host ``state`` unless ``seen`` is the present
        version; the version the copy reflects."""
        with self.device_lock:
            if seen == self.version:
                return seen
            n = self.counts[run]
            first = run * self.cap
            state.resize(n)
            for name in _FIELDS:
                if n:
                    getattr(state, name)[:] = self._d[name][first:first + n].copy_to_host()
            return self.version

    def fields_of(self, run: int, names: tuple[str, ...]) -> list[np.ndarray]:
        """Particle fields of run ``run`` by name, copied to the host (a few, where the whole
        host copy is not needed)."""
        with self.device_lock:
            first = run * self.cap
            n = self.counts[run]
            return [self._d[name][first:first + n].copy_to_host() for name in names]

    def rows_of(self, run: int, name: str) -> np.ndarray:
        """A work array's rows of run ``run`` (``acc``), on the host."""
        with self.device_lock:
            first = run * self.cap
            return self._w[name][first:first + self.counts[run]].copy_to_host()

    def body_rows(self, run: int) -> np.ndarray:
        """Run ``run``'s board particles' rows in its own share (its host copy's indices)."""
        with self.device_lock:
            lo, hi = self.body_start_host[run], self.body_start_host[run + 1]
            if hi == lo:
                return np.zeros(0, dtype=np.int64)
            return self._body_index[lo:hi].copy_to_host() - run * self.cap

    def resultant_now(self, run: int, paper: bool, center) -> np.ndarray:
        """Run ``run``'s unscaled board loads about ``center`` at the present state, out of
        step."""
        with self.device_lock:
            self.frames_host[run, 12:15] = center
            self._frames.copy_to_device(self.frames_host)
            values = self._w["body_pressure"] if paper else self._w["acc"]
            self._run(_body_resultant, (self.runs, self.launch.reduce_threads),
                      self._body_index, self._body_start, values, self._d["mass"], not paper,
                      self._d["pos"], self._frames, self._loads)
            return self._loads.copy_to_host()[run]


# -- one run ---------------------------------------------------------------------------------


class CudaFluidStepper:
    """:class:`surfview.physics.stepper.FluidStepper`'s interface on the device (see the module
    docstring): one run of a :class:`CudaBatch`, of its own (``batch=None``) or shared with
    other runs of the scene. ``state`` is the host's copy, brought up to date when read."""

    def __init__(self, state: ParticleState, params, lower, upper,
                 batch: CudaBatch | None = None):
        self._host = state
        self.params = params
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.fluid_k = fluid_constants(params)
        self.paper_coupling = False
        self.body_motion = np.zeros(12)
        self.steps = 0
        self._frame = np.zeros(FRAME)  # the board's pose, then its motion (frames[r])
        self._loads = None  # (paper, unscaled loads) of the last forces phase
        self._seen = -1  # the batch's version the host copy reflects
        self._left = False  # the run ended and left the batch: its host copy is final
        self.batch = CudaBatch() if batch is None else batch
        self.run = self.batch.register(self)
        body = state.kind[:state.n] == BODY
        self._body_local = np.ascontiguousarray(state.local[:state.n][body])
        if batch is None:
            self.batch.seal()

    # -- what the run loop and the observers read ---------------------------------------------

    @property
    def n(self) -> int:
        if self.batch.sealed and not self._left:
            return self.batch.counts[self.run]
        return self._host.n

    @property
    def launches(self) -> int:
        """Kernel launches of the batch since construction (one set serves all its runs)."""
        return self.batch.launches

    @property
    def profile(self) -> dict | None:
        return self.batch.profile

    @profile.setter
    def profile(self, value: dict | None) -> None:
        self.batch.profile = value

    @property
    def state(self) -> ParticleState:
        """The host's ParticleState, copied from the device if a step changed it since."""
        batch = self.batch
        if batch.sealed and not self._left and self._seen != batch.version:
            self._seen = batch.copy_to_host(self.run, self._host, self._seen)
        return self._host

    def fluid_summary(self) -> tuple[float, float, float, float, int]:
        """The fluid's kinetic energy, largest squared speed, density range and count
        (:func:`surfview.physics.particles.fluid_summary`), from the four fields it reads
        rather than a whole host copy."""
        batch = self.batch
        if batch.sealed and not self._left and self._seen != batch.version:
            vel, rho, mass, kind = batch.fields_of(self.run, ("vel", "rho", "mass", "kind"))
        else:
            s = self._host
            vel, rho, mass, kind = s.vel, s.rho, s.mass, s.kind
        return fluid_summary(vel, rho, mass, kind)

    def pressure(self) -> np.ndarray:
        p = self.params
        return p.tait_b * ((self.state.rho / p.rho0) ** p.gamma - 1.0)

    @property
    def body_index(self) -> np.ndarray:
        """Board particles' indices in the host's copy (board particles are never removed, and
        removal keeps the order, so their indices only shift)."""
        self._still_in_batch()
        return self.batch.body_rows(self.run)

    @property
    def acc(self) -> np.ndarray:
        """The last step's accelerations, copied to the host (for tests and studies)."""
        self._still_in_batch()
        return self.batch.rows_of(self.run, "acc")

    def _still_in_batch(self) -> None:
        if self._left:
            raise BatchError("this run has left its batch: its rows on the device are gone "
                             "(its particles are in .state)")

    def particles_changed(self) -> None:
        """Nothing to refit: the device's work arrays have the buffers' capacity."""

    # -- the step ----------------------------------------------------------------------------

    def compute_forces(self) -> None:
        """The board's placement, binning, boundary pressure and accelerations at the current
        state (with the batch's other runs)."""
        self._frame[MOTION_AT:] = self.body_motion
        self._loads = self.batch.meet(self.run, "forces", self._frame.copy())

    def advance(self, dt: float):
        """Kick, continuity with the kicked velocities, drift; the step's statistics."""
        stats = self.batch.meet(self.run, "advance", float(dt))
        self.steps += 1
        return stats

    def step(self, dt: float):
        self.compute_forces()
        return self.advance(dt)

    def leave(self) -> None:
        """This run has ended: the batch goes on without it."""
        if self._left:
            return
        if self.batch.sealed:
            try:
                self.state  # noqa: B018 - the final copy, before the batch frees the rows
            finally:
                self._left = True
                self.batch.leave(self.run)
        else:
            self.batch.withdraw(self)

    # -- the board ---------------------------------------------------------------------------

    def place_body(self, body) -> None:
        """Board particles where the body's pose says, with its rigid-body velocity (on the
        device at the next forces phase)."""
        f = self._frame
        f[0:9] = np.asarray(body.rotation).ravel()
        f[9:12] = body.position
        f[12:15] = body.center_of_mass
        f[15:18] = body.com_velocity
        f[18:21] = body.omega

    @property
    def body_local(self) -> np.ndarray:
        """The board particles' body-frame offsets, in the order of their rows."""
        return self._body_local

    def took_forces(self, loads) -> None:
        """A "steps" meeting did this run's forces phases: its last (paper, unscaled loads)
        and the frame they were computed with, as :meth:`compute_forces` would leave them."""
        self._loads = loads
        self._frame[:] = self.batch.frames_host[self.run]

    def body_resultant(self, paper: bool, scale: float, center) -> np.ndarray:
        """Force and torque about ``center`` on the board: sum of scale m_k a_k (the reaction),
        or with ``paper`` of scale times Eq. 20's pressure sum. Computed in the forces phase
        about the centre of mass it placed the board with; about another point (or with the
        other coupling) at once, for this run alone."""
        if not len(self._body_local):
            return np.zeros(6)
        self._still_in_batch()
        if (self._loads is not None and self._loads[0] == paper
                and np.array_equal(np.asarray(center, dtype=np.float64), self._frame[12:15])):
            return scale * self._loads[1]
        return scale * self.batch.resultant_now(self.run, paper, center)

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

    def remove_fluid_outside_band(self, lo: float, hi: float) -> int:
        """Remove the fluid particles whose density is outside [lo, hi]; how many."""
        return self.batch.remove_fluid(self.run, (float(lo), float(hi)),
                                       (*self.batch.domain[:6], 0.0))

    def remove_fluid_outside_domain(self, lower, upper) -> int:
        """Remove the fluid particles outside lower..upper; how many."""
        return self.batch.remove_fluid(
            self.run, (-math.inf, math.inf),
            (*(float(v) for v in lower), *(float(v) for v in upper), 1.0))

    def update_open_boundary(self, boundary, dt: float) -> bool:
        """OpenBoundary.update on the device: the free-boundary rules, the removal of the
        ghosts beyond h (with the batch's other runs), and a new inflow layer from the host
        when one is due."""
        region = (*(float(v) for v in boundary.lower), *(float(v) for v in boundary.upper),
                  float(boundary.h), float(boundary.buffer_z_min()))
        converted, removed = self.batch.meet(self.run, "boundary", region)
        boundary.removed += removed
        fed = boundary.feed(_DeviceAppender(self), dt)
        return fed or removed > 0 or converted > 0

    def lay_due_layers(self, boundary) -> bool:
        """The inflow layers due (OpenBoundary.lay_due_layers), laid on the device."""
        return boundary.lay_due_layers(_DeviceAppender(self))

    def append(self, pos, vel, rho, mass, kind) -> None:
        """Add particles (an inflow layer) after the live ones, with fresh ids."""
        k = len(pos)
        self.batch.append(self.run, dict(pos=pos, vel=vel, rho=rho, mass=mass, kind=kind,
                                         ids=self._host.new_ids(k), local=np.zeros((k, 3))))


class _DeviceAppender:
    """What OpenBoundary.feed appends to: the device's particles."""

    def __init__(self, stepper: CudaFluidStepper):
        self.stepper = stepper

    def append(self, **fields) -> None:
        self.stepper.append(**fields)

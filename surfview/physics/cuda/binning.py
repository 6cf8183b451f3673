"""The sorted cell list, rebuilt every step on the device: count, scan, scatter, sort within
each cell, copy the fields into slot order (see :mod:`surfview.physics.cuda`); and the rows of
cells a particle's gather walks."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba import cuda

from ..particles import FLUID
from .launch import FLUID_LAST, SCAN_WIDTH

# -- binning ---------------------------------------------------------------------------------

# Every kernel serves a batch of K runs of one scene (K = 1 for a single run). Run r owns the
# particle rows r cap .. r cap + n_of[r] and the cells r ncell .. (r + 1) ncell, so a neighbour
# walk never leaves its run. Kernels over particle rows are launched on a grid of (blocks, K):
# blockIdx.y is the run, the x dimension strides over its rows. Kernels over slots (the cell
# list's order, all runs' live particles packed) find a slot's run from its row.

# Index arithmetic is plain @njit too: a device function on a GPU, compiled CPU code under the
# simulator, where every line of a kernel itself runs as Python.


@nb.njit(inline="always", cache=True)
def cell_coordinate(x, origin, inv, cells):
    return min(max(int(math.floor((x - origin) * inv)), 0), cells - 1)


@cuda.jit
def clear_cells(n, cell_count, fluid_count):
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        cell_count[i] = 0
        fluid_count[i] = 0


@cuda.jit
def count_cells(pos, kind, cap, n_of, grid, ncell, cell_of, rank, cell_count, fluid_count):
    """Cell of every particle (clamped into its run's grid, x fastest), its rank among the
    particles counted into that cell so far, and each cell's fluid particles (walls and the
    board skip the cells without: most walls are dry). ``grid`` = (origin xyz, 1/cell size,
    nx, ny, nz)."""
    ox, oy, oz, inv = grid[0], grid[1], grid[2], grid[3]
    nx, ny, nz = int(grid[4]), int(grid[5]), int(grid[6])
    first, r = cuda.grid(2)
    for j in range(first, n_of[r], cuda.gridsize(2)[0]):
        i = r * cap + j
        ix = cell_coordinate(pos[i, 0], ox, inv, nx)
        iy = cell_coordinate(pos[i, 1], oy, inv, ny)
        iz = cell_coordinate(pos[i, 2], oz, inv, nz)
        c = r * ncell + (iz * ny + iy) * nx + ix
        cell_of[i] = c
        rank[i] = cuda.atomic.add(cell_count, c, 1)
        if kind[i] == FLUID:
            cuda.atomic.add(fluid_count, c, 1)


@cuda.jit
def scan_totals(values, n, chunk, width, totals):
    """Sum of each of the ``width`` chunks of ``chunk`` values."""
    for q in range(cuda.grid(1), width, cuda.gridsize(1)):
        total = 0
        for i in range(q * chunk, min(n, (q + 1) * chunk)):
            total += values[i]
        totals[q] = total


@cuda.jit
def scan_offsets(totals, width):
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
def scan_chunks(values, n, chunk, width, offsets, out):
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
def scatter(cell_of, rank, start, cap, n_of, order):
    first, r = cuda.grid(2)
    for j in range(first, n_of[r], cuda.gridsize(2)[0]):
        i = r * cap + j
        order[start[cell_of[i]] + rank[i]] = i


@cuda.jit
def sort_cells(start, ncell, kind, order):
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
def to_slots(order, n, pos, vel, rho, p_over_rho2, volume, mass, kind, spos, svel, srho, sp,
              svol, smass, skind):
    """Copy the fields the pair loops read into slot order."""
    for s in range(cuda.grid(1), n, cuda.gridsize(1)):
        i = order[s]
        srho[s] = rho[i]
        sp[s] = p_over_rho2[i]
        svol[s] = volume[i]
        smass[s] = mass[i]
        skind[s] = kind[i]
        for d in range(3):
            spos[s, d] = pos[i, d]
            svel[s, d] = vel[i, d]


@nb.njit(inline="always", cache=True)
def row_cells(grid, x, y, z, drow, first_cell):
    """First and last cell of the row (ix-1..ix+1, iy + dy, iz + dz) around (x, y, z) in the
    run whose cells start at ``first_cell``, ``drow`` in 0..8 numbering (dy, dz); (0, -1) when
    the row is outside the grid."""
    inv = grid[3]
    nx, ny, nz = int(grid[4]), int(grid[5]), int(grid[6])
    ix = cell_coordinate(x, grid[0], inv, nx)
    jy = cell_coordinate(y, grid[1], inv, ny) + drow % 3 - 1
    jz = cell_coordinate(z, grid[2], inv, nz) + drow // 3 - 1
    if jy < 0 or jy >= ny or jz < 0 or jz >= nz:
        return 0, -1
    first = first_cell + (jz * ny + jy) * nx
    return first + max(ix - 1, 0), first + min(ix + 1, nx - 1)


@cuda.jit(device=True, inline=True)
def row_slots(start, grid, x, y, z, drow, first_cell):
    """First and past-the-last slot of that row of cells (one contiguous run of slots)."""
    c0, c1 = row_cells(grid, x, y, z, drow, first_cell)
    if c1 < c0:
        return 0, 0
    return start[c0], start[c1 + 1]

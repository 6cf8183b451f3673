"""Neighbour search: a uniform cell grid and a per-particle list of the pairs closer than 2h.

The cell side is the support 2h divided by ``cells_per_support`` = k (default 2, side h: 125
candidate cells of total volume 125 h^3 instead of 27 cells of 216 h^3 for side 2h, so fewer
distance tests per particle; measured about 25 % faster on a 50k block). Every step the
particles are counting-sorted into cells (x fastest), so that the cells of a row
``(ix-k .. ix+k, iy, iz)`` are one contiguous run of the sorted array; a particle's candidates
are (2k+1)^2 such runs, read from a sorted copy of the positions. Pairs closer than 2h go into a
fixed-capacity list ``neighbours[i, :count[i]]``. When a particle has more neighbours than the
capacity the list is not truncated silently: :class:`NeighbourGrid` grows the capacity and builds
again.

Particles outside the grid are clamped to its edge cells. Clamping is monotone, so two particles
within 2h are never more than k cells apart and no pair is lost; the watchdog stops a run whose
particles leave the domain long before that matters for speed.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

FLUID = 0
WALL = 1


@nb.njit(cache=True, nogil=True)
def _bin_particles(pos, kind, origin, cell_size, dims, cell_of, cell_start, fluid_in_cell, order,
                   sorted_pos, sorted_kind):
    """Counting sort of particles into cells; fills ``order`` (sorted slot -> particle)."""
    n = pos.shape[0]
    nx, ny, nz = dims[0], dims[1], dims[2]
    cell_start[:] = 0
    fluid_in_cell[:] = 0
    for i in range(n):
        ix = min(max(int(math.floor((pos[i, 0] - origin[0]) / cell_size)), 0), nx - 1)
        iy = min(max(int(math.floor((pos[i, 1] - origin[1]) / cell_size)), 0), ny - 1)
        iz = min(max(int(math.floor((pos[i, 2] - origin[2]) / cell_size)), 0), nz - 1)
        c = (iz * ny + iy) * nx + ix
        cell_of[i] = c
        cell_start[c + 1] += 1
        if kind[i] == FLUID:
            fluid_in_cell[c] += 1
    for c in range(nx * ny * nz):
        cell_start[c + 1] += cell_start[c]
    fill = cell_start[:-1].copy()
    for i in range(n):
        c = cell_of[i]
        s = fill[c]
        fill[c] = s + 1
        order[s] = i
        sorted_pos[s, 0] = pos[i, 0]
        sorted_pos[s, 1] = pos[i, 1]
        sorted_pos[s, 2] = pos[i, 2]
        sorted_kind[s] = kind[i]


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def _list_neighbours(kind, cell_of, cell_start, fluid_in_cell, order, sorted_pos, sorted_kind,
                     dims, reach, radius, neighbours, count):
    """Fill ``neighbours[i]`` with every particle within ``radius`` of particle i (self excluded).

    Fluid particles list every neighbour; wall particles list only fluid ones (wall-wall pairs
    never interact). Returns the largest neighbour count seen, which may exceed the capacity.
    """
    n = order.shape[0]
    capacity = neighbours.shape[1]
    nx, ny, nz = dims[0], dims[1], dims[2]
    r2max = radius * radius
    most = np.zeros(n, dtype=np.int32)
    for s in nb.prange(n):
        i = order[s]
        c = cell_of[i]
        ix = c % nx
        iy = (c // nx) % ny
        iz = c // (nx * ny)
        x0 = sorted_pos[s, 0]
        y0 = sorted_pos[s, 1]
        z0 = sorted_pos[s, 2]
        wall = kind[i] != FLUID
        x_lo = max(ix - reach, 0)
        x_hi = min(ix + reach, nx - 1)
        k = 0
        for jz in range(max(iz - reach, 0), min(iz + reach + 1, nz)):
            for jy in range(max(iy - reach, 0), min(iy + reach + 1, ny)):
                row = (jz * ny + jy) * nx
                if wall:
                    has_fluid = 0
                    for jx in range(x_lo, x_hi + 1):
                        has_fluid += fluid_in_cell[row + jx]
                    if has_fluid == 0:
                        continue
                for t in range(cell_start[row + x_lo], cell_start[row + x_hi + 1]):
                    dx = sorted_pos[t, 0] - x0
                    dy = sorted_pos[t, 1] - y0
                    dz = sorted_pos[t, 2] - z0
                    if dx * dx + dy * dy + dz * dz < r2max and t != s:
                        if wall and sorted_kind[t] != FLUID:
                            continue
                        if k < capacity:
                            neighbours[i, k] = order[t]
                        k += 1
        count[i] = min(k, capacity)
        most[s] = k
    return most.max() if n > 0 else 0


class NeighbourGrid:
    """Cell grid over a box and the neighbour list it produces.

    Arrays: ``neighbours`` [n, capacity] int32 (particle indices), ``count`` [n] int32,
    ``order`` [n] (cell-sorted slot -> particle index, used to reorder particles in memory).
    """

    def __init__(self, lower, upper, h: float, n: int, capacity: int = 48,
                 cells_per_support: int = 2):
        self.reach = cells_per_support
        self.cell_size = 2.0 * h / cells_per_support
        self.radius = 2.0 * h
        margin = self.cell_size
        self.origin = np.asarray(lower, dtype=np.float64) - margin
        extent = np.asarray(upper, dtype=np.float64) + margin - self.origin
        self.dims = np.maximum(np.ceil(extent / self.cell_size).astype(np.int64), 1)
        ncell = int(np.prod(self.dims))
        self.cell_start = np.zeros(ncell + 1, dtype=np.int64)
        self.fluid_in_cell = np.zeros(ncell, dtype=np.int32)
        self.capacity = capacity
        self.resize(n)

    def resize(self, n: int) -> None:
        """Make room for ``n`` particles (the particle count may change between steps)."""
        self.cell_of = np.zeros(n, dtype=np.int64)
        self.order = np.zeros(n, dtype=np.int64)
        self.sorted_pos = np.zeros((n, 3), dtype=np.float64)
        self.sorted_kind = np.zeros(n, dtype=np.int8)
        self.count = np.zeros(n, dtype=np.int32)
        self.neighbours = np.zeros((n, self.capacity), dtype=np.int32)

    def build(self, pos: np.ndarray, kind: np.ndarray) -> None:
        """Bin the particles and list every pair closer than 2h; grows the capacity if needed."""
        if pos.shape[0] != self.order.shape[0]:
            self.resize(pos.shape[0])
        _bin_particles(pos, kind, self.origin, self.cell_size, self.dims, self.cell_of,
                       self.cell_start, self.fluid_in_cell, self.order, self.sorted_pos,
                       self.sorted_kind)
        while True:
            most = _list_neighbours(kind, self.cell_of, self.cell_start, self.fluid_in_cell,
                                    self.order, self.sorted_pos, self.sorted_kind, self.dims,
                                    self.reach, self.radius, self.neighbours, self.count)
            if most <= self.capacity:
                return
            # A compressed region has more neighbours than the list holds: grow and redo.
            self.capacity = int(most * 1.25) + 1
            self.neighbours = np.zeros((pos.shape[0], self.capacity), dtype=np.int32)


def brute_force_neighbours(pos: np.ndarray, radius: float) -> list[set[int]]:
    """O(N^2) reference: for each particle the set of others closer than ``radius``."""
    d2 = ((pos[:, None, :] - pos[None, :, :]) ** 2).sum(axis=2)
    close = d2 < radius * radius
    np.fill_diagonal(close, False)
    return [set(np.flatnonzero(row).tolist()) for row in close]

"""Neighbour search: a uniform cell grid and a list of every interacting pair, each pair once.

Cells have side 2h/k (``cells_per_support`` k = 2 by default: side h, so a particle's candidates
fill 125 h^3 instead of the 216 h^3 of cells of side 2h). Every step the particles are
counting-sorted into cells, x fastest; a particle's place in that order is its *slot*. The
cells of a row ``(ix-k .. ix+k, iy, iz)`` are then one contiguous run of slots, read from a
sorted copy of the positions.

Only the forward half of the stencil is searched: for the particle in slot s, the rest of its
own row after s and the rows (jy, jz) that come after its own. Every pair within 2h is thus
found exactly once, by its lower slot, and stored as ``pairs[s, :count[s]]`` (particle indices).
The force loops then evaluate each pair once and apply it to both particles, which halves both
the search and the arithmetic and conserves momentum pair by pair.

Writing to the partner from a parallel loop is made race-free by colouring: slots are cut into
chunks at least as long as the largest slot distance of a pair (``max_offset``), so a pair
found in chunk c touches only chunks c and c+1; even chunks run in parallel, then odd ones.

Pairs of two non-fluid particles (walls, board, ghosts) are never listed. A pair count above the
list capacity is not truncated silently: the capacity grows and the search runs again.
Particles outside the grid are clamped into its edge cells; clamping is monotone, so two
particles within 2h are never more than k cells apart and no pair is lost (the watchdog stops a
run whose particles leave the domain).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

# Particle kinds. Only pairs with at least one fluid particle are listed: walls, the board and
# ghosts do not interact with each other.
FLUID = 0  # moves by the SPH equations
WALL = 1  # fixed dynamic boundary particle
BODY = 2  # boundary particle of a rigid body, moved by the body
GHOST = 3  # outside the open boundary: fixed density and velocity, drifts, still a neighbour


@nb.njit(cache=True, nogil=True, parallel=True)
def _cell_indices(pos, origin, cell_size, dims, cell_of):
    """Cell of every particle, clamped into the grid (x fastest, z slowest)."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    inv = 1.0 / cell_size
    for i in nb.prange(pos.shape[0]):
        ix = min(max(int(math.floor((pos[i, 0] - origin[0]) * inv)), 0), nx - 1)
        iy = min(max(int(math.floor((pos[i, 1] - origin[1]) * inv)), 0), ny - 1)
        iz = min(max(int(math.floor((pos[i, 2] - origin[2]) * inv)), 0), nz - 1)
        cell_of[i] = (iz * ny + iy) * nx + ix


@nb.njit(cache=True, nogil=True)
def _bin_particles(pos, kind, origin, cell_size, dims, cell_of, cell_start, fluid_in_cell, order,
                   sorted_pos, sorted_kind):
    """Counting sort of particles into cells; fills ``order`` (slot -> particle)."""
    n = pos.shape[0]
    nx, ny, nz = dims[0], dims[1], dims[2]
    cell_start[:] = 0
    fluid_in_cell[:] = 0
    _cell_indices(pos, origin, cell_size, dims, cell_of)
    for i in range(n):
        c = cell_of[i]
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
def _list_pairs(cell_of, cell_start, fluid_in_cell, order, sorted_pos, sorted_kind, dims, reach,
                radius, pairs, count):
    """Fill ``pairs[s]`` with the partners of slot s found in the forward half-stencil.

    Returns (largest count seen, which may exceed the capacity; largest slot distance t - s of a
    listed pair).
    """
    n = order.shape[0]
    capacity = pairs.shape[1]
    nx, ny, nz = dims[0], dims[1], dims[2]
    r2max = radius * radius
    most = np.zeros(n, dtype=np.int64)
    offset = np.zeros(n, dtype=np.int64)
    for s in nb.prange(n):
        c = cell_of[order[s]]
        ix = c % nx
        iy = (c // nx) % ny
        iz = c // (nx * ny)
        x0 = sorted_pos[s, 0]
        y0 = sorted_pos[s, 1]
        z0 = sorted_pos[s, 2]
        wall = sorted_kind[s] != FLUID  # pairs only with fluid
        x_lo = max(ix - reach, 0)
        x_hi = min(ix + reach, nx - 1)
        k = 0
        far = 0
        for jz in range(iz, min(iz + reach + 1, nz)):
            jy_first = iy if jz == iz else max(iy - reach, 0)
            for jy in range(jy_first, min(iy + reach + 1, ny)):
                row = (jz * ny + jy) * nx
                if wall:
                    has_fluid = 0
                    for jx in range(x_lo, x_hi + 1):
                        has_fluid += fluid_in_cell[row + jx]
                    if has_fluid == 0:
                        continue
                first = s + 1 if (jz == iz and jy == iy) else cell_start[row + x_lo]
                for t in range(first, cell_start[row + x_hi + 1]):
                    dx = sorted_pos[t, 0] - x0
                    dy = sorted_pos[t, 1] - y0
                    dz = sorted_pos[t, 2] - z0
                    if dx * dx + dy * dy + dz * dz < r2max:
                        if wall and sorted_kind[t] != FLUID:
                            continue
                        if k < capacity:
                            pairs[s, k] = order[t]
                        k += 1
                        far = max(far, t - s)
        count[s] = min(k, capacity)
        most[s] = k
        offset[s] = far
    if n == 0:
        return 0, 0
    return most.max(), offset.max()


@nb.njit(cache=True, nogil=True)
def _dilate_axis(src, dst, dims, axis, reach):
    """dst[c] = number of marked cells within ``reach`` cells of c along ``axis``."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    if axis == 0:
        length, stride, lines_a, lines_b, step_a, step_b = nx, 1, ny, nz, nx, nx * ny
    elif axis == 1:
        length, stride, lines_a, lines_b, step_a, step_b = ny, nx, nx, nz, 1, nx * ny
    else:
        length, stride, lines_a, lines_b, step_a, step_b = nz, nx * ny, nx, ny, 1, nx
    for b in range(lines_b):
        for a in range(lines_a):
            base = a * step_a + b * step_b
            window = 0
            for k in range(min(reach, length)):
                window += src[base + k * stride] > 0
            for k in range(length):
                ahead = k + reach
                if ahead < length:
                    window += src[base + ahead * stride] > 0
                behind = k - reach - 1
                if behind >= 0:
                    window -= src[base + behind * stride] > 0
                dst[base + k * stride] = window


@nb.njit(cache=True, nogil=True)
def mark_needed(cell_of, kind, dims, reach, marks, work, needed):
    """needed[i]: particle i takes part in the step -- it is not a wall, or it is a wall whose
    cell lies within ``reach`` cells (in every axis) of a cell holding a fluid, ghost or board
    particle. Returns how many are needed."""
    marks[:] = 0
    for i in range(cell_of.shape[0]):
        if kind[i] != WALL:
            marks[cell_of[i]] = 1
    _dilate_axis(marks, work, dims, 0, reach)
    _dilate_axis(work, marks, dims, 1, reach)
    _dilate_axis(marks, work, dims, 2, reach)
    count = 0
    for i in range(cell_of.shape[0]):
        needed[i] = kind[i] != WALL or work[cell_of[i]] > 0
        count += needed[i]
    return count


class NeighbourGrid:
    """Cell grid over a box and the pair list it produces.

    Arrays: ``order`` [n] (slot -> particle index), ``pairs`` [n, capacity] int32 (particle
    indices of the partners of each slot), ``count`` [n] int32 per slot; ``chunk_len`` is the
    slot chunk length that makes the coloured force loops race-free.
    """

    def __init__(self, lower, upper, h: float, n: int, capacity: int = 24,
                 cells_per_support: int = 2):
        self.reach = cells_per_support
        self.cell_size = 2.0 * h / cells_per_support
        self.radius = 2.0 * h
        margin = 2.0 * h
        self.origin = np.asarray(lower, dtype=np.float64) - margin
        extent = np.asarray(upper, dtype=np.float64) + margin - self.origin
        self.dims = np.maximum(np.ceil(extent / self.cell_size).astype(np.int64), 1)
        ncell = int(np.prod(self.dims))
        self.cell_start = np.zeros(ncell + 1, dtype=np.int64)
        self.fluid_in_cell = np.zeros(ncell, dtype=np.int32)
        self.capacity = capacity
        self.chunk_len = max(n, 1)
        self._pairs_buffer = np.zeros((0, capacity), dtype=np.int32)
        self.resize(n)

    def resize(self, n: int) -> None:
        """Fit the arrays to ``n`` particles (the count may change between steps): views of
        buffers that grow geometrically, so a count that goes up and down reallocates
        nothing."""
        room = getattr(self, "_room", -1)
        if n > room or self._pairs_buffer.shape[1] != self.capacity:
            room = max(n, int(1.5 * room) + 64) if n > room else room
            self._room = room
            self._buffers = dict(cell_of=np.zeros(room, dtype=np.int64),
                                 order=np.zeros(room, dtype=np.int64),
                                 sorted_pos=np.zeros((room, 3), dtype=np.float64),
                                 sorted_kind=np.zeros(room, dtype=np.int8),
                                 count=np.zeros(room, dtype=np.int32))
            self._pairs_buffer = np.zeros((room, self.capacity), dtype=np.int32)
        for name, buf in self._buffers.items():
            setattr(self, name, buf[:n])
        self.pairs = self._pairs_buffer[:n]

    def bin(self, pos: np.ndarray, kind: np.ndarray) -> None:
        """Counting-sort the particles into cells (``order``, ``cell_of``), no pair list."""
        n = pos.shape[0]
        if n != self.order.shape[0]:
            self.resize(n)
        _bin_particles(pos, kind, self.origin, self.cell_size, self.dims, self.cell_of,
                       self.cell_start, self.fluid_in_cell, self.order, self.sorted_pos,
                       self.sorted_kind)

    def build(self, pos: np.ndarray, kind: np.ndarray) -> None:
        """Bin the particles and list every pair closer than 2h; grows the capacity if needed."""
        n = pos.shape[0]
        self.bin(pos, kind)
        while True:
            most, max_offset = _list_pairs(self.cell_of, self.cell_start, self.fluid_in_cell,
                                           self.order, self.sorted_pos, self.sorted_kind,
                                           self.dims, self.reach, self.radius, self.pairs,
                                           self.count)
            if most <= self.capacity:
                break
            # A compressed region has more pairs than the list holds: grow and search again.
            self.capacity = int(most * 1.25) + 1
            self._pairs_buffer = np.zeros((self._room, self.capacity), dtype=np.int32)
            self.pairs = self._pairs_buffer[:n]
        # Many chunks balance the threads; none may be shorter than the longest pair.
        self.chunk_len = max(int(max_offset) + 1, -(-n // (16 * nb.get_num_threads())), 1)

    def neighbour_sets(self) -> list[set[int]]:
        """Every particle's partners as a set (both directions of each pair), for tests."""
        sets: list[set[int]] = [set() for _ in range(self.order.shape[0])]
        for s in range(self.order.shape[0]):
            i = int(self.order[s])
            for j in self.pairs[s, : self.count[s]].tolist():
                sets[i].add(j)
                sets[j].add(i)
        return sets


def brute_force_neighbours(pos: np.ndarray, radius: float) -> list[set[int]]:
    """O(N^2) reference: for each particle the set of others closer than ``radius``."""
    d2 = ((pos[:, None, :] - pos[None, :, :]) ** 2).sum(axis=2)
    close = d2 < radius * radius
    np.fill_diagonal(close, False)
    return [set(np.flatnonzero(row).tolist()) for row in close]

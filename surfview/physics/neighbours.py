"""Neighbour search: a uniform cell grid and a list of every interacting pair, each pair once.

Cells have side 2h/k (``cells_per_support`` k = 2 by default: side h, so a particle's candidates
fill 125 h^3 instead of the 216 h^3 of cells of side 2h). Every step the particles are
counting-sorted into cells, x fastest; a particle's place in that order is its *slot*. The
cells of a row ``(ix-k .. ix+k, iy, iz)`` are then one contiguous run of slots, read from a
sorted copy of the positions. The sort spans only the block of cells that holds particles
(the grid covers the whole domain, the particles of a step a fifth of it on ``surf``).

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

The stepper keeps its list over several steps (:class:`surfview.physics.kept_pairs.VerletPairs`):
a search of radius
2h + 0.3h lists the candidates, and each step its filter keeps those within 2h, until
the particles have moved far enough that a pair could be missing. On ``surf`` at the paper's h
the candidates are built every fourth step or so, and the list, filter included, costs 1.0 ms
a step against 1.56 ms for a fresh search every step (``studies/neighbour_search.py``).

Each slot lists its pairs of two fluid particles (ghosts counted as fluid) first and its pairs
with a solid end (a wall or board particle) after them, from ``solid_from[s]``: the boundary
pressure sums only those, and the momentum equation knows a pair's kind from its place.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from .particles import BODY, FLUID, GHOST, WALL, room_for  # noqa: F401 (the kernels read them)

# Only pairs with at least one fluid particle are listed: walls, the board and ghosts do not
# interact with each other.


@nb.njit(cache=True, nogil=True, parallel=True)
def cell_indices(pos, origin, cell_size, dims, cell_of):
    """Cell (ix, iy, iz) of every particle in the whole grid, clamped into it, packed as
    ``(iz * ny + iy) * nx + ix``."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    inv = 1.0 / cell_size
    for i in nb.prange(pos.shape[0]):
        ix = min(max(int(math.floor((pos[i, 0] - origin[0]) * inv)), 0), nx - 1)
        iy = min(max(int(math.floor((pos[i, 1] - origin[1]) * inv)), 0), ny - 1)
        iz = min(max(int(math.floor((pos[i, 2] - origin[2]) * inv)), 0), nz - 1)
        cell_of[i] = (iz * ny + iy) * nx + ix


@nb.njit(cache=True, nogil=True)
def bin_particles(pos, kind, dims, cell_of, cell_start, fluid_before, order, sorted_pos,
                   sorted_kind, box):
    """Counting sort of the particles into the cells of their bounding box; ``cell_of`` holds
    each particle's cell in the whole grid on entry (:func:`cell_indices`).

    The box is the smallest block of the grid's cells that holds every particle: its first
    cell and its size go to ``box[0:3]`` and ``box[3:6]``, and ``cell_of`` holds cell indices
    within it (x fastest). Cells outside it hold nothing, so slot order is that of the whole
    grid, but the per-cell arrays (``cell_start``, ``fluid_before``) that are cleared and
    summed every step are only as large as the box: on ``surf`` a fifth of the grid.
    ``fluid_before[c]`` is the number of fluid particles in the cells before c, so that the
    fluid of a row of cells is the difference of two entries.

    Serial, and it calls no parallel kernel: numba can cache a serial kernel that calls a
    parallel one without the note that starts the threading layer when it loads (the note is
    lost when the parallel callee itself came from the cache; numba issue 8578), and such an
    entry, the first kernel of a process, dies with SIGSEGV. ``NeighbourGrid.bin`` calls the
    two in turn.
    """
    n = pos.shape[0]
    nx, ny = dims[0], dims[1]
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    lo[:] = dims
    hi[:] = -1
    for i in range(n):
        c = cell_of[i]
        ijk = (c % nx, (c // nx) % ny, c // (nx * ny))
        for a in range(3):
            lo[a] = min(lo[a], ijk[a])
            hi[a] = max(hi[a], ijk[a])
    if n == 0:
        lo[:] = 0
        hi[:] = 0
    bx, by, bz = hi[0] - lo[0] + 1, hi[1] - lo[1] + 1, hi[2] - lo[2] + 1
    box[0], box[1], box[2], box[3], box[4], box[5] = lo[0], lo[1], lo[2], bx, by, bz
    ncell = bx * by * bz
    cell_start[:ncell + 1] = 0
    fluid_before[:ncell + 1] = 0
    for i in range(n):
        c = cell_of[i]
        local = ((c // (nx * ny) - lo[2]) * by + (c // nx) % ny - lo[1]) * bx + c % nx - lo[0]
        cell_of[i] = local
        cell_start[local] += 1
        if kind[i] == FLUID:
            fluid_before[local + 1] += 1
    # inclusive sums (cell_start[c] = end of cell c), then each particle, from the last,
    # takes the slot before its cell's end: cell_start[c] ends at the start of cell c and the
    # particles of a cell keep their order, with no second array
    for c in range(1, ncell):
        cell_start[c] += cell_start[c - 1]
    cell_start[ncell] = n
    for c in range(1, ncell + 1):
        fluid_before[c] += fluid_before[c - 1]
    for i in range(n - 1, -1, -1):
        c = cell_of[i]
        s = cell_start[c] - 1
        cell_start[c] = s
        order[s] = i
        sorted_pos[s, 0] = pos[i, 0]
        sorted_pos[s, 1] = pos[i, 1]
        sorted_pos[s, 2] = pos[i, 2]
        sorted_kind[s] = kind[i]


@nb.njit(cache=True, nogil=True, inline="always")
def _gap(value, low_edge, cell_size, j, i):
    """Distance from a coordinate in cell i to the nearest edge of cell j along one axis (0 in
    its own cell), less a hair so that round-off at a cell edge never hides a partner."""
    if j > i:
        return max(low_edge + j * cell_size - value - 1e-9 * cell_size, 0.0)
    if j < i:
        return max(value - (low_edge + (j + 1) * cell_size) - 1e-9 * cell_size, 0.0)
    return 0.0


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def list_pairs(cell_of, cell_start, fluid_before, order, sorted_pos, sorted_kind, box_origin,
                box_dims, cell_size, reach, radius, pairs, count, solid_from):
    """Fill ``pairs[s]`` with the partners of slot s found in the forward half-stencil: the
    pairs of two fluid particles (ghosts counted as fluid) first, then those with a solid end
    (a wall or board particle) from ``solid_from[s]`` on (0 when s itself is solid), so that
    the boundary pressure, which sums only the latter, reads no other pair.

    A row (jy, jz) of the stencil whose nearest point lies farther than 2h is skipped (an
    eighth of the rows). Narrowing each row to the cells the sphere crosses as well would
    drop a further fifth of the candidates, but on ``surf`` (fewer than two particles a cell)
    the arithmetic per row cost more than the candidates it saved: 2.2 ms against 1.6 ms.

    Returns (largest count seen, which may exceed the capacity; largest slot distance t - s of a
    listed pair).
    """
    n = order.shape[0]
    capacity = pairs.shape[1]
    last = capacity - 1
    nx, ny, nz = box_dims[0], box_dims[1], box_dims[2]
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
        k = 0  # fluid partners, from the row's start
        k_solid = 0  # solid ones, from its end, moved after the others once all are found
        far = 0
        for jz in range(iz, min(iz + reach + 1, nz)):
            gz = _gap(z0, box_origin[2], cell_size, jz, iz)
            jy_first = iy if jz == iz else max(iy - reach, 0)
            for jy in range(jy_first, min(iy + reach + 1, ny)):
                gy = _gap(y0, box_origin[1], cell_size, jy, iy)
                if gy * gy + gz * gz >= r2max:
                    continue  # the whole row lies farther than 2h
                row = (jz * ny + jy) * nx
                if wall and fluid_before[row + x_hi + 1] == fluid_before[row + x_lo]:
                    continue  # a wall pairs only with fluid, and the row holds none
                first = s + 1 if (jz == iz and jy == iy) else cell_start[row + x_lo]
                for t in range(first, cell_start[row + x_hi + 1]):
                    dx = sorted_pos[t, 0] - x0
                    dy = sorted_pos[t, 1] - y0
                    dz = sorted_pos[t, 2] - z0
                    if dx * dx + dy * dy + dz * dz < r2max:
                        kt = sorted_kind[t]
                        if kt == FLUID or (not wall and kt == GHOST):
                            if k + k_solid < capacity:
                                pairs[s, k] = order[t]
                            k += 1
                        elif not wall:  # a solid partner, from the row's end
                            if k + k_solid < capacity:
                                pairs[s, last - k_solid] = order[t]
                            k_solid += 1
                        else:
                            continue  # a wall pairs only with fluid
                        far = max(far, t - s)
        found = k + k_solid
        if found <= capacity:
            for a in range(k_solid):  # (a shift to lower places: no source is overwritten)
                pairs[s, k + a] = pairs[s, capacity - k_solid + a]
        owner = sorted_kind[s]
        solid_from[s] = 0 if (owner == WALL or owner == BODY) else k
        count[s] = min(found, capacity)
        most[s] = found
        offset[s] = far
    if n == 0:
        return 0, 0
    return most.max(), offset.max()


@nb.njit(cache=True, nogil=True)
def chunk_length(max_offset, n, threads):
    """The slot chunk length of the coloured force loops: no shorter than the longest pair's
    slot distance (race-free, see the module docstring), and short enough for 16 chunks a
    thread."""
    return max(max_offset + 1, -(-n // (16 * threads)), 1)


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


class GridArrays(NamedTuple):
    """A :class:`NeighbourGrid`'s geometry and whole buffers by name, as the compiled step
    reads them (:meth:`NeighbourGrid.arrays`)."""

    origin: np.ndarray       # [3] the grid's lower corner [m]
    cell_size: float         # [m]
    dims: np.ndarray         # [3] cells along each axis
    reach: int               # cells searched each side
    radius: float            # the search radius [m]
    cell_of: np.ndarray      # [room] a particle's cell (in the last bin's box)
    cell_start: np.ndarray   # [cells + 1]
    fluid_before: np.ndarray  # [cells + 1]
    order: np.ndarray        # [room] slot -> particle
    sorted_pos: np.ndarray   # [room, 3]
    sorted_kind: np.ndarray  # [room]
    box: np.ndarray          # [6] the last bin's first cell and size
    pairs: np.ndarray        # [room, capacity] int32
    count: np.ndarray        # [room] int32
    solid_from: np.ndarray   # [room] int32


class NeighbourGrid:
    """Cell grid over a box and the pair list it produces.

    Arrays: ``order`` [n] (slot -> particle index), ``pairs`` [n, capacity] int32 (particle
    indices of the partners of each slot), ``count`` [n] int32 per slot and ``solid_from`` [n]
    int32, where a slot's pairs with a solid end begin (:func:`list_pairs`); ``chunk_len`` is
    the slot chunk length that makes the coloured force loops race-free.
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
        self.fluid_before = np.zeros(ncell + 1, dtype=np.int64)
        self.capacity = capacity
        self.chunk_len = max(n, 1)
        self.max_offset = 0  # the last build's largest slot distance of a listed pair
        self._pairs_buffer = np.zeros((0, capacity), dtype=np.int32)
        self.box = np.zeros(6, dtype=np.int64)  # the last bin's first cell and size (cells)
        self.resize(n)

    @property
    def box_dims(self) -> np.ndarray:
        """Size in cells of the block of the grid that the last bin used (``cell_of``,
        ``cell_start`` and ``fluid_before`` index its cells, x fastest)."""
        return self.box[3:6]

    @property
    def box_origin(self) -> np.ndarray:
        """Lower corner of that block [m]."""
        return self.origin + self.box[0:3] * self.cell_size

    @property
    def room(self) -> int:
        """Particles the buffers hold without growing."""
        return self._room

    @property
    def buffers(self) -> dict[str, np.ndarray]:
        """The per-particle arrays' whole buffers by name (``room`` rows), and the pair list's
        as ``pairs`` [room, capacity]."""
        return {**self._buffers, "pairs": self._pairs_buffer}

    def arrays(self) -> GridArrays:
        """The grid as one record of its whole buffers (``room`` rows), for a compiled
        caller."""
        b = self._buffers
        return GridArrays(self.origin, float(self.cell_size), self.dims, int(self.reach),
                          float(self.radius), b["cell_of"], self.cell_start, self.fluid_before,
                          b["order"], b["sorted_pos"], b["sorted_kind"], self.box,
                          self._pairs_buffer, b["count"], b["solid_from"])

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
                                 count=np.zeros(room, dtype=np.int32),
                                 solid_from=np.zeros(room, dtype=np.int32))
            self._pairs_buffer = np.zeros((room, self.capacity), dtype=np.int32)
        for name, buf in self._buffers.items():
            setattr(self, name, buf[:n])
        self.pairs = self._pairs_buffer[:n]

    def bin(self, pos: np.ndarray, kind: np.ndarray) -> None:
        """Counting-sort the particles into cells (``order``, ``cell_of``), no pair list."""
        n = pos.shape[0]
        if n != self.order.shape[0]:
            self.resize(n)
        cell_indices(pos, self.origin, self.cell_size, self.dims, self.cell_of)
        bin_particles(pos, kind, self.dims, self.cell_of, self.cell_start, self.fluid_before,
                       self.order, self.sorted_pos, self.sorted_kind, self.box)

    def build(self, pos: np.ndarray, kind: np.ndarray) -> None:
        """Bin the particles and list every pair closer than 2h; grows the capacity if needed."""
        n = pos.shape[0]
        self.bin(pos, kind)
        box_origin, box_dims = self.box_origin, self.box_dims
        while True:
            most, max_offset = list_pairs(self.cell_of, self.cell_start, self.fluid_before,
                                           self.order, self.sorted_pos, self.sorted_kind,
                                           box_origin, box_dims, self.cell_size, self.reach,
                                           self.radius, self.pairs, self.count,
                                           self.solid_from)
            if most <= self.capacity:
                break
            # A compressed region has more pairs than the list holds: grow and search again.
            self.capacity = int(most * 1.25) + 1
            self._pairs_buffer = np.zeros((self._room, self.capacity), dtype=np.int32)
            self.pairs = self._pairs_buffer[:n]
        # Many chunks balance the threads; none may be shorter than the longest pair.
        self.max_offset = int(max_offset)
        self.chunk_len = int(chunk_length(self.max_offset, n, nb.get_num_threads()))

    def checkpoint(self, rows: int) -> dict[str, np.ndarray]:
        """The first ``rows`` rows of the per-particle buffers and the pair list (copies),
        the cell offsets and the counters (room, capacity, rows in view, chunk length, largest
        offset), for a checkpoint of a pair list kept over steps
        (:meth:`surfview.physics.kept_pairs.VerletPairs.checkpoint`)."""
        saved = {name: buffer[:rows].copy() for name, buffer in self._buffers.items()}
        # only the pairs found, row after row (pairs[s, :count[s]]): the rest of each row is
        # room, which nothing reads (a quarter of the buffer's size on spheric2)
        saved["pairs"] = self._pairs_buffer[:rows][self._found(saved["count"])]
        saved.update(cell_start=self.cell_start.copy(), fluid_before=self.fluid_before.copy(),
                     box=self.box.copy(),
                     counters=np.array([self._room, self.capacity, self.order.shape[0],
                                        self.chunk_len, self.max_offset], dtype=np.int64))
        return saved

    def restore(self, saved: dict[str, np.ndarray]) -> None:
        """Take a :meth:`checkpoint`: buffers of its room and capacity, its rows in them."""
        room, capacity, in_view, chunk_len, max_offset = (int(v) for v in saved["counters"])
        self._room, self.capacity = room, capacity
        self._buffers = {name: room_for(saved[name], room) for name in self._buffers}
        self._pairs_buffer = np.zeros((room, capacity), dtype=np.int32)
        rows = saved["count"].shape[0]
        self._pairs_buffer[:rows][self._found(saved["count"])] = saved["pairs"]
        for name, buffer in self._buffers.items():
            setattr(self, name, buffer[:in_view])
        self.pairs = self._pairs_buffer[:in_view]
        self.cell_start[:] = saved["cell_start"]
        self.fluid_before[:] = saved["fluid_before"]
        self.box[:] = saved["box"]
        self.chunk_len, self.max_offset = chunk_len, max_offset

    def _found(self, count: np.ndarray) -> np.ndarray:
        """Where the pair list holds a pair: ``[rows, capacity]``, row s true up to
        ``count[s]`` (in row order, the order of :meth:`checkpoint`'s packed pairs)."""
        return np.arange(self.capacity)[None, :] < count[:, None]

    def fit_capacity(self, capacity: int) -> None:
        """Room for ``capacity`` partners a slot in the pair list (kept when larger)."""
        if capacity > self.capacity:
            self.capacity = capacity
            self._pairs_buffer = np.zeros((self._room, capacity), dtype=np.int32)
            self.pairs = self._pairs_buffer[:self.order.shape[0]]

    def neighbour_sets(self) -> list[set[int]]:
        """Every particle's partners as a set (both directions of each pair), for tests."""
        sets: list[set[int]] = [set() for _ in range(self.order.shape[0])]
        for s in range(self.order.shape[0]):
            i = int(self.order[s])
            for j in self.pairs[s, : self.count[s]].tolist():
                sets[i].add(j)
                sets[j].add(i)
        return sets


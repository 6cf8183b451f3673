"""The pair list kept over several steps (a Verlet list): the candidates within 2h + skin of a
:class:`surfview.physics.neighbours.NeighbourGrid`, filtered to the pairs within 2h each step,
and built again only when the particles may have moved far enough to miss a pair (see
:class:`VerletPairs`). On ``surf`` at the paper's h the candidates are built every fourth step
or so, and the list, filter included, costs 1.0 ms a step against 1.56 ms for a fresh search
every step (``studies/neighbour_search.py``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from .neighbours import GridArrays, NeighbourGrid, chunk_length
from .particles import BODY, FLUID, GHOST, WALL  # noqa: F401 (the kernels below read them)


@nb.njit(cache=True, nogil=True)
def _largest_offset(pos, kind, current, built, built_pos, centre, lo, hi):
    """The largest |d - centre|^2 over the moving particles' displacements d since the build
    (anything but a wall; ``current``: build index -> index now, -1 gone), each component of d
    widening ``lo``..``hi``."""
    most = 0.0
    for b in range(built):
        i = current[b]
        if i < 0 or kind[i] == WALL:
            continue
        d2 = 0.0
        for a in range(3):
            d = pos[i, a] - built_pos[b, a]
            lo[a] = min(lo[a], d)
            hi[a] = max(hi[a], d)
            d2 += (d - centre[a]) ** 2
        most = max(most, d2)
    return most


@nb.njit(cache=True, nogil=True)
def displacement_bounds(pos, kind, current, built, built_pos):
    """Since a candidate list was built from ``built_pos``: the largest displacement of a
    moving particle (anything but a wall) and the largest distance of one's displacement from
    the centre of the displacements' bounding box (``current``: build index -> index now)."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    most = _largest_offset(pos, kind, current, built, built_pos, np.zeros(3), lo, hi)
    if lo[0] > hi[0]:
        return 0.0, 0.0
    spread = _largest_offset(pos, kind, current, built, built_pos, 0.5 * (lo + hi),
                             np.full(3, np.inf), np.full(3, -np.inf))
    return math.sqrt(most), math.sqrt(spread)


# the kept list's state (VerletPairs.state): whether it holds a build, the particles built
# from, and the candidates' largest slot distance
(KEPT_VALID, KEPT_BUILT, KEPT_OFFSET) = range(3)
N_KEPT = 3


@nb.njit(cache=True, nogil=True)
def candidate_kinds(kind, out):
    """The kinds a candidate list is built with: a ghost as fluid (it may turn to fluid while
    the list is kept, and then pairs with walls and other ghosts)."""
    for i in range(kind.shape[0]):
        out[i] = FLUID if kind[i] == GHOST else kind[i]


@nb.njit(cache=True, nogil=True)
def locate_built(ids, built_ids, built, where, current):
    """``current[b]``: the index now of the particle that was b at the build (by its id), -1
    once it has gone; ``where`` [id bound] is scratch (id -> index, written for the present
    particles, read only where it is confirmed). Returns how many of the built are present."""
    m = ids.shape[0]
    for i in range(m):
        where[ids[i]] = i
    live = 0
    for b in range(built):
        j = where[built_ids[b]]
        if j < m and ids[j] == built_ids[b]:
            current[b] = j
            live += 1
        else:
            current[b] = -1
    return live


@nb.njit(cache=True, nogil=True)
def list_is_stale(state, skin, pos, kind, ids, built_ids, where, current, built_pos):
    """Whether the kept candidates may miss a pair within 2h of the particles ``pos`` (see
    :class:`VerletPairs`), after finding where the built particles are now (``current``)."""
    if state[KEPT_VALID] == 0.0:
        return True
    built = int(state[KEPT_BUILT])
    if locate_built(ids, built_ids, built, where, current) != pos.shape[0]:
        return True  # a particle the list does not know takes part
    moved, spread = displacement_bounds(pos, kind, current, built, built_pos)
    # (a hair of round-off kept off the skin)
    return moved >= (1.0 - 1e-9) * skin or 2.0 * spread >= (1.0 - 1e-9) * skin


@nb.njit(cache=True, nogil=True)
def start_list(state, pos, ids, built_ids, current, built_pos, max_offset):
    """The kept list's state after a build from the m particles ``pos`` (ids ``ids``)."""
    m = pos.shape[0]
    for b in range(m):
        current[b] = b
        built_ids[b] = ids[b]
        for a in range(3):
            built_pos[b, a] = pos[b, a]
    state[KEPT_VALID] = 1.0
    state[KEPT_BUILT] = m
    state[KEPT_OFFSET] = max_offset


@nb.njit(cache=True, nogil=True, parallel=True, fastmath=True)
def filter_pairs(pos, kind, cand_order, cand, cand_count, cand_solid_from, current, radius,
                 order, pairs, count, solid_from):
    """The pair list at the present positions from a kept list of candidates: slot by slot of
    the candidates' order (slots whose particle was removed dropped, the others keeping their
    order), each candidate pair that is still there, has a fluid particle and lies within 2h,
    as particle indices of now (``current``, :func:`locate_built`), the pairs with a solid end
    last, from ``solid_from`` (as :func:`list_pairs` lists them: a candidate of a solid kind
    stays solid, a ghost counted as fluid is fluid or a ghost). Returns the slots."""
    built = cand_order.shape[0]
    slot = np.empty(built, dtype=np.int64)
    live = 0
    for s in range(built):
        if current[cand_order[s]] >= 0:
            slot[s] = live
            live += 1
        else:
            slot[s] = -1
    r2max = radius * radius
    for s in nb.prange(built):
        o = slot[s]
        if o < 0:
            continue
        i = current[cand_order[s]]
        order[o] = i
        x0, y0, z0 = pos[i, 0], pos[i, 1], pos[i, 2]
        owner = kind[i]
        any_kind = owner == FLUID  # else it pairs only with fluid
        # each candidate's index now where it is kept, -1 where not, at its own place; then
        # those kept moved up in order. (Writing each kept one straight to the next free place
        # makes every store's address wait on the test before it: 1.5-2x slower than these two
        # passes, whether the test is a branch or not.)
        cc = cand_count[s]
        for q in range(cc):
            j = current[cand[s, q]]  # (-1 once gone: it reads the last row, and is not kept)
            dx = pos[j, 0] - x0
            dy = pos[j, 1] - y0
            dz = pos[j, 2] - z0
            kept = ((j >= 0) & (any_kind | (kind[j] == FLUID))
                    & (dx * dx + dy * dy + dz * dz < r2max))
            pairs[o, q] = j if kept else -1
        k = 0
        ends = (min(cand_solid_from[s], cc), cc)  # the fluid candidates, then the solid
        for part in range(2):
            if part == 1:
                solid_from[o] = 0 if (owner == WALL or owner == BODY) else k
            for q in range(0 if part == 0 else ends[0], ends[part]):
                j = pairs[o, q]
                pairs[o, k] = j
                k += j >= 0
        count[o] = k
    return live


class KeptArrays(NamedTuple):
    """A :class:`VerletPairs`' state and whole buffers by name, as the compiled step reads
    them (:meth:`VerletPairs.arrays`)."""

    state: np.ndarray      # [N_KEPT] valid, built count, largest offset
    skin: float            # [m]
    radius: float          # 2h, the pairs' radius [m]
    kinds: np.ndarray      # [room] the candidates' kinds (a ghost as fluid)
    built_ids: np.ndarray  # [room] by build index
    where: np.ndarray      # [id bound] id -> index scratch
    current: np.ndarray    # [room] a built particle's index now
    built_pos: np.ndarray  # [room, 3] its position at the build
    candidates: GridArrays  # the candidates' grid, radius 2h + skin


class VerletPairs:
    """A pair list kept over several steps (a Verlet list) and filtered every step.

    The candidates are every pair within 2h + ``skin`` that may interact while the list is
    kept (a ghost counts as fluid: it may turn to fluid), found by a :class:`NeighbourGrid` of
    that radius. Each step :func:`filter_pairs` writes the pairs among them that lie within 2h
    into the step's grid (``order``, ``pairs``, ``count``), in the candidates' slot order: the
    same pairs as a fresh search (the kernels vanish beyond 2h), summed in an order that
    differs from a fresh search's by round-off.

    The candidates are built again when they may miss a pair. A pair of a wall and a moving
    particle comes from beyond 2h + skin to within 2h only once that particle has moved more
    than the skin; a pair of two moving particles only once their displacements differ by more
    than the skin, which needs one of them to lie more than half the skin from any one
    displacement (the rule of Allen & Tildesley, *Computer Simulation of Liquids*, 1987,
    Sec. 5.3, about the displacements' common part: on ``surf`` the sheet's 2.5 m/s is
    shared, and it is the largest displacement that walls see). Both are measured on the
    positions at each refresh against those at the build (:func:`displacement_bounds`). The
    built particles are found again by their ids at each refresh (:func:`locate_built`), so a
    removal or a reordering anywhere keeps the list; it is built again when a particle it does
    not know takes part (an inflow layer, a wall no longer parked) and after the walls' new
    choice (:meth:`invalidate`).
    """

    def __init__(self, lower, upper, h: float, n: int, skin: float):
        self.h = h
        self.skin = skin
        self.candidates = NeighbourGrid(lower, upper, h + 0.5 * skin, n)
        self.state = np.zeros(N_KEPT)
        self._room = 0
        self._where = np.zeros(0, dtype=np.int64)
        self.builds = 0  # candidate lists built so far
        self.resize(n)

    @property
    def buffers(self) -> dict[str, np.ndarray]:
        """The candidates' kinds and, by build index, the ids, indices now and positions of
        the built particles (``room`` rows); ``where`` (id -> index scratch)."""
        return {"kinds": self._kinds, "built_ids": self._built_ids, "current": self._current,
                "built_pos": self._built_pos, "where": self._where}

    def arrays(self) -> KeptArrays:
        """The list as one record of its whole buffers, for a compiled caller."""
        return KeptArrays(self.state, float(self.skin), float(2.0 * self.h), self._kinds,
                          self._built_ids, self._where, self._current, self._built_pos,
                          self.candidates.arrays())

    def resize(self, n: int, id_bound: int = 0) -> None:
        """Room for n particles with ids below ``id_bound`` (kept when larger, the build kept
        with it)."""
        if n > self._room:
            old = self._room
            self._room = max(n, int(1.5 * old) + 64)
            grown = {"_built_ids": np.zeros(self._room, dtype=np.int64),
                     "_current": np.zeros(self._room, dtype=np.int64),
                     "_built_pos": np.zeros((self._room, 3))}
            for name, array in grown.items():
                if old:
                    array[:old] = getattr(self, name)
                setattr(self, name, array)
            self._kinds = np.zeros(self._room, dtype=np.int8)
        if id_bound > len(self._where):
            self._where = np.zeros(max(id_bound, int(1.5 * len(self._where)) + 64),
                                   dtype=np.int64)
        if self.candidates.room < n:
            self.candidates.resize(n)  # (new buffers: the candidates are gone)
            self.invalidate()

    def checkpoint(self) -> dict[str, np.ndarray]:
        """The list as it stands (copies): its state, the candidates' kinds, the built
        particles' ids, indices and positions, the id scratch, the candidates' grid (the rows
        the build listed) and the builds so far, for a checkpoint: a run continued from one
        filters the same candidates in the same order, and builds them again when the run
        saved would."""
        built = int(self.state[KEPT_BUILT])
        saved = {"state": self.state.copy(), "where": self._where.copy(),
                 "counters": np.array([self._room, self.builds], dtype=np.int64)}
        saved.update({name: getattr(self, name)[:self._room].copy()
                      for name in ("_kinds", "_built_ids", "_current", "_built_pos")})
        rows = max(built, self.candidates.order.shape[0])
        saved.update({f"candidates.{k}": v for k, v in self.candidates.checkpoint(rows).items()})
        return saved

    def restore(self, saved: dict[str, np.ndarray]) -> None:
        """Take a :meth:`checkpoint`."""
        self._room, self.builds = (int(v) for v in saved["counters"])
        self.state[:] = saved["state"]
        self._where = np.array(saved["where"])
        for name in ("_kinds", "_built_ids", "_current", "_built_pos"):
            setattr(self, name, np.array(saved[name]))
        prefix = "candidates."
        self.candidates.restore({k[len(prefix):]: v for k, v in saved.items()
                                 if k.startswith(prefix)})

    def invalidate(self) -> None:
        """The walls were chosen again: the next refresh builds the list again."""
        self.state[KEPT_VALID] = 0.0

    def refresh(self, pos: np.ndarray, kind: np.ndarray, ids: np.ndarray,
                grid: NeighbourGrid) -> None:
        """The step's pair list into ``grid`` (order, pairs, count, chunk_len) for the
        particles ``pos``/``kind``/``ids`` (the stepped ones), building the candidates if
        they may miss a pair."""
        m = pos.shape[0]
        self.resize(m, int(ids.max()) + 1 if m else 0)
        if list_is_stale(self.state, self.skin, pos, kind, ids, self._built_ids, self._where,
                         self._current, self._built_pos):
            kinds = self._kinds[:m]
            candidate_kinds(kind, kinds)
            self.candidates.build(pos, kinds)
            start_list(self.state, pos, ids, self._built_ids, self._current, self._built_pos,
                       self.candidates.max_offset)
            self.builds += 1
        built = int(self.state[KEPT_BUILT])
        if grid.order.shape[0] != m:
            grid.resize(m)
        grid.fit_capacity(self.candidates.capacity)
        c = self.candidates.buffers
        filter_pairs(pos, kind, c["order"][:built], c["pairs"][:built], c["count"][:built],
                     c["solid_from"][:built], self._current[:built], 2.0 * self.h, grid.order,
                     grid.pairs, grid.count, grid.solid_from)
        grid.chunk_len = int(chunk_length(int(self.state[KEPT_OFFSET]), m,
                                          nb.get_num_threads()))

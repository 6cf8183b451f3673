"""The particles of a run: their kinds, the arrays that hold them, and the lattice they start on.

Kinds: only pairs with at least one fluid particle interact (the neighbour search lists no
others), so walls, the board and ghosts never act on each other.

The lattice: particles sit at the centres of a cubic grid of spacing dx = h / smoothing_ratio
(the paper's dx = h), so a block from ``lo`` to ``hi`` holds round((hi - lo)/dx) particles along
each axis and its faces lie half a spacing outside the outermost particles.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

FLUID = 0  # moves by the SPH equations
WALL = 1  # fixed boundary particle (pressure extrapolated from the fluid)
BODY = 2  # boundary particle of a rigid body, moved by the body
GHOST = 3  # outside the open boundary: fixed density and velocity, drifts, still a neighbour
KIND_NAMES = {FLUID: "fluid", WALL: "wall", BODY: "board", GHOST: "ghost"}


def support_layers(smoothing_ratio: float) -> int:
    """Lattice layers that span the kernel's support 2h = 2 smoothing_ratio dx: ceil(2 h/dx)
    (2 at the paper's h = dx)."""
    return int(math.ceil(2.0 * smoothing_ratio - 1e-9))


def lattice_axis(lo: float, hi: float, dx: float) -> np.ndarray:
    n = max(int(round((hi - lo) / dx)), 0)
    return lo + (np.arange(n) + 0.5) * dx


def face_axis(lo: float, hi: float, dx: float) -> np.ndarray:
    """round((hi - lo)/dx) points spread so that the outermost lie half a spacing inside lo and
    hi: the lattice axis itself where hi - lo is a whole number of spacings, else one whose
    spacing differs from dx by at most dx/(2(n - 1)), so that both faces are where the scene puts
    them (the fluid lattice keeps its spacing and lets the far face fall where it may)."""
    n = max(int(round((hi - lo) / dx)), 1)
    if abs((hi - lo) / dx - n) < 1e-6:
        return lattice_axis(lo, hi, dx)
    if n == 1:
        return np.array([0.5 * (lo + hi)])
    return np.linspace(lo + 0.5 * dx, hi - 0.5 * dx, n)


def lattice(lo, hi, dx: float, axis=lattice_axis) -> np.ndarray:
    """Cell centres of a grid of spacing dx filling the box lo..hi, as [n, 3]."""
    axes = [axis(lo[d], hi[d], dx) for d in range(3)]
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grid], axis=1)


@nb.njit(cache=True, nogil=True)
def fluid_summary(vel, rho, mass, kind):
    """The fluid's kinetic energy sum 1/2 m_i |u_i|^2 [J], its largest squared speed, its
    smallest and largest density and its particle count, in one pass (what every sample
    reports; NaN densities with no fluid)."""
    energy = 0.0
    speed2 = 0.0
    low = math.inf
    high = -math.inf
    count = 0
    for i in range(kind.shape[0]):
        if kind[i] != FLUID:
            continue
        u2 = vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1] + vel[i, 2] * vel[i, 2]
        energy += 0.5 * mass[i] * u2
        speed2 = max(speed2, u2)
        low = min(low, rho[i])
        high = max(high, rho[i])
        count += 1
    if count == 0:
        low = high = math.nan
    return energy, speed2, low, high, count


@nb.njit(inline="always", cache=True)
def move_row(i, k, pos, vel, rho, mass, kind, ids, local, pos2, vel2, rho2, mass2, kind2, ids2,
             local2):
    """Row i of every field to row k of the second set (which may be the first)."""
    for d in range(3):
        pos2[k, d] = pos[i, d]
        vel2[k, d] = vel[i, d]
        local2[k, d] = local[i, d]
    rho2[k] = rho[i]
    mass2[k] = mass[i]
    kind2[k] = kind[i]
    ids2[k] = ids[i]


@nb.njit(cache=True, nogil=True)
def compact_rows(keep, n, pos, vel, rho, mass, kind, ids, local):
    """Move the rows i < n with keep[i] to the front of every field, in order, in place; their
    count. One pass for all the fields (an open boundary removes a few particles most steps),
    from the first row that goes: the rows before it stay where they are."""
    j = 0
    while j < n and keep[j]:
        j += 1
    for i in range(j + 1, n):
        if keep[i]:
            move_row(i, j, pos, vel, rho, mass, kind, ids, local, pos, vel, rho, mass, kind, ids,
                     local)
            j += 1
    return j


class ParticleArrays(NamedTuple):
    """A :class:`ParticleState`'s whole buffers by name, as the compiled step reads them
    (``capacity`` rows; the live ones first, compacted in place)."""

    pos: np.ndarray    # [capacity, 3] m
    vel: np.ndarray    # [capacity, 3] m/s
    rho: np.ndarray    # [capacity] kg/m^3
    mass: np.ndarray   # [capacity] kg
    kind: np.ndarray   # [capacity] int8
    ids: np.ndarray    # [capacity] int64
    local: np.ndarray  # [capacity, 3] m, body frame


class ParticleState:
    """Every particle of a run, in flat arrays.

    pos [n, 3] m, vel [n, 3] m/s, rho [n] kg/m^3, mass [n] kg (the SPH mass: rho0 dx^3 for
    every particle, the board's included), kind [n] int8 (neighbours.FLUID, WALL, BODY, GHOST),
    ids [n] int64 (unique, in order of creation: arrays are reordered in memory for locality and
    particles come and go through open boundaries, ids follow them), local [n, 3] m (a board
    particle's position in the body frame; zero for the others).

    Each field is a view of the first ``n`` rows of a buffer with room for ``capacity``
    particles. Particles that enter (an inflow layer) are written after the live ones, and the
    buffers grow geometrically only when they are full, as the pair list does; particles that
    leave are compacted in place. So an open boundary reallocates nothing step after step, and
    a view taken before a change of ``n`` must be taken again after it.
    """

    FIELDS = ("pos", "vel", "rho", "mass", "kind", "ids", "local")
    GROWTH = 1.5  # capacity factor when the buffers are full

    def __init__(self, pos, vel, rho, mass, kind, ids, local):
        values = dict(pos=pos, vel=vel, rho=rho, mass=mass, kind=kind, ids=ids, local=local)
        self._n = len(pos)
        self._buffers = {name: np.ascontiguousarray(values[name]) for name in self.FIELDS}
        for name, buf in self._buffers.items():
            if len(buf) != self._n:
                raise ValueError(f"ParticleState.{name} has {len(buf)} rows, pos has {self._n}")
        self._next_id = int(self._buffers["ids"].max()) + 1 if self._n else 0
        self.reallocations = 0  # times the buffers grew
        self.appended = 0  # particles added since construction

    @property
    def n(self) -> int:
        return self._n

    @property
    def buffers(self) -> dict[str, np.ndarray]:
        """The fields' whole buffers by name (``capacity`` rows; rows from ``n`` on hold
        nothing), for a compiled caller that compacts them in place and then calls
        :meth:`resize` with the new count."""
        return self._buffers

    def arrays(self) -> ParticleArrays:
        """The whole buffers as one record (:attr:`buffers`), for a compiled caller."""
        return ParticleArrays(*(self._buffers[name] for name in self.FIELDS))

    @property
    def capacity(self) -> int:
        return len(self._buffers["pos"])

    def reorder(self, order: np.ndarray) -> None:
        """Permute the live particles: particle k becomes ``order[k]``."""
        n = self._n
        for buf in self._buffers.values():
            buf[:n] = buf[:n][order]

    def keep(self, mask: np.ndarray) -> None:
        """Drop the particles where ``mask`` is False (the others keep their order)."""
        keep = np.ascontiguousarray(mask, dtype=np.bool_)
        self._n = compact_rows(keep, self._n, *(self._buffers[name] for name in self.FIELDS))

    def _reserve(self, total: int) -> None:
        if total <= self.capacity:
            return
        capacity = max(total, int(self.GROWTH * self.capacity) + 64)
        for name, buf in self._buffers.items():
            grown = np.zeros((capacity, *buf.shape[1:]), dtype=buf.dtype)
            grown[:self._n] = buf[:self._n]
            self._buffers[name] = grown
        self.reallocations += 1

    @property
    def id_bound(self) -> int:
        """Every id given so far is below this (ids are never given twice)."""
        return self._next_id

    def new_ids(self, k: int) -> np.ndarray:
        """Ids for k particles about to enter (counted as appended)."""
        ids = np.arange(self._next_id, self._next_id + k, dtype=np.int64)
        self._next_id += k
        self.appended += k
        return ids

    def append(self, pos, vel, rho, mass, kind) -> None:
        """Add particles (fluid or ghosts) with fresh ids."""
        k = len(pos)
        n = self._n
        self._reserve(n + k)
        extra = dict(pos=pos, vel=vel, rho=rho, mass=mass, kind=kind, ids=self.new_ids(k),
                     local=np.zeros((k, 3)))
        for name, buf in self._buffers.items():
            buf[n:n + k] = np.asarray(extra[name]).astype(buf.dtype)
        self._n = n + k

    def resize(self, n: int) -> None:
        """Make room for n live particles and hold n, for a copy that overwrites every field
        (the GPU stepper's host copy); rows past the old count are not set here."""
        self._reserve(n)
        self._n = n

    def checkpoint(self) -> dict[str, np.ndarray]:
        """The live rows of every field (copies) and the counters (n, capacity, the next id,
        particles appended, reallocations), for a checkpoint
        (:mod:`surfview.simulation.checkpoint`)."""
        saved = {name: self._buffers[name][:self._n].copy() for name in self.FIELDS}
        saved["counters"] = np.array([self._n, self.capacity, self._next_id, self.appended,
                                      self.reallocations], dtype=np.int64)
        return saved

    def restore(self, saved: dict[str, np.ndarray]) -> None:
        """Take a :meth:`checkpoint`'s particles, in buffers of its capacity (so that the
        buffers grow at the same appends as in the run saved)."""
        n, capacity, next_id, appended, reallocations = (int(v) for v in saved["counters"])
        for name in self.FIELDS:
            self._buffers[name] = room_for(
                np.asarray(saved[name], dtype=self._buffers[name].dtype), capacity)
        self._n, self._next_id = n, next_id
        self.appended, self.reallocations = appended, reallocations


def room_for(rows: np.ndarray, room: int) -> np.ndarray:
    """A buffer of ``room`` rows (of ``rows``' width and type) holding ``rows`` first: a
    checkpoint's rows put back in buffers of the room the run had."""
    buffer = np.zeros((room, *rows.shape[1:]), dtype=rows.dtype)
    buffer[:len(rows)] = rows
    return buffer


def _field(name: str) -> property:
    def get(self):
        return self._buffers[name][:self._n]

    def set(self, value):
        self._buffers[name][:self._n] = value

    return property(get, set, doc=f"the live particles' {name} (a view of the buffer)")


for _name in ParticleState.FIELDS:
    setattr(ParticleState, _name, _field(_name))

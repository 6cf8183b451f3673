"""Open boundaries: the paper's ghost-point free boundary, and an inflow that feeds it.

Free boundary (paper §3): a fluid particle that leaves the fluid region by up to h becomes a
*ghost*: it keeps rho0 and its velocity, drifts, and still acts on its fluid neighbours (so the
fluid near the edge keeps a full kernel support); farther than h it is removed; a ghost that
comes back into the region is fluid again.

Inflow (not in the paper, whose free boundary alone would empty a 10-s run): a buffer of ghosts
``layers`` spacings thick upstream of the inlet plane, moving at V_f along +z with the
hydrostatic density of their depth. A buffer ghost that crosses the inlet plane becomes fluid,
and a new layer is laid at the upstream end whenever the buffer has advanced by one spacing, so
the inlet delivers V_f times its cross-section, and the particle count stays bounded by what
the region holds.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np

from .particles import FLUID, GHOST, ParticleState, lattice_axis, support_layers


@nb.njit(inline="always", cache=True)
def free_boundary_rule(x, y, z, k, region, h, buffer_z_min):
    """The paper's ghost rules for one particle at (x, y, z) of kind k, ``region`` = (lower
    xyz, upper xyz) of the fluid region. Returns (its new kind, whether its density is reset to
    rho0, whether it stays):

    * fluid outside the region (by any distance): a ghost, at rho0 with its velocity;
    * a ghost back inside: fluid again;
    * a ghost farther than h outside: removed, except in the inflow buffer (z in
      [buffer_z_min, lower z), inside the region across the flow and below its top), which
      lies upstream of the inlet and is not outflow. No buffer: +inf (no z is at or past it).

    The CPU's :func:`apply_free_boundary` and the GPU's kernel both apply it.
    """
    kind = int(k)
    reset = False
    stays = True
    if kind == FLUID or kind == GHOST:
        below_x, below_y, below_z = region[0] - x, region[1] - y, region[2] - z
        above_x, above_y, above_z = x - region[3], y - region[4], z - region[5]
        above_top = max(0.0, above_x, above_y, above_z)
        across = max(0.0, below_x, below_y)
        outside = max(above_top, across, below_z)
        if kind == FLUID and outside > 0.0:
            kind = GHOST
            reset = True
        elif kind == GHOST and outside <= 0.0:
            kind = FLUID
            outside = 0.0  # (back inside: it stays)
        if kind == GHOST and outside > h:
            stays = (z >= buffer_z_min and z < region[2] and above_top <= 0.0
                     and across <= 0.0)
    return kind, reset, stays


@nb.njit(cache=True, nogil=True)
def apply_free_boundary(pos, kind, rho, lower, upper, h, rho0, buffer_z_min, keep):
    """:func:`free_boundary_rule` over every particle, in place: kinds converted, densities
    reset, ``keep[i] = False`` for the particles to remove (the caller removes them).

    Returns (particles converted either way, particles to remove).
    """
    region = (lower[0], lower[1], lower[2], upper[0], upper[1], upper[2])
    converted = 0
    removed = 0
    for i in range(pos.shape[0]):
        k = kind[i]
        new_kind, reset, stays = free_boundary_rule(pos[i, 0], pos[i, 1], pos[i, 2], k, region,
                                                    h, buffer_z_min)
        if new_kind != k:
            kind[i] = new_kind
            converted += 1
        if reset:
            rho[i] = rho0
        keep[i] = stays
        if not stays:
            removed += 1
    return converted, removed


@dataclass
class InflowSpec:
    """Inlet plane z, cross-section x_range x y_range, speed along +z; ``density(y)`` gives the
    density of a buffer particle at height y."""

    z: float
    x_range: tuple[float, float]
    y_range: tuple[float, float]
    speed: float
    density: object  # callable: y [n] -> rho [n]
    layers: int = 3  # inflow_layers(h/dx)


def inflow_layers(smoothing_ratio: float) -> int:
    """Buffer layers upstream of the inlet: the kernel's support 2h = 2 smoothing_ratio dx and
    one more, so that the first fluid layer past the inlet sees a full kernel of buffer
    particles even while the newest layer is still being laid (3 at the paper's h = dx)."""
    return support_layers(smoothing_ratio) + 1


class BoundaryArrays(NamedTuple):
    """What the compiled step reads of an :class:`OpenBoundary` (:meth:`OpenBoundary.arrays`;
    ``present`` False: a run without one, the rest not read)."""

    present: bool
    lower: np.ndarray      # [3] the region
    upper: np.ndarray      # [3]
    h: float
    rho0: float
    buffer_z_min: float    # the inflow buffer's upstream end
    keep: np.ndarray       # [room] scratch: a particle survives the rules
    has_inflow: bool
    upstream: np.ndarray   # [1] the inflow buffer's most upstream layer, advanced per step
    inflow_speed: float
    dx: float              # the layers' spacing
    upstream_start: float  # a layer is due once upstream - dx reaches this


def no_boundary(lower, upper) -> BoundaryArrays:
    """:class:`BoundaryArrays` of a run without an open boundary (of the same types)."""
    return BoundaryArrays(False, np.asarray(lower, dtype=np.float64),
                          np.asarray(upper, dtype=np.float64), 0.0, 0.0, 0.0,
                          np.ones(1, dtype=np.bool_), False, np.zeros(1), 0.0, 0.0, 0.0)


class OpenBoundary:
    """Applies the free-boundary rules to a :class:`ParticleState` after every step."""

    def __init__(self, lower, upper, h: float, dx: float, rho0: float, particle_mass: float,
                 inflow: InflowSpec | None = None):
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.h = h
        self.dx = dx
        self.rho0 = rho0
        self.particle_mass = particle_mass
        self.inflow = inflow
        self.removed = 0
        self.added = 0
        self._keep = np.ones(0, dtype=np.bool_)  # per particle: survives this update
        if inflow is not None:
            xs = lattice_axis(*inflow.x_range, dx)
            ys = lattice_axis(*inflow.y_range, dx)
            gx, gy = np.meshgrid(xs, ys, indexing="ij")
            self._section = np.stack([gx.ravel(), gy.ravel()], axis=1)
            self.upstream_start = inflow.z - (inflow.layers - 0.5) * dx
            self.upstream_z = None  # z of the most upstream buffer layer

    def initial_buffer(self) -> dict[str, np.ndarray]:
        """The inflow buffer's particles at the start, as arrays for ParticleState.append."""
        if self.inflow is None:
            return {}
        zs = self.inflow.z - (np.arange(self.inflow.layers) + 0.5) * self.dx
        self.upstream_z = float(zs.min())
        return self._layers(zs)

    def _layers(self, zs) -> dict[str, np.ndarray]:
        sec = self._section
        pos = np.concatenate([np.column_stack([sec, np.full(len(sec), z)]) for z in zs])
        n = len(pos)
        vel = np.zeros((n, 3))
        vel[:, 2] = self.inflow.speed
        return dict(pos=pos, vel=vel, rho=np.asarray(self.inflow.density(pos[:, 1])),
                    mass=np.full(n, self.particle_mass), kind=np.full(n, GHOST, dtype=np.int8))

    def buffer_z_min(self) -> float:
        """Upstream end of the inflow buffer, where ghosts are kept (+inf: no inflow, so that
        no ghost upstream of the region is taken for the buffer's and kept beyond h)."""
        if self.inflow is None:
            return np.inf
        return self.inflow.z - (self.inflow.layers + 1) * self.dx

    def keep_buffer(self, n: int) -> np.ndarray:
        """The per-particle flags the rules write (``keep`` of :func:`apply_free_boundary`),
        room for at least n, grown geometrically."""
        if len(self._keep) < n:
            self._keep = np.ones(max(n, int(1.5 * len(self._keep))), dtype=np.bool_)
        return self._keep

    @property
    def feeding(self) -> bool:
        """Whether an inflow lays layers (it has one, and its buffer has been laid)."""
        return self.inflow is not None and self.upstream_z is not None

    def arrays(self, n: int, upstream: np.ndarray) -> BoundaryArrays:
        """The record the compiled step reads, for n particles; ``upstream`` [1] takes
        :attr:`upstream_z` (the step advances it there: the caller gives it back)."""
        feeding = self.feeding
        upstream[0] = self.upstream_z if feeding else 0.0
        return BoundaryArrays(True, self.lower, self.upper, float(self.h), float(self.rho0),
                              float(self.buffer_z_min()), self.keep_buffer(n), feeding,
                              upstream, float(self.inflow.speed) if feeding else 0.0,
                              float(self.dx), float(self.upstream_start) if feeding else 0.0)

    def checkpoint(self) -> dict:
        """Its counters and where the inflow buffer stands, for a checkpoint."""
        return {"removed": self.removed, "added": self.added, "upstream_z": self.upstream_z
                if self.inflow is not None else None}

    def restore(self, saved: dict) -> None:
        """Take a :meth:`checkpoint`."""
        self.removed, self.added = int(saved["removed"]), int(saved["added"])
        if self.inflow is not None:
            self.upstream_z = saved["upstream_z"]

    def update(self, state: ParticleState, dt: float) -> bool:
        """Convert, remove and feed particles; True when the particle set changed in a way
        that needs the stepper's work arrays refreshed (any conversion, removal or addition).
        The rules run compiled in one pass; removal compacts the state's buffers in place and
        a new inflow layer is written after the live particles, so nothing is reallocated
        until the buffers are full."""
        n = state.n
        keep = self.keep_buffer(n)[:n]
        converted, removed = apply_free_boundary(state.pos, state.kind, state.rho, self.lower,
                                                 self.upper, self.h, self.rho0,
                                                 self.buffer_z_min(), keep)
        changed = converted > 0
        if removed:
            self.removed += removed
            state.keep(keep)
            changed = True
        return self.feed(state, dt) or changed

    def feed(self, state: ParticleState, dt: float) -> bool:
        """Advance the inflow buffer by dt and lay a new layer upstream for every spacing it
        has travelled; True when a layer was added."""
        if self.inflow is None or self.upstream_z is None:
            return False
        self.upstream_z += self.inflow.speed * dt
        return self.lay_due_layers(state)

    def lay_due_layers(self, state: ParticleState) -> bool:
        """Lay a new layer upstream for every spacing the buffer has travelled since the last
        one (``upstream_z``, advanced by :meth:`feed` or by a caller's compiled step, which
        advances it the same way); True when a layer was added."""
        if self.inflow is None or self.upstream_z is None:
            return False
        new_layers = []
        while self.upstream_z - self.dx >= self.upstream_start - 1e-12:
            self.upstream_z -= self.dx
            new_layers.append(self.upstream_z)
        if not new_layers:
            return False
        fresh = self._layers(new_layers)
        self.added += len(fresh["pos"])
        state.append(**fresh)
        return True

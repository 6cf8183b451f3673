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

import numpy as np

from .neighbours import FLUID, GHOST
from .stepper import ParticleState


@dataclass
class InflowSpec:
    """Inlet plane z, cross-section x_range x y_range, speed along +z; ``density(y)`` gives the
    density of a buffer particle at height y."""

    z: float
    x_range: tuple[float, float]
    y_range: tuple[float, float]
    speed: float
    density: object  # callable: y [n] -> rho [n]
    layers: int = 3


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
        if inflow is not None:
            xs = inflow.x_range[0] + (np.arange(round((inflow.x_range[1] - inflow.x_range[0]) / dx)) + 0.5) * dx
            ys = inflow.y_range[0] + (np.arange(round((inflow.y_range[1] - inflow.y_range[0]) / dx)) + 0.5) * dx
            gx, gy = np.meshgrid(xs, ys, indexing="ij")
            self._section = np.stack([gx.ravel(), gy.ravel()], axis=1)
            self._upstream_start = inflow.z - (inflow.layers - 0.5) * dx
            self._upstream_z = None  # z of the most upstream buffer layer

    def initial_buffer(self) -> dict[str, np.ndarray]:
        """The inflow buffer's particles at the start, as arrays for ParticleState.append."""
        if self.inflow is None:
            return {}
        zs = self.inflow.z - (np.arange(self.inflow.layers) + 0.5) * self.dx
        self._upstream_z = float(zs.min())
        return self._layers(zs)

    def _layers(self, zs) -> dict[str, np.ndarray]:
        sec = self._section
        pos = np.concatenate([np.column_stack([sec, np.full(len(sec), z)]) for z in zs])
        n = len(pos)
        vel = np.zeros((n, 3))
        vel[:, 2] = self.inflow.speed
        return dict(pos=pos, vel=vel, rho=np.asarray(self.inflow.density(pos[:, 1])),
                    mass=np.full(n, self.particle_mass), kind=np.full(n, GHOST, dtype=np.int8))

    def update(self, state: ParticleState, dt: float) -> bool:
        """Convert, remove and feed particles; True when the particle set changed in a way
        that needs the stepper's work arrays refreshed (any conversion, removal or addition)."""
        pos, kind = state.pos, state.kind
        below = np.maximum(self.lower - pos, 0.0)
        above = np.maximum(pos - self.upper, 0.0)
        outside = np.maximum(below, above).max(axis=1)
        changed = False

        leaving = (kind == FLUID) & (outside > 0.0)
        if leaving.any():
            kind[leaving] = GHOST
            state.rho[leaving] = self.rho0
            changed = True
        back = (kind == GHOST) & (outside == 0.0)
        if back.any():
            kind[back] = FLUID
            changed = True

        gone = (kind == GHOST) & (outside > self.h)
        if self.inflow is not None:
            # the inflow buffer lies upstream of the inlet face; it is not outflow
            buffer_zone = ((pos[:, 2] >= self.inflow.z - (self.inflow.layers + 1) * self.dx)
                           & (pos[:, 2] < self.lower[2]) & (above.max(axis=1) == 0.0)
                           & (below[:, 0] == 0.0) & (below[:, 1] == 0.0))
            gone &= ~buffer_zone
        if gone.any():
            self.removed += int(gone.sum())
            state.keep(~gone)
            changed = True

        if self.inflow is not None and self._upstream_z is not None:
            self._upstream_z += self.inflow.speed * dt
            new_layers = []
            while self._upstream_z - self.dx >= self._upstream_start - 1e-12:
                self._upstream_z -= self.dx
                new_layers.append(self._upstream_z)
            if new_layers:
                fresh = self._layers(new_layers)
                self.added += len(fresh["pos"])
                state.append(**fresh)
                changed = True
        return changed

"""Contact between the board and the fixed walls (not in the paper).

Solids do not interact through SPH (paper §2C), so nothing in the fluid model stops a board that
reaches the bed from passing through it. A penalty contact does: each board particle closer than
one spacing d to a wall particle is pushed out along the line between them,

    f = k (d - r) n - c min(u . n, 0) n,    n = (x_board - x_wall)/r,  u its velocity,

a spring that only pushes and a damper that only resists approach. The walls never move, so
their cell grid is built once.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .rigid_body import resultant


@nb.njit(cache=True, nogil=True)
def _contact_forces(points, velocities, wall_sorted, cell_start, origin, cell, dims, reach, k, c,
                    out):
    nx, ny, nz = dims[0], dims[1], dims[2]
    touching = 0
    for p in range(points.shape[0]):
        fx = 0.0
        fy = 0.0
        fz = 0.0
        ix = int(math.floor((points[p, 0] - origin[0]) / cell))
        iy = int(math.floor((points[p, 1] - origin[1]) / cell))
        iz = int(math.floor((points[p, 2] - origin[2]) / cell))
        for jz in range(max(iz - 1, 0), min(iz + 2, nz)):
            for jy in range(max(iy - 1, 0), min(iy + 2, ny)):
                for jx in range(max(ix - 1, 0), min(ix + 2, nx)):
                    c_id = (jz * ny + jy) * nx + jx
                    for t in range(cell_start[c_id], cell_start[c_id + 1]):
                        dx = points[p, 0] - wall_sorted[t, 0]
                        dy = points[p, 1] - wall_sorted[t, 1]
                        dz = points[p, 2] - wall_sorted[t, 2]
                        r = math.sqrt(dx * dx + dy * dy + dz * dz)
                        if r < reach and r > 0.0:
                            nx_, ny_, nz_ = dx / r, dy / r, dz / r
                            un = (velocities[p, 0] * nx_ + velocities[p, 1] * ny_
                                  + velocities[p, 2] * nz_)
                            f = k * (reach - r) - c * min(un, 0.0)
                            fx += f * nx_
                            fy += f * ny_
                            fz += f * nz_
                            touching += 1
        out[p, 0] = fx
        out[p, 1] = fy
        out[p, 2] = fz
    return touching


@nb.njit(cache=True, nogil=True)
def contact_resultant(pos, vel, index, center, wall_sorted, cell_start, origin, cell, dims,
                       reach, k, c, out):
    """The contact forces of the particles ``index`` summed into a force and a torque about
    ``center`` (out[:3], out[3:]); the number of touching pairs."""
    points = np.empty((len(index), 3))
    velocities = np.empty((len(index), 3))
    for q in range(len(index)):
        for d in range(3):
            points[q, d] = pos[index[q], d]
            velocities[q, d] = vel[index[q], d]
    forces = np.zeros((len(index), 3))
    touching = _contact_forces(points, velocities, wall_sorted, cell_start, origin, cell, dims,
                               reach, k, c, forces)
    resultant(forces, np.zeros(0), 1.0, np.arange(len(index)), points, center, out)
    return touching


class WallContact:
    """Penalty contact of moving points against a fixed set of wall particles."""

    def __init__(self, walls: np.ndarray, spacing: float, stiffness: float, damping: float):
        self.reach = spacing
        self.k = stiffness
        self.c = damping
        walls = np.asarray(walls, dtype=np.float64).reshape(-1, 3)
        if len(walls) == 0:
            walls = np.full((1, 3), 1e9)
        self.origin = walls.min(axis=0) - spacing
        extent = walls.max(axis=0) + spacing - self.origin
        self.dims = np.maximum(np.ceil(extent / spacing).astype(np.int64), 1)
        idx = np.floor((walls - self.origin) / spacing).astype(np.int64)
        cells = (idx[:, 2] * self.dims[1] + idx[:, 1]) * self.dims[0] + idx[:, 0]
        order = np.argsort(cells, kind="stable")
        self.sorted = np.ascontiguousarray(walls[order])
        counts = np.bincount(cells, minlength=int(np.prod(self.dims)))
        self.cell_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)

    def forces(self, points: np.ndarray, velocities: np.ndarray) -> tuple[np.ndarray, int]:
        """Contact force on each point [n, 3] and the number of touching pairs."""
        out = np.zeros_like(points)
        touching = _contact_forces(np.ascontiguousarray(points), np.ascontiguousarray(velocities),
                                   self.sorted, self.cell_start, self.origin, self.reach,
                                   self.dims, self.reach, self.k, self.c, out)
        return out, touching

    def resultant(self, pos: np.ndarray, vel: np.ndarray, index: np.ndarray,
                  center: np.ndarray) -> tuple[np.ndarray, int]:
        """Contact force and torque about ``center`` on the particles ``index`` of ``pos`` and
        ``vel`` ([6]: force, torque) and the number of touching pairs, in one compiled pass."""
        out = np.zeros(6)
        touching = contact_resultant(pos, vel, index, center, self.sorted, self.cell_start,
                                      self.origin, self.reach, self.dims, self.reach, self.k,
                                      self.c, out)
        return out, touching

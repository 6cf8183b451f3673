"""Build the particle arrays that a scene names, and nothing else.

Particles sit at the centres of a cubic grid of spacing dx = h / ``physics.smoothing_ratio``
(the paper's dx = h), so a block from ``min`` to ``max`` holds round((max - min)/dx) particles
along each axis and its faces lie half a spacing outside the outermost particles. Every particle
has the mass m = rho0 dx^3 (0.008 kg at the paper's h = dx = 0.02 m).
"""

from __future__ import annotations

import numpy as np

from ..physics import fluid as fluid_eqs
from ..physics.neighbours import NeighbourGrid
from ..physics.particles import (
    BODY,
    FLUID,
    KIND_NAMES,
    WALL,
    ParticleState,
    face_axis,
    lattice,
    lattice_axis,
    support_layers,
)
from ..physics.rigid_body import quat_from_axis_angle, quat_to_matrix
from .schema import SceneConfig, Wall


def fluid_constants(config: SceneConfig) -> fluid_eqs.FluidConstants:
    """The fluid model's constants as the kernels take them, from ``physics.*``: Tait's
    B = c^2 rho0 / gamma (paper Eq. 12), the diffusion's code, the shift's limit in metres."""
    ph = config.physics
    return fluid_eqs.FluidConstants(
        h=float(ph.h), rho0=float(ph.rho0), c=float(ph.sound_speed),
        b=float(ph.sound_speed**2 * ph.rho0 / ph.gamma), gamma=float(ph.gamma),
        gravity=tuple(float(g) for g in ph.gravity), alpha=float(ph.viscosity_alpha),
        beta=float(ph.viscosity_beta), wall_viscosity=float(ph.wall_viscosity),
        diffusion=fluid_eqs.DIFFUSION_CODES[ph.density_diffusion], delta=float(ph.delta),
        shifting=float(ph.shifting), shift_limit=float(SHIFT_LIMIT * ph.dx),
        scheme=fluid_eqs.SCHEME_CODES[ph.scheme])


SHIFT_LIMIT = 0.1  # the largest particle shift of a step, in dx (DualSPHysics' recommendation)


def ramp_surface(wall: Wall, z: np.ndarray) -> np.ndarray:
    """Height of a ramp's surface: flat at max.y, rising at ``slope`` from z = rise_start to
    z = rise_end, flat after."""
    run = np.clip(z - wall.rise_start, 0.0, max(wall.rise_end - wall.rise_start, 0.0))
    return wall.max[1] + np.tan(wall.slope) * run


def wall_layers(wall: Wall, smoothing_ratio: float) -> int:
    """Layers of boundary particles a wall gets: its ``layers``, and at least enough to fill
    the kernel's support 2h = 2 smoothing_ratio dx below the fluid (a fluid particle at the
    wall then sees a full kernel of wall particles, which the boundary pressure needs)."""
    return max(wall.layers, support_layers(smoothing_ratio))


def wall_points(wall: Wall, dx: float, smoothing_ratio: float = 1.0) -> np.ndarray:
    """Boundary particles of one wall: :func:`wall_layers` layers outside the inner box, a full
    slab or solid, or a ramp bed that many layers thick under its surface. Grid points are those
    of the fluid lattice (centres at (k + 1/2) dx), so flat beds sit exactly one spacing below
    the first fluid layer."""
    layers = wall_layers(wall, smoothing_ratio)
    lo = np.asarray(wall.min, dtype=np.float64)
    hi = np.asarray(wall.max, dtype=np.float64)
    if wall.kind == "slab":
        return lattice(lo, hi, dx)
    if wall.kind == "solid":
        return lattice(lo, hi, dx, axis=face_axis)
    if wall.kind == "ramp":
        # Each column of the fluid lattice's (x, z) gets ``layers`` particles hung from the
        # ramp's surface at depths (k + 1/2) dx: on the flat parts these are the lattice points
        # themselves, and on the slope the bed stays smooth. (Lattice points cut at the
        # surface would make a staircase of dx-high steps, one every dx / tan(slope) along the
        # flow, and each step costs the sheet running over it head.)
        xs, zs = lattice_axis(lo[0], hi[0], dx), lattice_axis(lo[2], hi[2], dx)
        depths = (np.arange(layers) + 0.5) * dx
        x, z, depth = (a.ravel() for a in np.meshgrid(xs, zs, depths, indexing="ij"))
        return np.stack([x, ramp_surface(wall, z) - depth, z], axis=1)
    outer_lo, outer_hi = shell_box(wall, dx, smoothing_ratio)
    pts = lattice(outer_lo, outer_hi, dx, axis=face_axis)
    inside = np.all((pts > lo) & (pts < hi), axis=1)
    return pts[~inside]


def shell_box(wall: Wall, dx: float, smoothing_ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """The outer box of a tank's or box's walls: the inner box grown by :func:`wall_layers`
    spacings on every side, a tank's open top left at its rim (the side walls end there)."""
    pad = wall_layers(wall, smoothing_ratio) * dx
    outer_lo = np.asarray(wall.min, dtype=np.float64) - pad
    outer_hi = np.asarray(wall.max, dtype=np.float64) + pad
    if wall.kind == "tank":
        outer_hi[1] = wall.max[1]  # open top: the side walls end at the rim
    return outer_lo, outer_hi


def hydrostatic_density(depth: np.ndarray, config: SceneConfig) -> np.ndarray:
    """rho = rho0 (1 + rho0 |g| depth / B)^(1/gamma): the Tait EOS inverted for
    p = rho0 |g| depth."""
    ph = config.physics
    g = float(np.linalg.norm(ph.gravity))
    b = ph.sound_speed**2 * ph.rho0 / ph.gamma
    return ph.rho0 * (1.0 + ph.rho0 * g * np.maximum(depth, 0.0) / b) ** (1.0 / ph.gamma)


def board_points(config: SceneConfig) -> np.ndarray:
    """Body-frame positions of the board's particles: a box of the board's size on the grid,
    bent by its rocker (:func:`rocker_lift`), centred on the particles' centroid."""
    points = _board_lattice(config)
    if config.board.rocker > 0:
        points[:, 1] += rocker_lift(config, points[:, 2]) - rocker_centring(config)
    return points


def _board_lattice(config: SceneConfig) -> np.ndarray:
    """The board's box of ``board.size`` on the lattice, unbent, about its centre."""
    half = 0.5 * np.asarray(config.board.size, dtype=np.float64)
    return lattice(-half, half, config.physics.dx)


def rocker_centring(config: SceneConfig) -> float:
    """The mean rocker lift over the board's particles, which :func:`board_points` takes off
    every lift so that the body frame's origin stays at the particles' centroid."""
    return float(rocker_lift(config, _board_lattice(config)[:, 2]).mean())


def rocker_lift(config: SceneConfig, z) -> np.ndarray:
    """How far the board is raised at body-frame z: rocker (2 z / length)^2, the ends lifted by
    ``board.rocker`` above the middle, as on a surfboard, so that the tail meets the sheet with
    a slope rather than its blunt end."""
    length = float(config.board.size[2])
    return config.board.rocker * (2.0 * np.asarray(z, dtype=np.float64) / length) ** 2


def board_extent(config: SceneConfig) -> np.ndarray:
    """The box the board's particles fill: whole spacings, as the lattice rounds the size."""
    dx = config.physics.dx
    return np.round(np.asarray(config.board.size) / dx) * dx


def contact_points(config: SceneConfig) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame nose (-z, upstream) and tail (+z) contact points on the board's top surface
    (raised by the rocker there, in the particles' frame)."""
    w, top, length = 0.5 * board_extent(config)
    inset = config.surfer.contact_inset if config.surfer else 0.0
    if config.board.rocker > 0:
        shift = rocker_centring(config)
        top_nose = top + float(rocker_lift(config, -length + inset)) - shift
        top_tail = top + float(rocker_lift(config, length - inset)) - shift
    else:
        top_nose = top_tail = top
    return (np.array([0.0, top_nose, -length + inset]), np.array([0.0, top_tail, length - inset]))


def board_orientation(config: SceneConfig) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the initial pitch: a rotation about +x by ``-pitch``, so
    that a negative pitch lifts the nose (the -z end, upstream)."""
    return quat_from_axis_angle([1.0, 0.0, 0.0], -config.board.pitch)


def inside_wall(wall: Wall, pts: np.ndarray, smoothing_ratio: float, dx: float,
                reach: float = 0.0) -> np.ndarray:
    """Mask of the points closer than ``reach`` to a wall's solid, or inside it: a slab's or
    solid's box; a tank's or box's walls (between the inner box and the outer one
    :func:`wall_layers` spacings away, a tank open above its rim); under a ramp's surface over
    its footprint in x and z. Boxes grow by ``reach`` along each axis, a ramp's surface rises
    by it."""
    lo = np.asarray(wall.min, dtype=np.float64)
    hi = np.asarray(wall.max, dtype=np.float64)
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    if wall.kind in ("slab", "solid"):
        return np.all((pts > lo - reach) & (pts < hi + reach), axis=1)
    if wall.kind == "ramp":
        over = (x > lo[0] - reach) & (x < hi[0] + reach) & (z > lo[2] - reach) & (
            z < hi[2] + reach)
        return over & (y < ramp_surface(wall, z) + reach)
    outer_lo, outer_hi = shell_box(wall, dx, smoothing_ratio)
    in_outer = np.all((pts > outer_lo - reach) & (pts < outer_hi + reach), axis=1)
    in_inner = np.all((pts >= lo + reach) & (pts <= hi - reach), axis=1)
    return in_outer & ~in_inner


def inside_board(config: SceneConfig, pts: np.ndarray, reach: float = 0.0) -> np.ndarray:
    """Mask of the points closer than ``reach`` to the board at its start, or inside it: the
    box of ``board.size`` about its centre, turned by its pitch and bent by its rocker as
    :func:`board_points` lays it, grown by ``reach`` along each of its axes."""
    if config.board is None:
        return np.zeros(len(pts), dtype=bool)
    rotation = quat_to_matrix(board_orientation(config))
    local = (pts - np.asarray(config.board.center)) @ rotation  # world -> body frame
    half = 0.5 * np.asarray(config.board.size, dtype=np.float64)
    if config.board.rocker > 0:
        # board_points raises each particle by its rocker lift less the lifts' mean
        local[:, 1] -= rocker_lift(config, local[:, 2]) - rocker_centring(config)
    return np.all(np.abs(local) < half + reach, axis=1)


# A fluid particle is left out where its centre lies inside a solid or on its surface (a
# lattice that does not divide a block evenly runs past the block's far face by up to dx/2, and
# can put a layer exactly on a wall's face); within 3/4 dx of a solid's particles the
# proximity rule of build_particles takes it as well.
ON_THE_SURFACE = 1e-6  # in spacings


def solids_of(config: SceneConfig) -> list[tuple[str, object]]:
    """Every solid a fluid block may overlap, named as a key of the scene: ("walls.K (kind)",
    a function of points giving the mask of those inside it or on its surface), the board
    last."""
    ph = config.physics
    reach = ON_THE_SURFACE * ph.dx
    out = [(f"walls.{k} ({wall.kind})",
            lambda pts, wall=wall: inside_wall(wall, pts, ph.smoothing_ratio, ph.dx, reach))
           for k, wall in enumerate(config.walls)]
    if config.board is not None:
        out.append(("board", lambda pts: inside_board(config, pts, reach)))
    return out


def fluid_inside_solids(config: SceneConfig) -> list[tuple[int, str, int, int]]:
    """Where a fluid block overlaps a solid: (block index, solid's name, how many of the
    block's lattice points it takes, the block's points), one entry per overlap."""
    out = []
    solids = solids_of(config)
    for b, block in enumerate(config.fluid):
        pts = lattice(block.min, block.max, config.physics.dx)
        for name, inside in solids:
            n = int(inside(pts).sum())
            if n:
                out.append((b, name, n, len(pts)))
    return out


def build_particles(config: SceneConfig) -> ParticleState:
    """Fluid blocks, walls and the board, as one :class:`ParticleState`. Fluid is left out
    where it lies inside a solid or on its surface (:func:`solids_of`: under a ramp's surface,
    in a wall's slab, in the board) and where it comes closer than 3/4 of a spacing to a wall or
    board particle, whatever the lattice and the smoothing ratio."""
    dx = config.physics.dx
    rho0 = config.physics.rho0
    solids = solids_of(config)
    pos_parts, vel_parts, rho_parts, kind_parts = [], [], [], []
    for block in config.fluid:
        pts = lattice(block.min, block.max, dx)
        inside = np.zeros(len(pts), dtype=bool)
        for _, in_solid in solids:
            inside |= in_solid(pts)
        pts = pts[~inside]
        pos_parts.append(pts)
        vel_parts.append(np.tile(np.asarray(block.velocity, dtype=np.float64), (len(pts), 1)))
        if block.hydrostatic:
            rho_parts.append(hydrostatic_density(block.max[1] - pts[:, 1], config))
        else:
            rho_parts.append(np.full(len(pts), rho0))
        kind_parts.append(np.full(len(pts), FLUID, dtype=np.int8))
    for wall in config.walls:
        pts = wall_points(wall, dx, config.physics.smoothing_ratio)
        pos_parts.append(pts)
        vel_parts.append(np.zeros_like(pts))
        # walls take their pressure from the fluid every step (boundary_pressure)
        rho_parts.append(np.full(len(pts), rho0))
        kind_parts.append(np.full(len(pts), WALL, dtype=np.int8))
    local_parts = [np.zeros_like(p) for p in pos_parts]
    if config.board is not None:
        local = board_points(config)
        rotation = quat_to_matrix(board_orientation(config))
        world = np.asarray(config.board.center) + local @ rotation.T
        pos_parts.append(world)
        vel_parts.append(np.zeros_like(world))
        rho_parts.append(np.full(len(world), rho0))
        kind_parts.append(np.full(len(world), BODY, dtype=np.int8))
        local_parts.append(local)
    if not pos_parts:
        pos = np.zeros((0, 3))
        return ParticleState(pos, pos.copy(), np.zeros(0), np.zeros(0), np.zeros(0, np.int8),
                             np.zeros(0, np.int64), pos.copy())
    pos = np.concatenate(pos_parts)
    kind = np.concatenate(kind_parts)
    keep = ~_overlapping_fluid(pos, kind, 0.75 * dx)
    n = int(keep.sum())
    return ParticleState(
        pos=np.ascontiguousarray(pos[keep]),
        vel=np.ascontiguousarray(np.concatenate(vel_parts)[keep]),
        rho=np.concatenate(rho_parts)[keep],
        mass=np.full(n, rho0 * dx**3),
        kind=kind[keep],
        ids=np.arange(n, dtype=np.int64),
        local=np.ascontiguousarray(np.concatenate(local_parts)[keep]),
    )


def _overlapping_fluid(pos: np.ndarray, kind: np.ndarray, distance: float) -> np.ndarray:
    """Mask of fluid particles closer than ``distance`` (< 2h) to a non-fluid particle, from the
    pair list of the neighbour search (which lists only pairs involving fluid)."""
    out = np.zeros(len(pos), dtype=bool)
    if not (kind != FLUID).any() or not (kind == FLUID).any():
        return out
    grid = NeighbourGrid(pos.min(axis=0), pos.max(axis=0), distance / 1.5, len(pos))
    grid.build(pos, kind)
    listed = np.arange(grid.pairs.shape[1])[None, :] < grid.count[:, None]
    i = grid.order[np.nonzero(listed)[0]]
    j = grid.pairs[listed]
    close = ((pos[i] - pos[j]) ** 2).sum(axis=1) < distance**2
    mixed = close & ((kind[i] == FLUID) != (kind[j] == FLUID))
    fluid_end = np.where(kind[i[mixed]] == FLUID, i[mixed], j[mixed])
    out[fluid_end] = True
    return out


def count_particles(state: ParticleState) -> dict[str, int]:
    """Particle counts by kind."""
    counts = {name: int((state.kind == code).sum()) for code, name in KIND_NAMES.items()}
    counts["total"] = state.n
    return counts

"""Build the particle arrays that a scene names, and nothing else.

Particles sit at the centres of a cubic grid of spacing dx = h (the paper's h/dx = 1), so a block
from ``min`` to ``max`` holds round((max - min)/dx) particles along each axis and its faces lie
half a spacing outside the outermost particles. Every particle has the mass m = rho0 dx^3
(0.008 kg at the paper's h = 0.02 m).
"""

from __future__ import annotations

import numpy as np

from ..physics import fluid as fluid_eqs
from ..physics.neighbours import FLUID, WALL
from ..physics.stepper import FluidParameters, ParticleState
from .schema import FluidBlock, SceneConfig, Wall


def fluid_parameters(config: SceneConfig) -> FluidParameters:
    ph = config.physics
    return FluidParameters(
        h=ph.h, rho0=ph.rho0, sound_speed=ph.sound_speed, gamma=ph.gamma,
        gravity=np.asarray(ph.gravity, dtype=np.float64),
        viscosity_alpha=ph.viscosity_alpha, viscosity_beta=ph.viscosity_beta,
        diffusion=fluid_eqs.DIFFUSION_CODES[ph.density_diffusion], delta=ph.delta,
    )


def _axis(lo: float, hi: float, dx: float) -> np.ndarray:
    n = max(int(round((hi - lo) / dx)), 0)
    return lo + (np.arange(n) + 0.5) * dx


def lattice(lo, hi, dx: float) -> np.ndarray:
    """Cell centres of a grid of spacing dx filling the box lo..hi, as [n, 3]."""
    axes = [_axis(lo[d], hi[d], dx) for d in range(3)]
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grid], axis=1)


def fluid_block_points(block: FluidBlock, dx: float) -> np.ndarray:
    return lattice(block.min, block.max, dx)


def wall_points(wall: Wall, dx: float) -> np.ndarray:
    """Boundary particles of one wall: ``layers`` layers outside the inner box (or a full slab)."""
    lo = np.asarray(wall.min, dtype=np.float64)
    hi = np.asarray(wall.max, dtype=np.float64)
    if wall.kind == "slab":
        return lattice(lo, hi, dx)
    pad = wall.layers * dx
    outer_hi = hi + pad
    if wall.kind == "tank":
        outer_hi[1] = hi[1]  # open top: the side walls end at the rim
    pts = lattice(lo - pad, outer_hi, dx)
    inside = np.all((pts > lo) & (pts < hi), axis=1)
    return pts[~inside]


def hydrostatic_density(depth: np.ndarray, config: SceneConfig) -> np.ndarray:
    """rho = rho0 (1 + rho0 |g| depth / B)^(1/gamma): the Tait EOS inverted for p = rho0 |g| depth."""
    ph = config.physics
    g = float(np.linalg.norm(ph.gravity))
    b = ph.sound_speed**2 * ph.rho0 / ph.gamma
    return ph.rho0 * (1.0 + ph.rho0 * g * np.maximum(depth, 0.0) / b) ** (1.0 / ph.gamma)


def build_particles(config: SceneConfig) -> ParticleState:
    """Fluid blocks then walls, as one :class:`ParticleState`."""
    dx = config.physics.h
    rho0 = config.physics.rho0
    pos_parts, vel_parts, rho_parts, kind_parts = [], [], [], []
    for block in config.fluid:
        pts = fluid_block_points(block, dx)
        pos_parts.append(pts)
        vel_parts.append(np.tile(np.asarray(block.velocity, dtype=np.float64), (len(pts), 1)))
        if block.hydrostatic:
            rho_parts.append(hydrostatic_density(block.max[1] - pts[:, 1], config))
        else:
            rho_parts.append(np.full(len(pts), rho0))
        kind_parts.append(np.full(len(pts), FLUID, dtype=np.int8))
    for wall in config.walls:
        pts = wall_points(wall, dx)
        pos_parts.append(pts)
        vel_parts.append(np.zeros_like(pts))
        rho_parts.append(_wall_density(pts, config))
        kind_parts.append(np.full(len(pts), WALL, dtype=np.int8))
    if not pos_parts:
        pos = np.zeros((0, 3))
        return ParticleState(pos, pos.copy(), np.zeros(0), np.zeros(0), np.zeros(0, np.int8),
                             np.zeros(0, np.int64))
    pos = np.concatenate(pos_parts)
    n = len(pos)
    return ParticleState(
        pos=np.ascontiguousarray(pos),
        vel=np.ascontiguousarray(np.concatenate(vel_parts)),
        rho=np.concatenate(rho_parts),
        mass=np.full(n, rho0 * dx**3),
        kind=np.concatenate(kind_parts),
        ids=np.arange(n, dtype=np.int64),
    )


def _wall_density(pts: np.ndarray, config: SceneConfig) -> np.ndarray:
    """Walls under a hydrostatic block start at the pressure of the water above them, so the
    bed carries the column from the first step instead of being pushed in; elsewhere rho0.
    (Assumes gravity along -y, as every bundled scene has.)"""
    depth = np.zeros(len(pts))
    reach = 2.0 * config.physics.h
    for block in config.fluid:
        if not block.hydrostatic:
            continue
        under = ((pts[:, 0] > block.min[0] - reach) & (pts[:, 0] < block.max[0] + reach)
                 & (pts[:, 2] > block.min[2] - reach) & (pts[:, 2] < block.max[2] + reach))
        depth = np.where(under, np.maximum(depth, block.max[1] - pts[:, 1]), depth)
    return hydrostatic_density(depth, config)


def count_particles(config: SceneConfig) -> dict[str, int]:
    """Particle counts by kind, without building the state."""
    dx = config.physics.h
    fluid_n = sum(len(fluid_block_points(b, dx)) for b in config.fluid)
    wall_n = sum(len(wall_points(w, dx)) for w in config.walls)
    return {"fluid": fluid_n, "wall": wall_n, "total": fluid_n + wall_n}

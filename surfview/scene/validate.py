"""Refusals that span sections of a scene: one place writes each, and both the run
(:class:`surfview.simulation.simulation.Simulation`) and ``surfview check`` ask it.

Each check looks at the typed configuration only (before a particle is built) or at the built
particles, and returns the problems it finds as messages naming the key, the value and what
would do.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..physics.particles import FLUID, ParticleState
from .schema import SceneConfig


def _no_fluid(config: SceneConfig) -> str | None:
    if not config.fluid:
        return "fluid = []: the scene has no fluid; add at least one block under 'fluid'"
    return None


def _inflow_without_outlet(config: SceneConfig) -> str | None:
    if config.inflow is not None and config.free_boundary is None:
        return "inflow needs a free_boundary section: the water it feeds must be able to leave"
    return None


def _board_parts_without_board(config: SceneConfig) -> str | None:
    if config.board is None:
        for name in ("surfer", "controller"):
            if getattr(config, name) is not None:
                return f"{name} needs a board section to act on"
    return None


def _controller_without_surfer(config: SceneConfig) -> str | None:
    if config.controller is not None and config.surfer is None:
        return "controller acts through the surfer's weight: add a surfer section"
    return None


def _empty_board(config: SceneConfig) -> str | None:
    # counted from the lattice's rule (round(side/dx) particles a side), not built: a scene too
    # large for the machine must be refused before anything of its size exists
    dx = config.physics.dx
    if config.board is not None and any(int(round(side / dx)) < 1
                                        for side in config.board.size):
        return (f"board.size = {list(config.board.size)}: the board has no particles at the "
                f"spacing dx = physics.h / physics.smoothing_ratio = {dx:g} m; make each side "
                f"at least {dx:g} m")
    return None


def _cpu_only_on_cuda(config: SceneConfig) -> str | None:
    ph = config.physics
    if ph.backend != "cuda":
        return None
    if ph.scheme == "riemann":
        return ("physics.scheme = riemann runs on the cpu backend only (the cuda step has "
                "no Riemann solver); use physics.scheme = monaghan, or physics.backend = cpu")
    if ph.density_diffusion == "antuono":
        return ("physics.density_diffusion = antuono runs on the cpu backend only (its "
                "renormalised density gradient is a pass the cuda step does not have); use "
                "physics.density_diffusion = fourtakas, or physics.backend = cpu")
    if ph.shifting > 0.0:
        return (f"physics.shifting = {ph.shifting:g} runs on the cpu backend only (the cuda "
                "step has no shifting pass); set physics.shifting = 0, or physics.backend = cpu")
    return None


SCENE_CHECKS = (_no_fluid, _inflow_without_outlet, _board_parts_without_board,
                _controller_without_surfer, _empty_board, _cpu_only_on_cuda)


def scene_problems(config: SceneConfig) -> list[str]:
    """What makes the scene impossible to build, from its configuration alone."""
    return [p for p in (check(config) for check in SCENE_CHECKS) if p]


NO_FLUID_LEFT = ("fluid: every block of fluid lies inside a wall or the board; the scene has no "
                 "fluid to run")


def particle_problems(config: SceneConfig, state: ParticleState) -> list[str]:
    """What makes the built particles impossible to run: no fluid left once the walls took
    their room, particles outside the domain."""
    problems = []
    if not (state.kind == FLUID).any():
        problems.append(NO_FLUID_LEFT)
    lower, upper = np.asarray(config.domain.min), np.asarray(config.domain.max)
    outside = ~np.all((state.pos >= lower) & (state.pos <= upper), axis=1)
    if outside.any():
        lo, hi = state.pos.min(axis=0), state.pos.max(axis=0)
        problems.append(
            f"domain.min = {list(config.domain.min)}, domain.max = {list(config.domain.max)}: "
            f"{int(outside.sum())} particle(s) of the scene start outside; the particles span "
            f"{np.round(lo, 3).tolist()} .. {np.round(hi, 3).tolist()}, so the domain must "
            f"contain that box")
    return problems


def fluid_overlap_notes(config: SceneConfig) -> list[str]:
    """One line per fluid block that overlaps a solid, saying how many of its particles the
    build leaves out there (a block is a box: over a ramp it fills the bed too)."""
    from .build import fluid_inside_solids

    return [f"note: fluid.{block} overlaps {solid}: {inside:,} of its {total:,} lattice points lie "
            f"inside it and are left out"
            for block, solid, inside, total in fluid_inside_solids(config)]


def refuse(problems: list[str]) -> None:
    """Raise the first problem as a :class:`ConfigError` (the command line prints one line)."""
    if problems:
        raise ConfigError(problems[0])

"""Time-step limits of explicit WCSPH, checked before a run and used by the adaptive step.

    Courant (acoustic):  dt <= C h / (c + u_max)                 (Monaghan 1992)
    force:               dt <= 0.25 sqrt(h / a_max)              (Monaghan 1989)
    viscous:             dt <= 0.125 h^2 / nu,  nu = alpha h c / 10  (Monaghan 2005, 3-D
                                                 equivalent viscosity of the artificial term)

C is ``time.cfl``. Before the run u_max and a_max are not known; they are estimated from the
scene: u_max is the largest of the initial speeds and the free-fall speed sqrt(2 |g| H) over the
height H of the particles, a_max is |g|. During an adaptive run the measured maxima of the last
step replace the estimates.

The default C = 0.6 is above the 0.2-0.4 usually quoted because the paper's h is the particle
spacing (h/dx = 1), where most codes use h = 1.2-1.3 dx: in their units the paper's
dt = 0.0005 s is a Courant number of about 0.4. C = 0.6 admits the paper's dt and keeps more than
a factor 2 of margin below where the semi-implicit Euler of :mod:`surfview.physics.stepper` was
measured to diverge on the dam break (docs/stability.md, with the command that measures it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..scene.schema import SceneConfig, Stepping


class UnstableTimeStep(ValueError):
    """A fixed time step above a stability limit, refused before the run."""


@dataclass
class StepLimits:
    """The three limits [s] and the speeds they were computed from."""

    courant: float
    force: float
    viscous: float
    u_max: float
    a_max: float

    @property
    def binding(self) -> tuple[str, float]:
        """The name and value of the smallest limit."""
        name = min(("courant", "force", "viscous"), key=lambda k: getattr(self, k))
        return name, getattr(self, name)

    def as_dict(self) -> dict:
        name, value = self.binding
        return dict(courant_s=self.courant, force_s=self.force, viscous_s=self.viscous,
                    u_max_estimate=self.u_max, a_max_estimate=self.a_max,
                    binding=name, binding_s=value)


def limits(h: float, c: float, alpha: float, cfl: float, u_max: float, a_max: float) -> StepLimits:
    courant = cfl * h / (c + u_max)
    force = 0.25 * math.sqrt(h / a_max) if a_max > 0 else math.inf
    nu = alpha * h * c / 10.0
    viscous = 0.125 * h * h / nu if nu > 0 else math.inf
    return StepLimits(courant, force, viscous, u_max, a_max)


def estimate_limits(config: SceneConfig, pos: np.ndarray, vel: np.ndarray,
                    fluid: np.ndarray) -> StepLimits:
    """Limits from the scene before the run starts (see the module docstring for the estimates)."""
    ph = config.physics
    g = float(np.linalg.norm(ph.gravity))
    u0 = float(np.sqrt((vel[fluid] ** 2).sum(axis=1)).max()) if fluid.any() else 0.0
    if fluid.any():
        height = float(pos[fluid, 1].max() - pos[:, 1].min())
        u_fall = math.sqrt(2.0 * g * max(height, 0.0))
    else:
        u_fall = 0.0
    return limits(ph.h, ph.sound_speed, ph.viscosity_alpha, config.time.cfl,
                  u_max=max(u0, u_fall), a_max=max(g, 1e-12))


def check_fixed_step(config: SceneConfig, lim: StepLimits) -> None:
    """Refuse a fixed dt above the binding limit unless ``time.allow_unstable`` says otherwise."""
    if config.time.stepping != Stepping.FIXED or config.time.allow_unstable:
        return
    name, value = lim.binding
    dt = config.time.dt
    if dt > value:
        safe = float(f"{0.9 * value:.2g}")
        raise UnstableTimeStep(
            f"time.dt = {dt:g} s exceeds the {name} limit of {value:.3g} s "
            f"(u_max ~ {lim.u_max:.2f} m/s, c = {config.physics.sound_speed:g} m/s, "
            f"time.cfl = {config.time.cfl:g}); use time.dt={safe:g} or below, "
            f"time.stepping=adaptive, or --allow-unstable to run it anyway"
        )


def adaptive_step(config: SceneConfig, u_max: float, a_max: float) -> float:
    """The adaptive dt for the next step from the maxima measured in the last one."""
    ph = config.physics
    lim = limits(ph.h, ph.sound_speed, ph.viscosity_alpha, config.time.cfl, u_max, a_max)
    return lim.binding[1]

"""Named sets of overrides a user picks by one word (``--preset``), the same for ``surfview
run``, ``config``, ``check`` and ``serve``, so that what the viewer steps can be reproduced
headless exactly.

``live`` is the viewer's preview, chosen from the study of error against run time on ``surf``
(docs/resolution.md). A preset's figures are what that study measured, quoted by the viewer's
panel beside the real-time factor it measures itself.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from ..errors import ConfigError
from .loader import as_overrides


@dataclass(frozen=True)
class Preset:
    name: str
    summary: str                      # one line: what it is for
    # dotted key: value, applied before the user's own overrides (read-only)
    overrides: Mapping = field(default_factory=lambda: MappingProxyType({}))


@dataclass(frozen=True)
class Measured:
    """What docs/resolution.md measured on ``surf`` at one resolution: sigma = 10, the five
    targets of Table 1, 10 s each (``sweeps/resolution-surf.yaml``, and the preset's own
    sweep)."""

    h: float
    sound_speed: float
    error: float            # mean |Z - Z~| over the runs that held their board [m]
    error_settled: float    # mean |Z - Z~| from t = 3 s on, over the runs that reached it [m]
    lost: int               # boards lost of the five
    realtime: float         # simulated seconds per wall second, headless on 2 threads


# docs/resolution.md: sweeps/resolution-surf.yaml and sweeps/live-preset.yaml, the times from
# studies/resolution_timing.py on one 2-core machine
SURF_STUDY: tuple[Measured, ...] = (
    Measured(0.04, 20.0, 0.0875, 0.0885, 3, 2.2),
    Measured(0.035, 15.0, 0.0399, 0.0340, 1, 1.7),
    Measured(0.03, 20.0, 0.0421, 0.0403, 1, 0.85),
    Measured(0.025, 20.0, 0.0150, 0.0090, 2, 0.45),
    Measured(0.02, 20.0, 0.0176, 0.0100, 0, 0.15),
    Measured(0.0167, 20.0, 0.0329, 0.0273, 1, 0.086),
)
SCENE_H = 0.02  # surf's own h, the paper's


PRESETS = {
    "scene": Preset("scene", "the scene as written (its own h)"),
    # The study (docs/resolution.md) found no resolution both live on 2 cores and within 1.5x
    # of the paper's h: h = 0.04 m (2.2x real time) loses 3 of the 5 boards, h = 0.03 m holds 4
    # at 0.85x. A sound speed of 15 m/s (6x the sheet's 2.5 m/s: density varies by about
    # (2.5/15)^2 = 2.8 %) lets h = 0.035 m step 1.1 ms at the scene's Courant number: 1.7x
    # real time, 4 of 5 boards held (the one at Z~ = -0.2, by the crest, is lost at every h
    # coarser than the paper's), mean |Z - Z~| of the four 0.040 m against 0.019 m at h = 0.02.
    "live": Preset("live", "h = 0.035 m, c = 15 m/s, dt = 1.1 ms: about 1.7x real time on "
                   "2 cores, the board responding within seconds; a preview, 2x the paper's "
                   "h's error",
                   MappingProxyType({"physics.h": 0.035, "physics.sound_speed": 15.0,
                                     "time.dt": 0.0011})),
}


def expected_at(config) -> str | None:
    """One line saying what the study measured at the configuration's resolution, for the
    surf scene at the study's settings (its h and sound speed); None elsewhere."""
    if config.scene.name != "surf":
        return None
    ph = config.physics
    at = [m for m in SURF_STUDY if math.isclose(m.h, ph.h, rel_tol=1e-6)
          and math.isclose(m.sound_speed, ph.sound_speed, rel_tol=1e-6)]
    scene = [m for m in SURF_STUDY if m.h == SCENE_H and m.sound_speed == 20.0]
    if not at:
        return None
    m = at[0]
    paper = (f" (at the paper's h = {SCENE_H:g}: {scene[0].error:.2g} m)"
             if scene and m is not scene[0] else "")
    held = (f"{5 - m.lost} of Table 1's 5 targets held" if m.lost
            else "all 5 of Table 1's targets held")
    return (f"sigma = 10: {held}, mean |Z - Z~| {m.error:.2g} m{paper}; "
            f"{m.realtime:.2g}x real time headless on 2 threads (docs/resolution.md)")


def preset(name: str) -> Preset:
    """The preset called ``name``; ConfigError naming the choices otherwise."""
    if name not in PRESETS:
        raise ConfigError(f"--preset {name}: unknown preset; choose one of {', '.join(PRESETS)}")
    return PRESETS[name]


def with_preset(name: str, overrides=()) -> dict:
    """The preset's overrides, then ``overrides`` (a mapping, or ``KEY=VALUE`` strings): the
    user's own win over the preset's."""
    return {**preset(name).overrides, **as_overrides(overrides)}

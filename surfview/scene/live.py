"""Parameters that may change while a scene runs: the viewer's sliders and their checks.

Which parameters are live, their labels, slider ranges and steps are declared once, in the
schema (``param(..., live=(min, max, step))``); the viewer builds its sliders from this list and
the run applies a change only after :func:`check_live_value` accepts it, whoever sent it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError
from . import schema
from .schema import SceneConfig, field_types, in_range, is_section, section_type


@dataclass(frozen=True)
class LiveParameter:
    key: str          # dotted, e.g. "controller.sigma"
    label: str
    unit: str
    doc: str
    minimum: float
    maximum: float
    step: float
    log_scale: bool
    nonzero: bool


def _declared() -> dict[str, tuple[type, str, dict]]:
    out = {}
    for section, tp in field_types(SceneConfig).items():
        if not is_section(tp):
            continue
        cls = section_type(tp)
        for name, f in schema.fields_of(cls).items():
            if f.metadata.get("live"):
                out[f"{section}.{name}"] = (cls, name, dict(f.metadata))
    return out


def _applies(config: SceneConfig, section: str, meta: dict) -> bool:
    """The scene has the parameter's section and, for a ``live_if`` one, the named choice."""
    part = getattr(config, section)
    if part is None:
        return False
    condition = meta.get("live_if")
    return condition is None or getattr(part, condition[0]) == condition[1]


def live_parameters(config: SceneConfig | None = None) -> list[LiveParameter]:
    """The live parameters, in declaration order; with ``config``, only those of the sections
    the scene has (a scene without a controller has no controller sliders)."""
    out = []
    for key, (_, name, meta) in _declared().items():
        section = key.split(".")[0]
        if config is not None and not _applies(config, section, meta):
            continue
        lo, hi, step = meta["live"]
        out.append(LiveParameter(key, meta.get("label") or name, meta.get("unit", ""),
                                 meta.get("doc", ""), lo, hi, step, bool(meta.get("log_scale")),
                                 bool(meta.get("nonzero"))))
    return out


def check_live_value(config: SceneConfig, key: str, value: Any) -> float:
    """``value`` as a float if ``key`` may take it while running; else ConfigError naming the
    key, the value and what is allowed."""
    declared = _declared()
    if key not in declared:
        allowed = ", ".join(declared)
        raise ConfigError(f"'{key}' cannot change while the scene runs; live parameters: {allowed}")
    section = key.split(".")[0]
    if getattr(config, section) is None:
        raise ConfigError(f"'{key}': the scene has no {section} section")
    _, _, meta = declared[key]
    if not _applies(config, section, meta):
        name, wanted = meta["live_if"]
        raise ConfigError(f"'{key}' applies only with {section}.{name}: {wanted} "
                          f"(the scene has {getattr(getattr(config, section), name)!r})")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"'{key}' = {value!r}: expected a number") from None
    value = float(value)
    lo, hi, _ = meta["live"]
    if not math.isfinite(value) or not in_range(value, meta) or not lo <= value <= hi:
        raise ConfigError(f"'{key}' = {value!r}: allowed while running: {lo:g} .. {hi:g}"
                          + (", not 0" if meta.get("nonzero") else ""))
    return value

"""The live values of a run: one float64 array that the compiled board step reads, and the
only place they are kept while the run goes on.

The viewer's sliders, the run control and the Python API change a live parameter through
:meth:`surfview.simulation.simulation.Simulation.set_parameter` only, which checks the value and
writes it here; the controller (Eq. 22 and its integral), the weight shift (Eq. 25 or the PID
law) and the surfer's weight in the board's step read it from here, compiled or not, and so do
the recorder, the summary and the viewer. The scene's configuration stays as it was loaded: the
values the run started with.
"""

from __future__ import annotations

import numpy as np

FIELDS = ("sigma", "z_target", "mu", "theta_target", "theta_max", "ki", "kd",
          "derivative_filter", "integral", "integral_band", "weight")
(SIGMA, Z_TARGET, MU, THETA_TARGET, THETA_MAX, KI, KD, DERIVATIVE_FILTER, INTEGRAL,
 INTEGRAL_BAND, WEIGHT) = range(len(FIELDS))
_SECTION = dict.fromkeys(FIELDS[:-1], "controller") | {"weight": "surfer"}


class LiveGains:
    """The live values by name (``gains.sigma``) and as the array ``values`` (indices
    :data:`SIGMA` ...). Built from the scene's ``controller`` and ``surfer`` sections; a value
    whose section the scene lacks is 0 (never read: a board without a controller has no
    controller step, one without a surfer no weight)."""

    def __init__(self, controller=None, surfer=None):
        self.values = np.zeros(len(FIELDS))
        self.keys: list[str] = []  # the dotted keys of the sections the scene has
        for k, name in enumerate(FIELDS):
            part = surfer if _SECTION[name] == "surfer" else controller
            if part is not None:
                self.values[k] = float(getattr(part, name))
                self.keys.append(f"{_SECTION[name]}.{name}")

    @staticmethod
    def _index(key: str) -> int:
        section, _, name = key.partition(".")
        if name not in _SECTION or _SECTION[name] != section:
            raise KeyError(f"{key!r} is not a live value of the board")
        return FIELDS.index(name)

    def set(self, key: str, value: float) -> None:
        """Set ``controller.<name>`` or ``surfer.weight`` (dotted, as the live keys are)."""
        self.values[self._index(key)] = float(value)

    def get(self, key: str) -> float:
        """The value of ``controller.<name>`` or ``surfer.weight`` in force."""
        return float(self.values[self._index(key)])

    def as_dict(self) -> dict[str, float]:
        """Every live value of the scene's sections by its dotted key."""
        return {key: self.get(key) for key in self.keys}


def _reader(index: int):
    return property(lambda self: float(self.values[index]), doc=f"{FIELDS[index]} (live)")


for _k, _name in enumerate(FIELDS):
    setattr(LiveGains, _name, _reader(_k))

"""The live values of a run's board: one float64 array that the compiled board step reads.

The viewer's sliders, the run control and the Python API change a live parameter through
:meth:`surfview.simulation.simulation.Simulation.set_parameter` only, which checks the value and
writes it here; the controller (Eq. 22 and its integral), the weight shift (Eq. 25 or the PID
law) and the surfer's weight in the board's step read it from here, compiled or not. The scene's
configuration is updated beside it so that what a run reports (summary, recording) shows the
values in force.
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
        for k, name in enumerate(FIELDS):
            part = surfer if _SECTION[name] == "surfer" else controller
            if part is not None:
                self.values[k] = float(getattr(part, name))

    def set(self, key: str, value: float) -> None:
        """Set ``controller.<name>`` or ``surfer.weight`` (dotted, as the live keys are)."""
        section, name = key.split(".")
        if name not in _SECTION or _SECTION[name] != section:
            raise KeyError(f"{key!r} is not a live value of the board")
        self.values[FIELDS.index(name)] = float(value)


def _reader(index: int):
    return property(lambda self: float(self.values[index]), doc=f"{FIELDS[index]} (live)")


for _k, _name in enumerate(FIELDS):
    setattr(LiveGains, _name, _reader(_k))

"""surfview: an SPH surfboard held on a wave by a control system, live in the browser, recorded,
and scriptable. From Python, :func:`run` and :func:`sweep` (:mod:`surfview.api`) do what the
``surfview run`` and ``surfview sweep`` commands do."""

from .api import RunOutput, SweepOutput, run, sweep
from .errors import ConfigError
from .scene.loader import load_scene

__all__ = ["ConfigError", "RunOutput", "SweepOutput", "load_scene", "run", "sweep"]

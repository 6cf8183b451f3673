"""surfview: an SPH surfboard held on a wave by a control system, live in the browser, recorded,
and scriptable. From Python, :func:`run` and :func:`sweep` (:mod:`surfview.api`) do what the
``surfview run`` and ``surfview sweep`` commands do."""

from pathlib import Path

from .compile_cache import drop_stale_caches

# before any compiled function is loaded from numba's cache (a kernel compiled with an old copy
# of a function it calls in another module would otherwise run; compile_cache.py)
drop_stale_caches(Path(__file__).parent)

from .api import RunOutput, SweepOutput, run, sweep  # noqa: E402
from .errors import ConfigError  # noqa: E402
from .scene.loader import load_scene  # noqa: E402

__all__ = ["ConfigError", "RunOutput", "SweepOutput", "load_scene", "run", "sweep"]

"""The live viewer: a viser scene fed by a run stepping in a background thread.

Importing the package lets numba's OpenMP threads sleep, not spin, between parallel loops
(:func:`yield_idle_cores`), before any run of the viewer's starts them: libgomp reads
``OMP_WAIT_POLICY`` once, when it loads with numba's threads at the process's first parallel
kernel.
"""

import os


def yield_idle_cores() -> None:
    """Let numba's OpenMP threads sleep, not spin, between parallel loops.

    Spinning is the faster policy when the stepper has the cores to itself (headless runs keep
    it), but beside a browser that renders the scene on the same cores, a spinning thread that
    waits at a barrier takes the time its partner needs: with Chromium on the same two cores the
    stepper ran at 4 % of its headless speed spinning and at 60 % sleeping
    (``python benchmarks/viewer.py``). Effective only before numba's threads start (the
    process's first parallel kernel); a user's own OMP_WAIT_POLICY wins.
    """
    os.environ.setdefault("OMP_WAIT_POLICY", "passive")


yield_idle_cores()

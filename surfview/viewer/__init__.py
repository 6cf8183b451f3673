"""The live viewer: a viser scene fed by a run stepping in a background thread.

Importing the package bounds how long numba's OpenMP threads spin between parallel loops
(:func:`yield_idle_cores`), before any run of the viewer's starts them: libgomp reads its
environment once, when it loads with numba's threads at the process's first parallel kernel.
"""

import os

SPIN_BEFORE_SLEEP = 10_000  # libgomp's spins at a barrier before a waiting thread sleeps


def yield_idle_cores() -> None:
    """Let numba's OpenMP threads spin a short while (GOMP_SPINCOUNT = 10,000), then sleep,
    between parallel loops.

    Spinning without end (libgomp's default for a while, then OMP_WAIT_POLICY=active's) takes
    the time a browser rendering on the same cores needs: with Chromium on the same two cores
    the stepper on two threads ran at 4-9 % of its headless speed spinning, and the viewer
    steps on one thread while a local tab is open (``threads_for_clients``). Sleeping at once
    (OMP_WAIT_POLICY=passive) costs every barrier a wake-up: 71-79 % of the headless speed
    with nobody connected at the live preset. A short spin keeps 94-102 % with nobody
    connected and 62 % with one local tab on one thread, against 45-55 % sleeping
    (``python benchmarks/viewer.py --preset live``, docs/performance.md). A user's own
    OMP_WAIT_POLICY or GOMP_SPINCOUNT wins.
    """
    if "OMP_WAIT_POLICY" not in os.environ:
        os.environ.setdefault("GOMP_SPINCOUNT", str(SPIN_BEFORE_SLEEP))


yield_idle_cores()

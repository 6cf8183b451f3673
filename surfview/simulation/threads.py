"""How many numba threads the calling thread steps with."""

from __future__ import annotations


def use_numba_threads(threads: int | None) -> int:
    """Give the calling thread ``threads`` numba threads, at least 1 and at most the pool's
    size (NUMBA_NUM_THREADS); None leaves the count as it is. numba's count belongs to the
    thread that sets it, so a run stepped in a thread of its own (the viewer's, a batch's)
    sets it there. Returns the count in use."""
    import numba

    if threads:
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    return numba.get_num_threads()

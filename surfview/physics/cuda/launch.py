"""Launch shapes and the constants every cuda kernel and the batch share: threads per
block, the scan's width, the sort key that puts a cell's fluid first, a run's frame layout;
and whether the kernels run under numba-cuda's simulator."""

from __future__ import annotations

from ..rigid_body import MOTION_SIZE, POSE_SIZE

THREADS = 128  # threads per block on a GPU
REDUCE_THREADS = 256  # threads of the one-block reductions (a power of two)
SCAN_WIDTH = 1024  # chunks of a scan: one block scans their totals in shared memory
FLUID_LAST = 1 << 40  # sort key offset that puts a cell's other particles after its fluid
# a run's frame: the board's pose, then its motion (rigid_body.store_pose, store_body_motion)
MOTION_AT = POSE_SIZE
FRAME = POSE_SIZE + MOTION_SIZE


def simulated() -> bool:
    """True under numba-cuda's simulator (NUMBA_ENABLE_CUDASIM=1), which runs kernels on the
    CPU, one Python thread per GPU thread."""
    from numba import config

    return bool(getattr(config, "ENABLE_CUDASIM", 0))


def on_device(body):
    """A body shared with the CPU kernels (an ``@njit`` function over arrays) as a cuda kernel
    calls it: on a GPU the function itself, which numba-cuda compiles for the device; under the
    simulator, whose kernels run as Python over arrays a CPU-compiled function cannot take, its
    Python function."""
    return body.py_func if simulated() else body


# -- launch shapes ---------------------------------------------------------------------------


class Launch:
    """Launch shapes for n items: blocks of ``threads`` threads, at most ``max_blocks`` of them
    (the kernels stride over the rest). Under the simulator a few threads in two blocks."""

    def __init__(self, simulator: bool):
        self.simulator = simulator
        self.threads = 4 if simulator else THREADS
        self.max_blocks = 2 if simulator else 65535
        self.reduce_threads = 4 if simulator else REDUCE_THREADS
        self.scan_width = 4 if simulator else SCAN_WIDTH

    def over(self, n: int) -> tuple[int, int]:
        blocks = max(1, min(self.max_blocks, (n + self.threads - 1) // self.threads))
        return blocks, self.threads

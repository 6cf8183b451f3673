"""The fluid step on an NVIDIA GPU with numba-cuda (``physics.backend: cuda``).

The same WCSPH step as :class:`surfview.physics.stepper.FluidStepper` (kick, continuity with the
kicked velocities, drift; boundary pressure extrapolated onto walls and the board), with the
same equations and the same per-particle bodies: every pair formula is one of
:mod:`surfview.physics.fluid`'s ``@njit`` scalar functions, and the bodies over arrays (a
pair's offset, a fluid particle's update and its statistics, a ghost's drift, a board
particle's placement and its share of the force and torque, a row's move in a compaction, the
board's :class:`~surfview.physics.rigid_body.BodyMotion`) are ``@njit`` functions of
:mod:`~surfview.physics.fluid`, :mod:`~surfview.physics.rigid_body` and
:mod:`~surfview.physics.particles` that the CPU's kernels call too; numba-cuda compiles them as
device functions (:func:`launch.on_device`). The kernels take the CPU's
:class:`~surfview.physics.fluid.FluidConstants`. What differs is how the pairs are found and
summed, as a GPU wants it, and how the statistics and loads are reduced:

* **A sorted cell list, rebuilt every step.** Cells have side 2h (a particle's partners lie in
  its own and the 26 cells around it). Each particle's cell is counted with an atomic add, the
  counts are scanned into cell starts, each particle is scattered to its slot and the slots of
  a cell are put in particle order (so the sums do not depend on the atomics' order), and the
  fields the pair loops read are copied into slot order. The cells of a row (ix-1..ix+1, iy, iz)
  are then one contiguous run of slots.
* **Per-particle gather, no atomics on the hot path.** One thread per slot walks the 9 rows
  around its particle and sums over them; every pair is evaluated from both ends (twice the
  arithmetic of the CPU's scatter, which a GPU has to spare) and no two threads write the same
  particle. The results agree with the CPU's to round-off (``tests/physics/test_cuda_backend.py``).
* **Device-resident.** Positions, velocities, densities and the rest stay on the device from
  step to step. Per step the host sends the board's pose and motion, the time step and the
  open boundary's region (three small arrays) and receives six statistics (for the time step
  and the watchdog), the board's force and torque (six more) and the open boundary's counts.
  The host's :class:`ParticleState` is brought up to date only when something reads
  :attr:`CudaFluidStepper.state` (an observer, the viewer, the recorder).
* **Open boundary, removals and the board on the device.** The free-boundary rules
  (:func:`surfview.physics.open_boundary.free_boundary_rule`), the watchdog's removals and the
  compaction after them (a scan of keep flags), the board's placement and its force and torque
  reduction are kernels too. Only a new inflow layer (a few hundred particles, every dx/V_f
  seconds) is built on the host and copied up.

Launches per step, counted by :attr:`CudaFluidStepper.launches`: 13 for the fluid (binning 8:
clear, count, a scan of 3, scatter, in-cell sort, slot copy; then boundary pressure, momentum,
kick, continuity, update), 2 for a board (placement, force and torque), 1 for an open boundary,
and 5 in a step that removes particles (a scan of 3, the copy, the pressure terms; 6 with a
board, whose indices shift), after 1 that flags them for the density band or the domain.

**Batches.** Every kernel serves K runs of one scene at once (:class:`CudaBatch`; a run alone
is a batch of one): run r owns rows r cap .. r cap + n_r of the particle arrays and its own
block of cells, its inputs and results are rows of the small per-run arrays, and the launches
above are made once per step for all K runs. Each run keeps its own ``Simulation`` and steps
in a thread of its own, meeting the others at a step's three device phases
(:meth:`Simulation.step`) or once for several steps (:meth:`Simulation.step_many`: the
runs gather at a barrier, :meth:`CudaBatch.gather`, and the last to arrive takes every run's
steps, :mod:`surfview.simulation.batch_steps`; the batch itself calls nothing above it).

Every kernel loops over its items with a grid stride, so any launch shape is correct: on a GPU
blocks of :data:`THREADS` threads, under numba-cuda's simulator (``NUMBA_ENABLE_CUDASIM=1``,
which runs each thread as a Python thread) a handful of threads, so that the tests run on any
machine.
"""

from .batch import BatchError, CudaBatch
from .launch import FRAME, MOTION_AT, simulated
from .layout import stats_of, stats_vectors
from .stepper import CudaFluidStepper

__all__ = ["BatchError", "CudaBatch", "CudaFluidStepper", "FRAME", "MOTION_AT", "simulated",
           "stats_of", "stats_vectors"]

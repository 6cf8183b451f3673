"""Many steps of a run in one compiled call: :func:`advance_steps` loops over
:func:`surfview.simulation.step.take_step`, the one step of the CPU backend, and
:class:`CompiledSteps` gives it the run's records and takes the results back into the run's
objects.

A call ends early, and Python takes over, where a step does (the EXIT_* of
:mod:`surfview.simulation.step`): before a step whose pair list is full, after the update of
a step whose statistics need the watchdog, after the open boundary of a step that has an
inflow layer due, after a whole step that took the board out of the domain. Between calls
Python runs what is per sample or per frame: observers, the viewer's changes (which write the
live values, :mod:`surfview.control.gains`), the schedules.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..physics.open_boundary import no_boundary
from ..physics.stepper import N_STEP_STATS
from . import watchdog
from .board import is_released, no_board
from .step import (
    COUNT_ACTIVE,
    COUNT_BODY,
    COUNT_BUILDS,
    COUNT_EXIT,
    COUNT_N,
    COUNT_PARKED,
    COUNT_PARTICLE_STEPS,
    COUNT_PARTNERS,
    COUNT_REMOVED,
    COUNT_TOUCHING,
    COUNT_WHOLE_STEPS,
    EXIT_AFTER_UPDATE,
    EXIT_CAPACITY,
    EXIT_DONE,
    EXIT_LAYER_DUE,
    N_COUNTS,
    PHASES,
    StepArrays,
    forces,
    take_step,
)

__all__ = ["EXIT_AFTER_UPDATE", "EXIT_CAPACITY", "EXIT_DONE", "EXIT_LAYER_DUE",
           "CompiledSteps", "advance_steps"]


@nb.njit(cache=True, nogil=True)
def advance_steps(max_steps, dt, start_time, steps, run, board, boundary, counters):
    """Up to ``max_steps`` steps of length dt (:func:`take_step`), the time before step j
    being start_time + (steps + j) dt, until one ends early.

    ``counters`` (:data:`~surfview.simulation.step.N_COUNTS`) carries n, the active count and
    the board particles' count in and out, and returns why the call ended, the whole steps
    taken, the particles removed by the open boundary, the particle-steps (each whole step adds
    n after its open boundary), the walls' new choices and the candidate lists built, and the
    contact's touching pairs of the last board step. ``run.stats`` gets the last step's
    statistics; the board's pose (``board``) and the inflow's ``boundary.upstream`` are
    written in place.
    """
    counters[COUNT_EXIT] = EXIT_DONE
    for name in (COUNT_WHOLE_STEPS, COUNT_REMOVED, COUNT_PARTICLE_STEPS, COUNT_PARKED,
                 COUNT_BUILDS):
        counters[name] = 0
    for j in range(max_steps):
        why = take_step(start_time + (steps + j) * dt, dt, run, board, boundary, counters)
        if why != EXIT_DONE:
            counters[COUNT_EXIT] = why
            break


class CompiledSteps:
    """Runs :func:`advance_steps` for a :class:`~surfview.simulation.simulation.Simulation` on
    the CPU backend, its records made from the run's objects and the results given back to
    them.

    :meth:`advance` leaves the objects (particles, stepper, neighbour grid, board, open
    boundary) as they stand after the same whole steps, and says where the call stopped; the
    caller finishes a step cut short (:data:`EXIT_AFTER_UPDATE`, :data:`EXIT_LAYER_DUE`) and
    grows the pair list after :data:`EXIT_CAPACITY`.
    """

    lockstep = False  # a run steps alone

    def __init__(self, sim):
        self.sim = sim
        self.counters = np.zeros(N_COUNTS, dtype=np.int64)
        self.stats = np.zeros(N_STEP_STATS)
        self.laps = np.zeros(len(PHASES))
        self._moved = np.zeros(1)
        self._upstream = np.zeros(1)
        self._chunk_len = np.zeros(1, dtype=np.int64)
        config = sim.config
        # what a run does not change: the watchdog's limits and the domain the board must stay in
        lo, hi = watchdog.density_limits(config)
        self._limits = (float(lo), float(hi),
                        float(config.watchdog.max_speed_fraction * config.physics.sound_speed))
        self._domain = (np.asarray(config.domain.min, dtype=np.float64),
                        np.asarray(config.domain.max, dtype=np.float64))
        self._no_board = no_board(*self._domain)
        self.calls = 0  # calls of advance_steps so far
        self.steps = 0  # whole steps they took

    def records(self, timed: bool = False) -> StepArrays:
        """The run's fluid side as one record (its arrays, not copies), with the walls' and
        the pair lists' buffers made large enough for every particle first."""
        stepper = self.sim.stepper
        state, grid, kept = stepper.state, stepper.grid, stepper.kept_pairs
        n = state.n
        if grid.room < n:
            grid.resize(n)  # (room for all n: choosing the walls bins them all)
        kept.resize(n, state.id_bound)
        grid.fit_capacity(kept.candidates.capacity)
        self._moved[0] = stepper.moved
        marks, marks_work = stepper.park_marks
        return StepArrays(
            state.arrays(), stepper.work_arrays(), grid.arrays(), kept.arrays(),
            stepper.constants, stepper.lower, stepper.upper, bool(stepper.paper_coupling),
            np.array(stepper.body_index, dtype=np.int64), bool(stepper.park_far_walls),
            float(0.9 * stepper.skin), int(stepper.reach), marks, marks_work, self._moved,
            self._chunk_len, int(nb.get_num_threads()), self.stats, *self._limits,
            timed, self.laps)

    def advance(self, max_steps: int, dt: float, now: float | None = None
                ) -> tuple[int, int, int]:
        """Up to ``max_steps`` steps of length dt from the run's time (``now``: from that
        time, one step of an adaptive dt); returns (why it stopped, the whole steps taken,
        the fluid updates done: the whole steps plus one for a step cut short after its
        update)."""
        sim = self.sim
        stepper, board, boundary = sim.stepper, sim.board, sim.open_boundary
        profile = stepper.profile
        timed = profile is not None
        if timed:
            self.laps[:] = 0.0
        run, board_record = self._start(timed)
        n, c = stepper.state.n, self.counters
        boundary_record = (no_boundary(stepper.lower, stepper.upper) if boundary is None
                           else boundary.arrays(n, self._upstream))
        start, done = (sim.start_time, sim.steps) if now is None else (now, 0)
        advance_steps(max_steps, dt, start, done, run, board_record, boundary_record, c)
        why, whole = int(c[COUNT_EXIT]), int(c[COUNT_WHOLE_STEPS])
        updates = whole + (1 if why in (EXIT_AFTER_UPDATE, EXIT_LAYER_DUE) else 0)
        self.calls += 1
        self.steps += whole
        self._give_back(updates, updates > 0, boundary_record.has_inflow)
        if board is not None and updates:
            released = is_released(start + (done + updates - 1) * dt)
            board.take_motion(board_record, released, int(c[COUNT_TOUCHING]))
        if timed:
            for name, spent in zip(PHASES, self.laps, strict=True):
                if spent:
                    profile[name] = profile.get(name, 0.0) + float(spent)
        return why, whole, updates

    def _start(self, timed: bool):
        """The run's records and the counters set for a call: (StepArrays, BoardRun)."""
        sim = self.sim
        stepper = sim.stepper
        run = self.records(timed)
        c = self.counters
        c[COUNT_N], c[COUNT_ACTIVE], c[COUNT_BODY] = (stepper.state.n, stepper.active,
                                                      len(run.body_index))
        board = (self._no_board if sim.board is None else sim.board.run_record(*self._domain))
        return run, board

    def compute_forces(self) -> None:
        """The step's first half alone at the run's state (:func:`forces`: the board's
        particles placed, the walls, the pair list, the boundary pressure and the momentum
        equation), its results left in the stepper's work arrays and grid, for a study that
        takes the update its own way (``studies/forward_euler.py``)."""
        run, board = self._start(False)
        c = self.counters
        c[COUNT_BUILDS] = c[COUNT_PARKED] = c[COUNT_REMOVED] = c[COUNT_PARTICLE_STEPS] = 0
        why, _ = forces(run, board, c, 0.0)
        if why == EXIT_CAPACITY:
            self.grow_pairs()
            return self.compute_forces()
        self._give_back(0, True, False)

    def grow_pairs(self) -> None:
        """Room in the candidates' pair list for the partners the last step found
        (:data:`EXIT_CAPACITY`), and a quarter more, as a fresh search grows it."""
        most = int(self.counters[COUNT_PARTNERS])
        self.sim.stepper.kept_pairs.candidates.fit_capacity(int(most * 1.25) + 1)

    def _give_back(self, updates: int, listed: bool, feeding: bool) -> None:
        """The particles, the stepper, the grids and the open boundary as the call left them
        (``listed``: the step's pair list was made, so the grid takes its count)."""
        sim = self.sim
        stepper, boundary = sim.stepper, sim.open_boundary
        c = self.counters
        grid = stepper.grid
        stepper.kept_pairs.builds += int(c[COUNT_BUILDS])
        if listed:
            grid.chunk_len = int(self._chunk_len[0])
        stepper.state.resize(int(c[COUNT_N]))  # (fewer after removals: compacted in place)
        stepper.after_compiled_steps(int(c[COUNT_ACTIVE]), float(self._moved[0]), updates)
        if listed and grid.order.shape[0] != stepper.active:
            grid.resize(stepper.active)
        if boundary is not None:
            boundary.removed += int(c[COUNT_REMOVED])
            if feeding:
                boundary.upstream_z = float(self._upstream[0])
        sim.particle_steps += int(c[COUNT_PARTICLE_STEPS])

"""Many steps of every run of a cuda batch in one meeting: the host's share of a batched step
without Python per run and step.

On the cuda backend the fluid of K runs steps on the device, one set of launches per phase for
all of them (:class:`surfview.physics.cuda.CudaBatch`), each run stepping in a thread of
its own. Taken one step at a time (:meth:`Simulation.step`), each run's thread meets the others
three times a step and does in Python what is its own: its board's frame, its board's step
(loads, contact, controller, weight shift, rigid body), the statistics' check, the inflow
buffer's advance. Here the runs' threads meet once for up to k steps
(:meth:`Simulation.step_many`), and the one that arrives last takes those steps for all of
them: per step the device's three phases, and between them two compiled functions over every
run, :func:`place_frames` (each board's pose and motion for the device's placement) and
:func:`advance_boards` (each board's step, :func:`surfview.simulation.board.advance_board`, the
function the CPU's step, :func:`surfview.simulation.step.take_step`, and the board's own
step call). The results are those of the runs taken one step at a time bit for bit
(``tests/helpers/cuda_agreement.py``'s batch case).

A call ends where Python must act, for every run of the batch at once, at the points the CPU's
step defines (:mod:`surfview.simulation.step`): after a step's update when a
run's statistic needs the watchdog (every run then finishes that step in Python, which meets
the others in the boundary phase) and after a whole step when a run's board has left the
domain. An inflow layer that falls due is laid within the call, for its run alone (a copy to
the device), where a step taken alone lays it.
"""

from __future__ import annotations

import weakref
from typing import NamedTuple

import numba as nb
import numpy as np
from numba.typed import List

from ..physics.cuda import MOTION_AT, BatchError, stats_vectors
from ..physics.rigid_body import (
    HOLD_CODES,
    POSE_SIZE,
    Hold,
    matvec,
    place_points,
    quat_to_matrix,
    store_pose,
)
from ..physics.stepper import N_STEP_STATS
from . import watchdog
from .board import BoardArrays, advance_board, is_released
from .step import (
    EXIT_AFTER_UPDATE,
    EXIT_BOARD_OUTSIDE,
    EXIT_DONE,
    needs_the_watchdog,
    outside_box,
)


class BatchBoard(NamedTuple):
    """One run's board as :func:`advance_boards` and :func:`place_frames` read it
    (``BatchedSteps.board_tuple``)."""

    body_local: np.ndarray  # [k, 3] the board particles' body-frame offsets
    pos: np.ndarray         # [k, 3] scratch: their positions, placed from the pose
    vel: np.ndarray         # [k, 3] scratch: their velocities
    index: np.ndarray       # [k] 0..k-1: the rows of pos and vel the contact reads
    planar: bool
    hold_relaxing: int      # the relaxation's hold code (rigid_body.HOLD_CODES)
    fluid_scale: float      # the fluid load's factor (board.coupling)
    arrays: BoardArrays     # BoardSystem.step_arrays()
    motion: np.ndarray      # the stepper's body motion, which the last board step wrote


@nb.njit(cache=True, nogil=True)
def place_frames(active, com, com_velocity, omega_body, orientation, boards, frames):
    """Each active run's frame for the device's placement of its board (the numbers
    ``CudaFluidStepper.place_body`` writes): R row by row, the frame origin X = X_c - R r_c,
    the centre of mass X_c, its velocity, the world angular velocity R omega_body, then the body
    motion the last board step left (``boards[r]``'s last member)."""
    for r in range(active.shape[0]):
        if not active[r]:
            continue
        store_pose(frames[r], quat_to_matrix(orientation[r]), com[r], com_velocity[r],
                   omega_body[r], boards[r].arrays.com_local)
        frames[r, MOTION_AT:] = boards[r].motion


@nb.njit(cache=True, nogil=True, parallel=True)
def advance_boards(dt, released, active, fluid_loads, com, com_velocity, omega_body, orientation,
                   boards, touching, outside, domain_min, domain_max):
    """Each active run's board step (:func:`advance_board`) from its fluid load this step
    (``fluid_loads[r]``, unscaled, about its centre of mass), as ``BoardSystem.advance`` takes
    it: the board particles' positions and velocities from the pose before the step (for the
    bed's contact), the hold of the relaxation until the release. The pose rows are written
    back; ``touching[r]`` gets the contact's touching pairs and ``outside[r]`` whether the new
    frame origin lies outside domain.min..max.

    The runs' boards step in parallel (each reads and writes only its own row and tuple).

    ``boards[r]``: the run's :class:`BatchBoard`."""
    for r in nb.prange(active.shape[0]):
        if not active[r]:
            continue
        board = boards[r]
        com_local = board.arrays.com_local
        rotation = quat_to_matrix(orientation[r])
        pose = np.empty(POSE_SIZE)
        store_pose(pose, rotation, com[r], com_velocity[r], omega_body[r], com_local)
        place_points(board.body_local, board.index, pose, board.pos, board.vel)
        fluid_load = board.fluid_scale * fluid_loads[r]
        hold = 0 if released[r] else board.hold_relaxing
        new_com, new_velocity, new_omega_body, new_orientation, touch = advance_board(
            dt[r], released[r], hold, board.planar, fluid_load, board.pos, board.vel,
            board.index, com[r], com_velocity[r], omega_body[r], orientation[r], rotation,
            board.arrays, board.motion)
        com[r] = new_com
        com_velocity[r] = new_velocity
        omega_body[r] = new_omega_body
        orientation[r] = new_orientation
        touching[r] = touch
        outside[r] = outside_box(new_com - matvec(quat_to_matrix(new_orientation), com_local),
                                 domain_min[r], domain_max[r])


class BatchedSteps:
    """One run's part in its batch's steps (``Simulation.compiled_steps`` on the cuda backend):
    :meth:`advance` meets the batch's other runs, and leaves this run's objects as the
    steps taken one at a time would (the interface of
    :class:`surfview.simulation.compiled_steps.CompiledSteps`)."""

    lockstep = True  # a single step too goes through the meeting: the runs take the same path

    def __init__(self, sim):
        self.sim = sim
        self.stepper = sim.stepper
        self.run = sim.stepper.run
        self.stats = np.zeros(N_STEP_STATS)
        self.calls = 0
        self.steps = 0
        config = sim.config
        lo, hi = watchdog.density_limits(config)
        self.limits = (lo, hi, config.watchdog.max_speed_fraction * config.physics.sound_speed)
        self.domain = (np.asarray(config.domain.min, dtype=np.float64),
                       np.asarray(config.domain.max, dtype=np.float64))
        boundary = sim.open_boundary
        self.region = None if boundary is None else (
            *(float(v) for v in boundary.lower), *(float(v) for v in boundary.upper),
            float(boundary.h), float(boundary.buffer_z_min()))
        self._board_tuple = None
        self._board_stamp = -1
        self.result = None  # what the last meeting left for this run

    def board_tuple(self) -> BatchBoard:
        """:func:`advance_boards`' ``boards[r]`` for this run, built again after a live change
        (a heavier surfer changes the body's mass arrays)."""
        stamp = len(self.sim.parameter_log)
        if self._board_tuple is None or stamp != self._board_stamp:
            board = self.sim.board
            b = board.body
            local = np.ascontiguousarray(self.stepper.body_local)
            count = len(local)
            self._board_tuple = BatchBoard(
                local, np.empty((count, 3)), np.empty((count, 3)),
                np.arange(count, dtype=np.int64), b.planar, HOLD_CODES[board.relaxation_hold],
                float(board.fluid_scale), board.step_arrays(), self.stepper.body_motion)
            self._board_stamp = stamp
        return self._board_tuple

    def advance(self, max_steps: int, dt: float, now: float | None = None
                ) -> tuple[int, int, int]:
        """Up to ``max_steps`` steps with the batch's other runs (as many as the run that may
        take fewest asks for), at the fixed dt from the run's time (``now`` must be None: the
        batch keeps every run's clock); returns (why it stopped, whole steps, fluid updates
        done)."""
        if now is not None:
            raise ValueError("a batch steps from each run's own clock; now must be None")
        stepper = self.stepper
        batch = stepper.batch
        leader, requests = batch.gather(self.run, "steps", (self, int(max_steps)))
        if leader:
            # every run's steps, by this thread, while the others wait at the barrier
            try:
                with batch.device_lock:
                    _BatchDriver.of(batch).execute(batch, requests)
            except BaseException as err:
                batch.abandon(err)
                raise
            batch.scatter({})
        why, whole, updates, stats, removed, upstream, touching, loads, particle_steps = \
            self.result
        sim = self.sim
        self.calls += 1
        self.steps += whole
        self.stats[:] = stats
        stepper.steps += updates
        sim.particle_steps += particle_steps
        boundary = sim.open_boundary
        if boundary is not None:
            boundary.removed += removed
            if upstream is not None:
                boundary.upstream_z = upstream
        board = sim.board
        if board is not None and updates:
            board.touching = touching
            released = is_released(sim.start_time + (sim.steps + updates - 1) * dt)
            b = board.body
            b.held = Hold.FREE if released else board.relaxation_hold
            pose = _BatchDriver.of(batch).pose
            r = self.run
            b.set_motion(pose[0][r].copy(), pose[1][r].copy(), pose[2][r].copy(),
                         pose[3][r].copy())
            stepper.took_forces(loads)
        return why, whole, updates


class _BatchDriver:
    """The steps of every run of one batch, taken by the thread that arrives last at a "steps"
    meeting (:meth:`CudaBatch.meet`), the others waiting."""

    _of: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    @classmethod
    def of(cls, batch) -> _BatchDriver:
        driver = cls._of.get(batch)
        if driver is None:
            driver = cls._of[batch] = cls(batch.runs)
        return driver

    def __init__(self, runs: int):
        self.runs = runs
        # the boards' poses, a row per run: centre of mass, its velocity, body-frame angular
        # velocity, orientation
        self.pose = (np.zeros((runs, 3)), np.zeros((runs, 3)), np.zeros((runs, 3)),
                     np.zeros((runs, 4)))
        self._boards = None  # numba typed list of the runs' board tuples
        self._board_tuples: list = [None] * runs

    def _board_list(self, parts: dict) -> List:
        """The typed list of every run's board tuple, each entry replaced when its run built it
        again."""
        if self._boards is None:
            first = next(iter(parts.values())).board_tuple()
            self._boards = List([first] * self.runs)
            self._board_tuples = [first] * self.runs
        for r, part in parts.items():
            t = part.board_tuple()
            if t is not self._board_tuples[r]:
                self._boards[r] = t
                self._board_tuples[r] = t
        return self._boards

    def _read_runs(self, batch, parts: dict, has_boundary: bool) -> dict:
        """Each requesting run's clock, limits, domain and inflow as rows of arrays (runs not
        asking stay inactive: no limit, no inflow), the batch's time steps and regions set,
        and the boards' poses read into :attr:`pose`."""
        k = self.runs
        rows = dict(active=np.zeros(k, dtype=np.bool_), dt=np.zeros(k), start=np.zeros(k),
                    done=np.zeros(k), low=np.full(k, -np.inf), high=np.full(k, np.inf),
                    speed_limit=np.full(k, np.inf), domain_min=np.zeros((k, 3)),
                    domain_max=np.zeros((k, 3)), with_inflow=np.zeros(k, dtype=np.bool_),
                    upstream=np.zeros(k), inflow_speed=np.zeros(k), inflow_dx=np.ones(k),
                    upstream_start=np.zeros(k))
        com, com_velocity, omega_body, orientation = self.pose
        for r, part in parts.items():
            sim = part.sim
            rows["active"][r] = True
            rows["dt"][r] = batch.dts_host[r] = sim.config.time.dt
            rows["start"][r] = sim.start_time
            rows["done"][r] = sim.steps
            rows["low"][r], rows["high"][r], rows["speed_limit"][r] = part.limits
            rows["domain_min"][r], rows["domain_max"][r] = part.domain
            if has_boundary:
                batch.regions_host[r] = part.region
                boundary = sim.open_boundary
                if boundary.feeding:
                    rows["with_inflow"][r] = True
                    rows["upstream"][r] = boundary.upstream_z
                    rows["inflow_speed"][r] = boundary.inflow.speed
                    rows["inflow_dx"][r] = boundary.dx
                    rows["upstream_start"][r] = boundary.upstream_start
            if sim.board is not None:
                b = sim.board.body
                com[r], com_velocity[r] = b.center_of_mass, b.com_velocity
                omega_body[r], orientation[r] = b.omega_body, b.orientation
        return rows

    def execute(self, batch, requests: dict) -> None:
        """Take min(k) steps of every requesting run (``requests[r]`` = (part, k)) and
        leave each run's results in its part (``BatchedSteps.result``)."""
        parts = {r: request[0] for r, request in requests.items()}
        steps_asked = min(request[1] for request in requests.values())
        boards = {r: p.sim.board is not None for r, p in parts.items()}
        boundaries = {r: p.sim.open_boundary is not None for r, p in parts.items()}
        if len(set(boards.values())) > 1 or len(set(boundaries.values())) > 1:
            raise BatchError("the runs of a batch differ in having a board or an open "
                              "boundary; batch only runs of the same scene")
        has_board = next(iter(boards.values()))
        has_boundary = next(iter(boundaries.values()))
        rows = self._read_runs(batch, parts, has_boundary)
        active, dt, upstream = rows["active"], rows["dt"], rows["upstream"]
        com, com_velocity, omega_body, orientation = self.pose
        board_list = self._board_list(parts) if has_board else None
        paper = batch.paper_of(parts) if has_board else False
        k = self.runs
        touching = np.zeros(k, dtype=np.int64)
        outside = np.zeros(k, dtype=np.bool_)
        removed = np.zeros(k, dtype=np.int64)
        particle_steps = np.zeros(k, dtype=np.int64)
        why, whole, stats, loads = EXIT_DONE, 0, None, None
        for j in range(steps_asked):
            released = is_released(rows["start"] + (rows["done"] + j) * dt)
            if has_board:
                place_frames(active, com, com_velocity, omega_body, orientation, board_list,
                             batch.frames_host)
            loads = batch.device_forces(paper)
            batch.count_phase("forces")
            if has_board:
                advance_boards(dt, released, active, loads, com, com_velocity, omega_body,
                               orientation, board_list, touching, outside, rows["domain_min"],
                               rows["domain_max"])
            stats = stats_vectors(batch.device_advance())  # (in StepStats' order)
            batch.count_phase("advance")
            if any(needs_the_watchdog(stats[r], rows["low"][r], rows["high"][r],
                                      rows["speed_limit"][r]) for r in np.flatnonzero(active)):
                why = EXIT_AFTER_UPDATE  # every run finishes this step in Python
                break
            if has_boundary:
                counts = batch.device_boundary()
                batch.count_phase("boundary")
                removed += counts[:, 1]
                upstream += rows["inflow_speed"] * dt  # (0 without an inflow)
                due = rows["with_inflow"] & (upstream - rows["inflow_dx"]
                                             >= rows["upstream_start"] - 1e-12)
                for r in np.flatnonzero(due):
                    # the run's inflow lays its layer here (OpenBoundary.lay_due_layers, on the
                    # device), as a step taken alone lays it at the end of the step
                    boundary = parts[r].sim.open_boundary
                    boundary.upstream_z = float(upstream[r])
                    parts[r].stepper.lay_due_layers(boundary)
                    upstream[r] = boundary.upstream_z
            particle_steps += batch.counts
            whole += 1
            if (active & outside).any():
                why = EXIT_BOARD_OUTSIDE
                break
        updates = whole + (1 if why == EXIT_AFTER_UPDATE else 0)
        for r, part in parts.items():
            part.result = (why, whole, updates,
                           np.zeros(N_STEP_STATS) if stats is None else stats[r].copy(),
                           int(removed[r]),
                           float(upstream[r]) if rows["with_inflow"][r] else None,
                           int(touching[r]),
                           None if loads is None else (paper, loads[r].copy()),
                           int(particle_steps[r]))

"""Many steps of a run in one compiled call: the step of :meth:`Simulation.step`, without Python.

One call of :func:`advance_steps` advances a run on the CPU backend by up to k steps, each the
same sequence of the same kernels as :meth:`surfview.simulation.simulation.Simulation.step`: the
walls chosen again when the water may have reached new ones (the parking of
:class:`surfview.physics.stepper.FluidStepper`, which puts the arrays in cell order), the
board's particles placed from its pose, the pair list (kept over steps and filtered,
:class:`surfview.physics.kept_pairs.VerletPairs`), the boundary pressure and the
momentum equation, the board's step (loads, contact, controller, weight shift, rigid body:
:func:`surfview.simulation.board.advance_board`), the kick, the continuity equation and the
drift, the open boundary's rules with the removal of the particles that leave, and the
watchdog's statistics. The results are those of the step-by-step loop bit for bit
(``tests/simulation/test_compiled_steps.py``).

A call returns early, and Python takes over, whenever the step needs something only Python
does, at a defined point of the step:

* before a step: the candidates of the pair list fill it (its capacity grows);
* after the fluid's update (:data:`EXIT_AFTER_UPDATE`): a statistic that the watchdog acts on
  (a density outside the band, a particle outside the domain, a speed past the limit, a value
  not finite); Python does the rest of that step as it always does (removals, the open
  boundary) and its checks then report it;
* after the open boundary's rules (:data:`EXIT_LAYER_DUE`): the inflow must lay a new layer
  (an append, which may grow the arrays);
* after a whole step: the board has left the domain.

Between calls Python runs what is per sample or per frame: observers, the viewer's changes
(which write the live values, :mod:`surfview.control.gains`), the schedules.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..physics import fluid, regularisation
from ..physics.kept_pairs import (
    KEPT_BUILT,
    KEPT_OFFSET,
    KEPT_VALID,
    candidate_kinds,
    filter_pairs,
    list_is_stale,
    start_list,
)
from ..physics.neighbours import bin_particles, cell_indices, chunk_length, list_pairs, mark_needed
from ..physics.open_boundary import apply_free_boundary
from ..physics.particles import BODY, compact_rows
from ..physics.rigid_body import (
    HOLD_CODES,
    POSE_SIZE,
    Hold,
    matvec,
    place_points,
    quat_to_matrix,
    resultant,
    store_pose,
)
from ..physics.stepper import (
    N_STEP_STATS,
    STEP_MAX_DENSITY,
    STEP_MAX_SPEED,
    STEP_MIN_DENSITY,
    STEP_NOT_FINITE,
    STEP_OUTSIDE,
    largest_moving_speed,
    reduce_stats,
)
from . import watchdog
from .board import BoardArrays, advance_board, is_released

# why a call returned (counters[COUNT_EXIT])
EXIT_DONE = 0  # k steps, all whole
EXIT_CAPACITY = 2  # before a step: the pair list is full
EXIT_AFTER_UPDATE = 3  # a step ended after its update: the watchdog's statistic needs Python
EXIT_LAYER_DUE = 4  # a step ended after the open boundary's rules: an inflow layer is due
EXIT_BOARD_OUTSIDE = 5  # after a whole step: the board's frame origin left the domain

# the counters array, in and out
(COUNT_EXIT, COUNT_WHOLE_STEPS, COUNT_N, COUNT_ACTIVE, COUNT_REMOVED, COUNT_PARTICLE_STEPS,
 COUNT_TOUCHING, COUNT_BODY, COUNT_PARKED, COUNT_BUILDS) = range(10)
N_COUNTS = 10


@nb.njit(cache=True, nogil=True)
def needs_the_watchdog(stats, rho_low, rho_high, speed_limit) -> bool:
    """Whether a step's statistics (``stats``, at the STEP_* indices of
    :func:`~surfview.physics.stepper.reduce_stats`) need the watchdog, which runs in Python: a
    value not finite, a coordinate outside the domain, a density outside rho_low..rho_high, a
    speed past the limit. A compiled call (of one run or
    of a cuda batch) ends after the update of such a step."""
    return (stats[STEP_NOT_FINITE] > 0 or stats[STEP_OUTSIDE] > 0
            or stats[STEP_MIN_DENSITY] < rho_low or stats[STEP_MAX_DENSITY] > rho_high
            or stats[STEP_MAX_SPEED] > speed_limit)


@nb.njit(cache=True, nogil=True)
def outside_box(point, lower, upper) -> bool:
    """Whether ``point`` [3] lies outside lower..upper along some axis (a board's frame origin
    against domain.min..max: a compiled call ends after the step that took it there)."""
    for d in range(3):
        if point[d] < lower[d] or point[d] > upper[d]:
            return True
    return False


@nb.njit(cache=True, nogil=True)
def _body_index(kind, m, out):
    """The board particles among the first m, in order, into ``out``; how many."""
    count = 0
    for i in range(m):
        if kind[i] == BODY:
            out[count] = i
            count += 1
    return count


@nb.njit(cache=True, nogil=True)
def _permute(order, n, field, scratch):
    """field[k] = field[order[k]] for k < n (rows), through ``scratch``."""
    for k in range(n):
        scratch[k] = field[order[k]]
    for k in range(n):
        field[k] = scratch[k]


@nb.njit(cache=True, nogil=True)
def park_walls(n, pos, vel, rho, mass, kind, ids, local, origin, cell_size, dims, reach,
               marks, marks_work, cell_of, cell_start, fluid_before, order, sorted_pos,
               sorted_kind, box):
    """:meth:`FluidStepper.park_walls` compiled: bin all n particles, mark those that take
    part (:func:`mark_needed`) and put the arrays in cell order, those first, the parked walls
    after them. Returns how many take part."""
    cell_indices(pos[:n], origin, cell_size, dims, cell_of[:n])
    bin_particles(pos[:n], kind[:n], dims, cell_of[:n], cell_start, fluid_before, order[:n],
                  sorted_pos[:n], sorted_kind[:n], box)
    needed = np.empty(n, dtype=np.bool_)
    mark_needed(cell_of[:n], kind[:n], box[3:6], reach, marks, marks_work, needed)
    perm = np.empty(n, dtype=np.int64)
    front = 0
    for s in range(n):
        if needed[order[s]]:
            perm[front] = order[s]
            front += 1
    back = front
    for s in range(n):
        if not needed[order[s]]:
            perm[back] = order[s]
            back += 1
    vectors = np.empty((n, 3))
    _permute(perm, n, pos, vectors)
    _permute(perm, n, vel, vectors)
    _permute(perm, n, local, vectors)
    scalars = np.empty(n)
    _permute(perm, n, rho, scalars)
    _permute(perm, n, mass, scalars)
    _permute(perm, n, kind, np.empty(n, dtype=kind.dtype))
    _permute(perm, n, ids, np.empty(n, dtype=ids.dtype))
    return front


@nb.njit(cache=True, nogil=True)
def advance_steps(
        max_steps, dt, start_time, steps, n_threads, counters, stats, moved, park_distance,
        park_reach, marks, marks_work,
        # the particles (whole buffers; rows [0, n) live, [0, active) stepped)
        pos, vel, rho, mass, kind, ids, local,
        # the stepper's work buffers
        acc, body_pressure, drho, p_over_rho2, volume, weight, p_sum, g_sum, moments,
        density_gradient, shift, body_motion,
        body_index, constants, lower, upper, paper_coupling,
        # the neighbour grid (the step's pair list: order, pairs, count)
        origin, cell_size, dims, reach, radius, cell_of, cell_start, fluid_before, order,
        sorted_pos, sorted_kind, box, pairs, count, solid_from, chunk_len,
        # the pair list kept over steps (VerletPairs: its state, its buffers) and its
        # candidates' grid
        kept, skin, kept_kinds, built_ids, where, current, built_pos, c_origin, c_cell_size,
        c_dims, c_reach,
        c_radius, c_cell_of, c_cell_start, c_fluid_before, c_order, c_sorted_pos,
        c_sorted_kind, c_box, c_pairs, c_count, c_solid_from,
        # the board (has_board False: the rest of this group is not read)
        has_board, hold_relaxing, planar, paper_scale, com, com_velocity, omega_body,
        orientation, board, domain_min, domain_max,
        # the open boundary (has_boundary False: not read)
        has_boundary, region_lower, region_upper, boundary_h, rho0, buffer_z_min, keep,
        has_inflow, upstream, inflow_speed, inflow_dx, upstream_start,
        # the watchdog's limits: a statistic past one of them ends the call
        rho_low, rho_high, speed_limit):
    """Up to ``max_steps`` steps of fixed length dt (see the module docstring).

    ``counters`` (:data:`N_COUNTS`) carries n, the active count and the board particles'
    count in and out, and returns why the call ended, the whole steps taken, the particles
    removed by the open boundary, the particle-steps (each whole step adds n after its open
    boundary) and the contact's touching pairs of the last board step. ``stats`` [6] gets the
    last step's statistics; ``moved`` [1] is the parking's travelled distance, ``upstream`` [1]
    the inflow buffer's most upstream layer, ``com`` .. ``orientation`` the board's state
    (written back in place). The time before step j is start_time + (steps + j) dt.
    """
    n = counters[COUNT_N]
    m = counters[COUNT_ACTIVE]
    n_body = counters[COUNT_BODY]
    counters[COUNT_EXIT] = EXIT_DONE
    counters[COUNT_WHOLE_STEPS] = 0
    counters[COUNT_REMOVED] = 0
    counters[COUNT_PARTICLE_STEPS] = 0
    counters[COUNT_PARKED] = 0
    counters[COUNT_BUILDS] = 0
    rotation = quat_to_matrix(orientation)
    pose = np.empty(POSE_SIZE)  # the board's pose as place_points reads it
    needs_moments = fluid.moments_needed(constants)
    no_weights = np.zeros(0)
    fluid_load = np.zeros(6)
    for j in range(max_steps):
        t = start_time + (steps + j) * dt
        released = is_released(t)
        # the board's particles where its pose says (BoardSystem.place_particles)
        if has_board:
            store_pose(pose, rotation, com, com_velocity, omega_body, board.com_local)
            place_points(local, body_index[:n_body], pose, pos, vel)
        if moved[0] >= park_distance:
            # the walls chosen again, the arrays in cell order (FluidStepper.park_walls;
            # after the placement, as compute_forces follows place_particles)
            m = park_walls(n, pos, vel, rho, mass, kind, ids, local, origin, cell_size, dims,
                           park_reach, marks, marks_work, cell_of, cell_start, fluid_before,
                           order, sorted_pos, sorted_kind, box)
            moved[0] = 0.0
            kept[KEPT_VALID] = 0.0
            n_body = _body_index(kind, m, body_index)
            counters[COUNT_PARKED] += 1
        # the pair list (VerletPairs.refresh): the candidates built again when they may miss
        # a pair (NeighbourGrid.build of radius 2h + skin), then filtered to the pairs within 2h
        p_m, k_m = pos[:m], kind[:m]
        if list_is_stale(kept, skin, p_m, k_m, ids[:m], built_ids, where, current, built_pos):
            ck = kept_kinds[:m]
            candidate_kinds(k_m, ck)
            cell_indices(p_m, c_origin, c_cell_size, c_dims, c_cell_of[:m])
            bin_particles(p_m, ck, c_dims, c_cell_of[:m], c_cell_start, c_fluid_before,
                          c_order[:m], c_sorted_pos[:m], c_sorted_kind[:m], c_box)
            box_origin = c_origin + c_box[0:3] * c_cell_size
            most, max_offset = list_pairs(c_cell_of[:m], c_cell_start, c_fluid_before,
                                           c_order[:m], c_sorted_pos[:m], c_sorted_kind[:m],
                                           box_origin, c_box[3:6], c_cell_size, c_reach,
                                           c_radius, c_pairs[:m], c_count[:m],
                                           c_solid_from[:m])
            if most > c_pairs.shape[1]:
                kept[KEPT_VALID] = 0.0  # (the build is incomplete)
                counters[COUNT_EXIT] = EXIT_CAPACITY
                break
            start_list(kept, p_m, ids[:m], built_ids, current, built_pos, max_offset)
            counters[COUNT_BUILDS] += 1
        built = int(kept[KEPT_BUILT])
        filter_pairs(p_m, k_m, c_order[:built], c_pairs[:built], c_count[:built],
                     c_solid_from[:built], current[:built], radius, order[:m], pairs[:m],
                     count[:m], solid_from[:m])
        chunk_len[0] = chunk_length(int(kept[KEPT_OFFSET]), m, n_threads)
        cl = chunk_len[0]
        o_m, pr_m, c_m, s_m = order[:m], pairs[:m], count[:m], solid_from[:m]
        # the forces (FluidStepper.compute_forces)
        fluid.boundary_pressure(p_m, rho[:m], k_m, o_m, pr_m, c_m, s_m, cl, constants,
                                body_motion, weight[:m], p_sum[:m], g_sum[:m], p_over_rho2[:m],
                                volume[:m], mass[:m])
        fluid.momentum(p_m, vel[:m], rho[:m], mass[:m], k_m, p_over_rho2[:m], o_m, pr_m, c_m,
                       s_m, cl, constants, acc[:m])
        if paper_coupling:
            fluid.paper_body_pressure(p_m, mass[:m], k_m, p_over_rho2[:m], o_m, pr_m, c_m, s_m,
                                      cl, constants.h, body_pressure[:m])
        # the board's step (BoardSystem.advance)
        if has_board:
            if paper_coupling:
                resultant(body_pressure[:m], no_weights, paper_scale, body_index[:n_body], pos,
                          com, fluid_load)
            else:
                resultant(acc[:m], mass[:n], 1.0, body_index[:n_body], pos, com, fluid_load)
            hold = 0 if released else hold_relaxing
            new_com, new_velocity, new_omega_body, new_orientation, touching = advance_board(
                dt, released, hold, planar, fluid_load, pos, vel, body_index[:n_body], com,
                com_velocity, omega_body, orientation, rotation, board, body_motion)
            com[:] = new_com
            com_velocity[:] = new_velocity
            omega_body[:] = new_omega_body
            orientation[:] = new_orientation
            rotation = quat_to_matrix(orientation)
            counters[COUNT_TOUCHING] = touching
        # the update (FluidStepper.advance)
        v_m = vel[:m]
        fluid.kick(v_m, acc[:m], k_m, dt)
        shifted = 0.0
        if needs_moments:
            regularisation.particle_moments(p_m, rho[:m], volume[:m], k_m, o_m, pr_m, c_m, s_m, cl,
                                   constants.h, moments[:m])
            shifted = regularisation.finish_moments(moments[:m], v_m, k_m, constants, dt,
                                           density_gradient[:m], shift[:m])
        fluid.continuity(p_m, v_m, rho[:m], volume[:m], density_gradient, k_m, o_m, pr_m, c_m,
                         cl, constants, drho[:m])
        if constants.shifting > 0.0:
            regularisation.apply_shift(p_m, shift[:m], k_m)
        raw = fluid.drift_and_update(p_m, v_m, acc[:m], rho[:m], drho[:m], k_m, dt, lower,
                                     upper, 4 * n_threads)
        moved[0] += dt * largest_moving_speed(v_m, k_m) + shifted
        reduce_stats(raw, stats)
        if needs_the_watchdog(stats, rho_low, rho_high, speed_limit):
            counters[COUNT_EXIT] = EXIT_AFTER_UPDATE
            break
        # the open boundary (OpenBoundary.update)
        if has_boundary:
            converted, removed = apply_free_boundary(pos[:n], kind[:n], rho[:n], region_lower,
                                                     region_upper, boundary_h, rho0,
                                                     buffer_z_min, keep[:n])
            if removed:
                n = compact_rows(keep[:n], n, pos, vel, rho, mass, kind, ids, local)
                m -= removed  # (only moving particles leave, and they lie in [0, active))
                counters[COUNT_REMOVED] += removed
                n_body = _body_index(kind, m, body_index)
            if has_inflow:
                upstream[0] += inflow_speed * dt
                if upstream[0] - inflow_dx >= upstream_start - 1e-12:
                    counters[COUNT_EXIT] = EXIT_LAYER_DUE
                    break
        counters[COUNT_PARTICLE_STEPS] += n
        counters[COUNT_WHOLE_STEPS] += 1
        if has_board and outside_box(com - matvec(rotation, board.com_local), domain_min,
                                     domain_max):
            counters[COUNT_EXIT] = EXIT_BOARD_OUTSIDE
            break
    counters[COUNT_N] = n
    counters[COUNT_ACTIVE] = m
    counters[COUNT_BODY] = n_body


class CompiledSteps:
    """Runs :func:`advance_steps` for a :class:`~surfview.simulation.simulation.Simulation` on
    the CPU backend, its arrays taken from the run's objects and the results given back to them.

    :meth:`advance` leaves the objects (particles, stepper, neighbour grid, board, open
    boundary) as the step-by-step loop would after the same whole steps, and says where the
    call stopped; the caller finishes a step cut short (:data:`EXIT_AFTER_UPDATE`,
    :data:`EXIT_LAYER_DUE`) and runs a step itself after :data:`EXIT_CAPACITY`.
    """

    lockstep = False  # a single step may as well be taken by Simulation.step

    def __init__(self, sim):
        self.sim = sim
        self.counters = np.zeros(N_COUNTS, dtype=np.int64)
        self.stats = np.zeros(N_STEP_STATS)
        self.moved = np.zeros(1)
        self.upstream = np.zeros(1)
        self.chunk_len = np.zeros(1, dtype=np.int64)
        self._no_keep = np.ones(1, dtype=np.bool_)
        config = sim.config
        # what a run does not change: the watchdog's limits and the domain the board must stay in
        lo, hi = watchdog.density_limits(config)
        self._limits = (lo, hi, config.watchdog.max_speed_fraction * config.physics.sound_speed)
        self._domain = (np.asarray(config.domain.min, dtype=np.float64),
                        np.asarray(config.domain.max, dtype=np.float64))
        self._no_board = self._absent_board() if sim.board is None else None
        self.calls = 0  # calls of advance_steps so far
        self.steps = 0  # whole steps they took

    def _absent_board(self) -> tuple:
        """The board's part of the arguments for a run without one: never read, of the board's
        types, so that one compiled specialization serves both."""
        z3 = np.zeros(3)
        no_state = np.zeros(1)
        board = BoardArrays(
            z3.copy(), 1.0, np.eye(3), np.eye(3), 0.0, z3.copy(), z3.copy(), np.zeros((1, 3)),
            np.zeros(2, dtype=np.int64), z3.copy(), np.ones(3, dtype=np.int64), 1.0, 0.0, 0.0,
            False, z3.copy(), z3.copy(), False, no_state, 0, no_state.copy(), np.zeros(9),
            np.zeros((5, 6)), np.zeros(3))
        return (False, 0, False, 1.0, z3, z3.copy(), z3.copy(), np.array([1.0, 0, 0, 0]),
                board, *self._domain)

    def advance(self, max_steps: int, dt: float) -> tuple[int, int, int]:
        """Up to ``max_steps`` steps; returns (why it stopped, the whole steps taken, the fluid
        updates done: the whole steps plus one for a step cut short after its update)."""
        sim = self.sim
        stepper, state, grid = sim.stepper, sim.stepper.state, sim.stepper.grid
        board, boundary = sim.board, sim.open_boundary
        buffers = state.buffers
        work = stepper.work_buffers
        n = state.n
        c = self.counters
        c[COUNT_N] = n
        c[COUNT_ACTIVE] = stepper.active
        body_index = np.array(stepper.body_index, dtype=np.int64)
        c[COUNT_BODY] = len(body_index)
        self.moved[0] = stepper.moved
        if grid.room < n:
            grid.resize(n)  # (room for all n: the parking bins them all)
        kept = stepper.kept_pairs
        kept.resize(n, state.id_bound)
        grid.fit_capacity(kept.candidates.capacity)
        cand = kept.candidates
        cb, kb = cand.buffers, kept.buffers
        if board is not None:
            b = board.body
            # (copies: the body keeps value semantics, set_motion takes the results)
            com, com_velocity = b.center_of_mass.copy(), b.com_velocity.copy()
            omega_body, orientation = b.omega_body.copy(), b.orientation.copy()
            board_args = (True, HOLD_CODES[board.relaxation_hold], b.planar, board.fluid_scale,
                          com, com_velocity, omega_body, orientation, board.step_arrays(),
                          *self._domain)
        else:
            board_args = self._no_board
        if boundary is not None:
            inflow = boundary.inflow
            has_inflow = inflow is not None and boundary.upstream_z is not None
            self.upstream[0] = boundary.upstream_z if has_inflow else 0.0
            boundary_args = (True, boundary.lower, boundary.upper, boundary.h, boundary.rho0,
                             boundary.buffer_z_min(), boundary.keep_buffer(n), has_inflow,
                             self.upstream,
                             inflow.speed if has_inflow else 0.0, boundary.dx,
                             boundary.upstream_start if has_inflow else 0.0)
        else:
            boundary_args = (False, stepper.lower, stepper.upper, 0.0, 0.0, 0.0, self._no_keep,
                             False, self.upstream, 0.0, 0.0, 0.0)
        gb = grid.buffers
        marks, marks_work = stepper.park_marks
        advance_steps(
            max_steps, dt, sim.start_time, sim.steps, nb.get_num_threads(), c, self.stats,
            self.moved, 0.9 * stepper.skin, stepper.reach, marks, marks_work,
            buffers["pos"], buffers["vel"], buffers["rho"], buffers["mass"], buffers["kind"],
            buffers["ids"], buffers["local"],
            work["acc"], work["body_pressure"], work["drho"], work["p_over_rho2"],
            work["volume"], work["_weight"], work["_p_sum"], work["_g_sum"], work["moments"],
            work["density_gradient"], work["shift"],
            stepper.body_motion, body_index, stepper.constants, stepper.lower, stepper.upper,
            stepper.paper_coupling,
            grid.origin, grid.cell_size, grid.dims, grid.reach, grid.radius, gb["cell_of"],
            grid.cell_start, grid.fluid_before, gb["order"], gb["sorted_pos"],
            gb["sorted_kind"], grid.box, gb["pairs"], gb["count"], gb["solid_from"],
            self.chunk_len,
            kept.state, kept.skin, kb["kinds"], kb["built_ids"], kb["where"], kb["current"],
            kb["built_pos"], cand.origin,
            cand.cell_size, cand.dims, cand.reach, cand.radius, cb["cell_of"], cand.cell_start,
            cand.fluid_before, cb["order"], cb["sorted_pos"], cb["sorted_kind"], cand.box,
            cb["pairs"], cb["count"], cb["solid_from"],
            *board_args, *boundary_args, *self._limits)
        why, whole = int(c[COUNT_EXIT]), int(c[COUNT_WHOLE_STEPS])
        kept.builds += int(c[COUNT_BUILDS])
        self.calls += 1
        self.steps += whole
        updates = whole + (1 if why in (EXIT_AFTER_UPDATE, EXIT_LAYER_DUE) else 0)
        # give the results back to the objects, as the step-by-step loop leaves them
        if updates:
            grid.chunk_len = int(self.chunk_len[0])
        state.resize(int(c[COUNT_N]))  # (fewer after removals: compacted in place)
        stepper.after_compiled_steps(int(c[COUNT_ACTIVE]), float(self.moved[0]), updates)
        if updates and grid.order.shape[0] != stepper.active:
            grid.resize(stepper.active)
        if boundary is not None:
            boundary.removed += int(c[COUNT_REMOVED])
            if boundary_args[7]:
                boundary.upstream_z = float(self.upstream[0])
        if board is not None and updates:
            board.touching = int(c[COUNT_TOUCHING])
            released = is_released(sim.start_time + (sim.steps + updates - 1) * dt)
            b.held = Hold.FREE if released else board.relaxation_hold
            b.set_motion(com, com_velocity, omega_body, orientation)
        sim.particle_steps += int(c[COUNT_PARTICLE_STEPS])
        return why, whole, updates

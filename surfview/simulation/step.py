"""The CPU backend's step, written once: :func:`take_step` over the run's records.

One step, at time t and of length dt (paper Fig. 3 for the board), in this order:

1. the board's particles placed where its pose says, with its rigid-body velocity;
2. the walls chosen again when the water may have reached new ones (:func:`choose_walls`,
   which puts the arrays in cell order, the parked walls last;
   :class:`surfview.physics.stepper.FluidStepper` says why);
3. the pair list (:func:`refresh_pairs`: kept over steps and filtered,
   :class:`surfview.physics.kept_pairs.VerletPairs`);
4. the boundary pressure and the momentum equation (:mod:`surfview.physics.fluid`);
5. the board's step from the fluid's load: contact, controller, weight shift, rigid body
   (:func:`step_board`, :func:`surfview.simulation.board.advance_board`);
6. the kick, the moments where a regularisation needs them, the continuity equation with the
   new velocities, the shift and the drift (:mod:`surfview.physics.stepper` says why in this
   order), and the step's statistics;
7. the open boundary's rules, with the removal of the particles that leave, and the inflow's
   advance (:func:`open_boundary_rules`).

:meth:`surfview.simulation.simulation.Simulation.step` takes one such step and
:func:`surfview.simulation.compiled_steps.advance_steps` many in one call; the per-phase
timing of ``benchmarks/run.py`` is this function's own (``StepArrays.laps``).

A step returns early, and Python takes over, where it needs something only Python does, at a
defined point: before the pairs, when the list is full (:data:`EXIT_CAPACITY`: the list
grows); after the update, when a statistic needs the watchdog (:data:`EXIT_AFTER_UPDATE`:
removals, then the open boundary); after the open boundary, when an inflow layer is due
(:data:`EXIT_LAYER_DUE`: an append, which may grow the arrays); after a whole step, when
the board has left the domain (:data:`EXIT_BOARD_OUTSIDE`).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numba as nb
import numpy as np

from ..physics import fluid, regularisation, riemann
from ..physics.fluid import FluidConstants
from ..physics.kept_pairs import (
    KEPT_BUILT,
    KEPT_OFFSET,
    KEPT_VALID,
    KeptArrays,
    candidate_kinds,
    filter_pairs,
    list_is_stale,
    start_list,
)
from ..physics.neighbours import (
    GridArrays,
    bin_particles,
    cell_indices,
    chunk_length,
    list_pairs,
    mark_needed,
)
from ..physics.open_boundary import apply_free_boundary
from ..physics.particles import BODY, ParticleArrays, compact_rows
from ..physics.rigid_body import (
    POSE_SIZE,
    matvec,
    place_points,
    quat_to_matrix,
    resultant,
    store_pose,
)
from ..physics.stepper import (
    STEP_MAX_DENSITY,
    STEP_MAX_SPEED,
    STEP_MIN_DENSITY,
    STEP_NOT_FINITE,
    STEP_OUTSIDE,
    WorkArrays,
    largest_moving_speed,
    reduce_stats,
)
from .board import advance_board, is_released

# why a step (or a compiled call) ended (counters[COUNT_EXIT])
EXIT_DONE = 0  # the step (every step of the call) is whole
EXIT_CAPACITY = 2  # before the pairs: the pair list is full
EXIT_AFTER_UPDATE = 3  # after the update: the watchdog's statistic needs Python
EXIT_LAYER_DUE = 4  # after the open boundary's rules: an inflow layer is due
EXIT_BOARD_OUTSIDE = 5  # after a whole step: the board's frame origin left the domain

# the counters array, in and out
(COUNT_EXIT, COUNT_WHOLE_STEPS, COUNT_N, COUNT_ACTIVE, COUNT_REMOVED, COUNT_PARTICLE_STEPS,
 COUNT_TOUCHING, COUNT_BODY, COUNT_PARKED, COUNT_BUILDS, COUNT_PARTNERS) = range(11)
N_COUNTS = 11  # (COUNT_PARTNERS: after EXIT_CAPACITY, the most partners a slot needed)

# the phases a timed step accumulates its wall time under (StepArrays.laps)
PHASES = ("board", "reorder", "neighbours", "boundary", "momentum", "moments", "continuity",
          "update", "open_boundary")
(PHASE_BOARD, PHASE_REORDER, PHASE_NEIGHBOURS, PHASE_BOUNDARY, PHASE_MOMENTUM, PHASE_MOMENTS,
 PHASE_CONTINUITY, PHASE_UPDATE, PHASE_OPEN_BOUNDARY) = range(len(PHASES))


class StepArrays(NamedTuple):
    """The run's fluid side as :func:`take_step` reads and writes it, by name
    (:meth:`surfview.simulation.compiled_steps.CompiledSteps.records` makes it)."""

    particles: ParticleArrays  # the whole buffers: rows [0, n) live, [0, active) stepped
    work: WorkArrays           # the step's per-particle results
    grid: GridArrays           # the step's pair list (and the walls' binning)
    kept: KeptArrays           # the pair list kept over steps and its candidates
    constants: FluidConstants
    lower: np.ndarray          # [3] the domain, for the statistics
    upper: np.ndarray          # [3]
    paper_coupling: bool       # collect paper Eq. 20's pressure sum on board particles
    body_index: np.ndarray     # the board particles' rows (COUNT_BODY of them)
    parking: bool              # far walls sit out (else every wall takes part)
    park_distance: float       # the walls are chosen again once the particles may have moved it
    park_reach: int            # cells: a wall takes part within them of a moving particle
    marks: np.ndarray          # per-cell scratch of the walls' choice
    marks_work: np.ndarray
    moved: np.ndarray          # [1] how far the moving particles may have gone since
    chunk_len: np.ndarray      # [1] the force loops' chunk length (race-free colouring)
    n_threads: int
    stats: np.ndarray          # [N_STEP_STATS] the last step's statistics (STEP_*)
    rho_low: float             # the watchdog's limits: a statistic past one of them ends a step
    rho_high: float
    speed_limit: float
    timed: bool                # accumulate each phase's wall time into laps
    laps: np.ndarray           # [len(PHASES)] s


@nb.njit(cache=False)
def _clock() -> float:
    """time.perf_counter() from compiled code (object mode for a moment: timed steps only;
    not cached, and without nogil, which numba refuses for object-mode code)."""
    with nb.objmode(now="float64"):
        now = time.perf_counter()
    return now


@nb.njit(cache=True, nogil=True)
def _lap(run, phase, since):
    """Add the wall time since ``since`` to ``run.laps[phase]`` when the step is timed; now."""
    if not run.timed:
        return 0.0
    now = _clock()
    run.laps[phase] += now - since
    return now


@nb.njit(cache=True, nogil=True)
def needs_the_watchdog(stats, rho_low, rho_high, speed_limit) -> bool:
    """Whether a step's statistics (``stats``, at the STEP_* indices of
    :func:`~surfview.physics.stepper.reduce_stats`) need the watchdog, which runs in Python: a
    value not finite, a coordinate outside the domain, a density outside rho_low..rho_high, a
    speed past the limit. A step (of one run or of a cuda batch) ends after its update then."""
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
def choose_walls(run, counters):
    """The walls that take part, chosen again (see ``FluidStepper``): bin all n particles,
    mark those within ``park_reach`` cells of a moving one (every wall without parking) and
    put the arrays in cell order, those first, the parked walls after them. The pair list is
    built again at the next refresh; the active count and the board's rows follow."""
    p, g = run.particles, run.grid
    n = counters[COUNT_N]
    cell_indices(p.pos[:n], g.origin, g.cell_size, g.dims, g.cell_of[:n])
    bin_particles(p.pos[:n], p.kind[:n], g.dims, g.cell_of[:n], g.cell_start, g.fluid_before,
                  g.order[:n], g.sorted_pos[:n], g.sorted_kind[:n], g.box)
    needed = np.ones(n, dtype=np.bool_)
    if run.parking:
        mark_needed(g.cell_of[:n], p.kind[:n], g.box[3:6], run.park_reach, run.marks,
                    run.marks_work, needed)
    perm = np.empty(n, dtype=np.int64)
    front = 0
    for s in range(n):
        if needed[g.order[s]]:
            perm[front] = g.order[s]
            front += 1
    back = front
    for s in range(n):
        if not needed[g.order[s]]:
            perm[back] = g.order[s]
            back += 1
    vectors = np.empty((n, 3))
    _permute(perm, n, p.pos, vectors)
    _permute(perm, n, p.vel, vectors)
    _permute(perm, n, p.local, vectors)
    scalars = np.empty(n)
    _permute(perm, n, p.rho, scalars)
    _permute(perm, n, p.mass, scalars)
    _permute(perm, n, p.kind, np.empty(n, dtype=p.kind.dtype))
    _permute(perm, n, p.ids, np.empty(n, dtype=p.ids.dtype))
    run.moved[0] = 0.0
    run.kept.state[KEPT_VALID] = 0.0
    counters[COUNT_ACTIVE] = front
    counters[COUNT_BODY] = _body_index(p.kind, front, run.body_index)
    counters[COUNT_PARKED] += 1


@nb.njit(cache=True, nogil=True)
def refresh_pairs(run, counters) -> int:
    """The step's pair list into ``run.grid`` for the m active particles
    (:meth:`VerletPairs.refresh`): the candidates built again when they may miss a pair
    (radius 2h + skin), then filtered to the pairs within 2h. Returns 0, or the most partners
    a slot needs when that is more than the candidates' list holds (nothing is listed)."""
    p, g, kept = run.particles, run.grid, run.kept
    c = kept.candidates
    m = counters[COUNT_ACTIVE]
    p_m, k_m = p.pos[:m], p.kind[:m]
    if list_is_stale(kept.state, kept.skin, p_m, k_m, p.ids[:m], kept.built_ids, kept.where,
                     kept.current, kept.built_pos):
        ck = kept.kinds[:m]
        candidate_kinds(k_m, ck)
        cell_indices(p_m, c.origin, c.cell_size, c.dims, c.cell_of[:m])
        bin_particles(p_m, ck, c.dims, c.cell_of[:m], c.cell_start, c.fluid_before,
                      c.order[:m], c.sorted_pos[:m], c.sorted_kind[:m], c.box)
        box_origin = c.origin + c.box[0:3] * c.cell_size
        most, max_offset = list_pairs(c.cell_of[:m], c.cell_start, c.fluid_before, c.order[:m],
                                      c.sorted_pos[:m], c.sorted_kind[:m], box_origin,
                                      c.box[3:6], c.cell_size, c.reach, c.radius, c.pairs[:m],
                                      c.count[:m], c.solid_from[:m])
        if most > c.pairs.shape[1]:
            kept.state[KEPT_VALID] = 0.0  # (the build is incomplete)
            return most
        start_list(kept.state, p_m, p.ids[:m], kept.built_ids, kept.current, kept.built_pos,
                   max_offset)
        counters[COUNT_BUILDS] += 1
    built = int(kept.state[KEPT_BUILT])
    filter_pairs(p_m, k_m, c.order[:built], c.pairs[:built], c.count[:built],
                 c.solid_from[:built], kept.current[:built], kept.radius, g.order[:m],
                 g.pairs[:m], g.count[:m], g.solid_from[:m])
    run.chunk_len[0] = chunk_length(int(kept.state[KEPT_OFFSET]), m, run.n_threads)
    return 0


@nb.njit(cache=True, nogil=True)
def boundary_pass(run, m):
    """The walls' and the board's extrapolated pressure (:func:`fluid.boundary_pressure`)."""
    p, w, g = run.particles, run.work, run.grid
    fluid.boundary_pressure(p.pos[:m], p.rho[:m], p.kind[:m], g.order[:m], g.pairs[:m],
                            g.count[:m], g.solid_from[:m], run.chunk_len[0], run.constants,
                            w.body_motion, w.weight[:m], w.p_sum[:m], w.g_sum[:m],
                            w.p_over_rho2[:m], w.volume[:m], p.mass[:m])


@nb.njit(cache=True, nogil=True)
def momentum_pass(run, m):
    """The momentum equation (:func:`fluid.momentum`, or :func:`riemann.momentum` with
    ``physics.scheme: riemann``), and with the paper's coupling Eq. 20's pressure sum on the
    board particles."""
    p, w, g = run.particles, run.work, run.grid
    cl = run.chunk_len[0]
    if run.constants.scheme == fluid.SCHEME_RIEMANN:
        riemann.wall_normals(p.pos[:m], p.kind[:m], g.order[:m], g.pairs[:m], g.count[:m],
                             g.solid_from[:m], cl, run.constants.h, w.wall_normal[:m])
        riemann.momentum(p.pos[:m], p.vel[:m], p.rho[:m], p.mass[:m], p.kind[:m],
                         w.p_over_rho2[:m], g.order[:m], g.pairs[:m], g.count[:m],
                         g.solid_from[:m], cl, run.constants, w.body_motion,
                         w.wall_normal[:m], w.acc[:m])
    else:
        fluid.momentum(p.pos[:m], p.vel[:m], p.rho[:m], p.mass[:m], p.kind[:m],
                       w.p_over_rho2[:m], g.order[:m], g.pairs[:m], g.count[:m],
                       g.solid_from[:m], cl, run.constants, w.acc[:m])
    if run.paper_coupling:
        fluid.paper_body_pressure(p.pos[:m], p.mass[:m], p.kind[:m], w.p_over_rho2[:m],
                                  g.order[:m], g.pairs[:m], g.count[:m], g.solid_from[:m], cl,
                                  run.constants.h, w.body_pressure[:m])


@nb.njit(cache=True, nogil=True)
def place_board(run, board, n_body):
    """The board's particles where its pose says, with its rigid-body velocity."""
    pose = np.empty(POSE_SIZE)
    store_pose(pose, quat_to_matrix(board.orientation), board.com, board.com_velocity,
               board.omega_body, board.arrays.com_local)
    place_points(run.particles.local, run.body_index[:n_body], pose, run.particles.pos,
                 run.particles.vel)


@nb.njit(cache=True, nogil=True)
def step_board(run, board, dt, released, counters):
    """The board's step (:func:`advance_board`) from the fluid's load on its particles this
    step (``board.coupling``: the reaction of what the fluid receives, or Eq. 20's pressure
    sum scaled), its pose written back into ``board``."""
    p, w = run.particles, run.work
    m, n_body = counters[COUNT_ACTIVE], counters[COUNT_BODY]
    index = run.body_index[:n_body]
    load = np.zeros(6)
    if run.paper_coupling:
        resultant(w.body_pressure[:m], np.zeros(0), board.fluid_scale, index, p.pos, board.com,
                  load)
    else:
        resultant(w.acc[:m], p.mass[:m], 1.0, index, p.pos, board.com, load)
    hold = 0 if released else board.hold_relaxing
    com, velocity, omega_body, orientation, touching = advance_board(
        dt, released, hold, board.planar, load, p.pos, p.vel, index, board.com,
        board.com_velocity, board.omega_body, board.orientation,
        quat_to_matrix(board.orientation), board.arrays, w.body_motion)
    board.com[:] = com
    board.com_velocity[:] = velocity
    board.omega_body[:] = omega_body
    board.orientation[:] = orientation
    counters[COUNT_TOUCHING] = touching


@nb.njit(cache=True, nogil=True)
def open_boundary_rules(run, boundary, dt, counters) -> bool:
    """The free boundary's rules (:func:`apply_free_boundary`), the particles that leave
    removed (compacted in place), and the inflow buffer advanced by dt; whether a layer is due
    (laid by Python: an append)."""
    p = run.particles
    n = counters[COUNT_N]
    converted, removed = apply_free_boundary(p.pos[:n], p.kind[:n], p.rho[:n], boundary.lower,
                                             boundary.upper, boundary.h, boundary.rho0,
                                             boundary.buffer_z_min, boundary.keep[:n])
    if removed:
        counters[COUNT_N] = compact_rows(boundary.keep[:n], n, p.pos, p.vel, p.rho, p.mass,
                                         p.kind, p.ids, p.local)
        # (only moving particles leave, and they lie in [0, active))
        counters[COUNT_ACTIVE] -= removed
        counters[COUNT_REMOVED] += removed
        counters[COUNT_BODY] = _body_index(p.kind, counters[COUNT_ACTIVE], run.body_index)
    if not boundary.has_inflow:
        return False
    boundary.upstream[0] += boundary.inflow_speed * dt
    return boundary.upstream[0] - boundary.dx >= boundary.upstream_start - 1e-12


@nb.njit(cache=True, nogil=True)
def fluid_update(run, m, dt, last):
    """Kick, the moments a regularisation reads, continuity with the new velocities, the
    shift and the drift; the step's statistics into ``run.stats`` and the distance the moving
    particles may have gone into ``run.moved``. Timed from ``last`` (the kick counts with the
    phase after it); returns the time at its end."""
    p, w, g, k = run.particles, run.work, run.grid, run.constants
    cl = run.chunk_len[0]
    p_m, v_m, rho_m, k_m = p.pos[:m], p.vel[:m], p.rho[:m], p.kind[:m]
    fluid.kick(v_m, w.acc[:m], k_m, dt)
    shifted = 0.0
    if fluid.moments_needed(k):
        regularisation.particle_moments(p_m, rho_m, w.volume[:m], k_m, g.order[:m],
                                        g.pairs[:m], g.count[:m], g.solid_from[:m], cl, k.h,
                                        w.moments[:m])
        shifted = regularisation.finish_moments(w.moments[:m], v_m, k_m, k, dt,
                                                w.density_gradient[:m], w.shift[:m])
        last = _lap(run, PHASE_MOMENTS, last)
    if k.scheme == fluid.SCHEME_RIEMANN:
        riemann.continuity(p_m, v_m, rho_m, p.mass[:m], w.volume[:m], w.p_over_rho2[:m], k_m,
                           g.order[:m], g.pairs[:m], g.count[:m], cl, k, w.body_motion,
                           w.drho[:m])
    else:
        fluid.continuity(p_m, v_m, rho_m, w.volume[:m], w.density_gradient, k_m, g.order[:m],
                         g.pairs[:m], g.count[:m], cl, k, w.drho[:m])
    last = _lap(run, PHASE_CONTINUITY, last)
    if k.shifting > 0.0:
        regularisation.apply_shift(p_m, w.shift[:m], k_m)
    raw = fluid.drift_and_update(p_m, v_m, w.acc[:m], rho_m, w.drho[:m], k_m, dt, run.lower,
                                 run.upper, 4 * run.n_threads)
    run.moved[0] += dt * largest_moving_speed(v_m, k_m) + shifted
    reduce_stats(raw, run.stats)
    return _lap(run, PHASE_UPDATE, last)


@nb.njit(cache=True, nogil=True)
def forces(run, board, counters, last):
    """The step's first half at the state it finds: the board's particles placed, the walls
    chosen again when due, the pair list, the boundary pressure and the momentum equation.
    Returns (EXIT_CAPACITY when the pair list is full, else EXIT_DONE; the clock, timed from
    ``last``)."""
    if board.present:
        place_board(run, board, counters[COUNT_BODY])
        last = _lap(run, PHASE_BOARD, last)
    if run.moved[0] >= run.park_distance:
        choose_walls(run, counters)
        last = _lap(run, PHASE_REORDER, last)
    most = refresh_pairs(run, counters)
    if most:
        counters[COUNT_PARTNERS] = most
        return EXIT_CAPACITY, last
    last = _lap(run, PHASE_NEIGHBOURS, last)
    m = counters[COUNT_ACTIVE]
    boundary_pass(run, m)
    last = _lap(run, PHASE_BOUNDARY, last)
    momentum_pass(run, m)
    return EXIT_DONE, _lap(run, PHASE_MOMENTUM, last)


@nb.njit(cache=True, nogil=True)
def take_step(t, dt, run, board, boundary, counters) -> int:
    """One step at time t of length dt (see the module docstring); returns why it ended
    (EXIT_*). ``counters`` carries n, the active and the board particles' counts in and out;
    a whole step adds n (after the open boundary) to the particle-steps."""
    why, last = forces(run, board, counters, _clock() if run.timed else 0.0)
    if why != EXIT_DONE:
        return why
    if board.present:
        step_board(run, board, dt, is_released(t), counters)
        last = _lap(run, PHASE_BOARD, last)
    last = fluid_update(run, counters[COUNT_ACTIVE], dt, last)
    if needs_the_watchdog(run.stats, run.rho_low, run.rho_high, run.speed_limit):
        return EXIT_AFTER_UPDATE
    if boundary.present:
        due = open_boundary_rules(run, boundary, dt, counters)
        _lap(run, PHASE_OPEN_BOUNDARY, last)
        if due:
            return EXIT_LAYER_DUE
    counters[COUNT_PARTICLE_STEPS] += counters[COUNT_N]
    counters[COUNT_WHOLE_STEPS] += 1
    if board.present and outside_box(
            board.com - matvec(quat_to_matrix(board.orientation), board.arrays.com_local),
            board.domain_min, board.domain_max):
        return EXIT_BOARD_OUTSIDE
    return EXIT_DONE

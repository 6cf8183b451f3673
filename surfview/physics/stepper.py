"""One WCSPH time step: neighbour search, forces, and a semi-implicit (symplectic) Euler update.

The update, per step of length dt, from positions x^n, velocities u^n, densities rho^n:

    a^n      = a(x^n, rho^n, u^n)                 momentum (Eq. 11) + viscosity + gravity
    u^{n+1}  = u^n + dt a^n                       kick
    rho^{n+1}= rho^n + dt drho(x^n, u^{n+1})      continuity (Eq. 10) with the *new* velocities
    x^{n+1}  = x^n + dt u^{n+1}                   drift

Evaluating the density rate with the kicked velocities makes the pressure-velocity coupling
symplectic (it is the leapfrog of the pair (rho, x) against u): an acoustic mode of frequency
omega is stable for omega*dt < 2 and its amplitude does not grow, so a closed tank stays still.
Computing both rates from the same old state (forward Euler on that coupling) amplifies every
acoustic mode by sqrt(1 + (omega dt)^2) per step and blows up within tens of steps at the paper's
dt. The price is one extra pass over the pair list per step, not a second neighbour search.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Protocol

import numba as nb
import numpy as np

from . import fluid, regularisation
from .kept_pairs import VerletPairs
from .neighbours import NeighbourGrid, mark_needed
from .particles import BODY, FLUID, WALL, ParticleState, fluid_summary
from .rigid_body import MOTION_SIZE, place_points, resultant

# a step's statistics as reduce_stats writes them, in the order of StepStats' fields
(STEP_MAX_SPEED, STEP_MAX_ACCELERATION, STEP_MIN_DENSITY, STEP_MAX_DENSITY, STEP_NOT_FINITE,
 STEP_OUTSIDE) = range(6)
N_STEP_STATS = 6


@dataclass
class StepStats:
    """What one step saw in the fluid, for the time-step control and the watchdog."""

    max_speed: float
    max_acceleration: float
    min_density: float
    max_density: float
    not_finite: int
    outside: int


    @classmethod
    def from_vector(cls, v) -> StepStats:
        """From :func:`reduce_stats`' six values, in the order of the fields."""
        return cls(float(v[STEP_MAX_SPEED]), float(v[STEP_MAX_ACCELERATION]),
                   float(v[STEP_MIN_DENSITY]), float(v[STEP_MAX_DENSITY]),
                   int(v[STEP_NOT_FINITE]), int(v[STEP_OUTSIDE]))


@nb.njit(cache=True, nogil=True)
def reduce_stats(raw, out):
    """A step's statistics from the drift's per-chunk rows (:func:`fluid.drift_and_update`)
    into ``out`` [:data:`N_STEP_STATS`], at the STEP_* indices: max speed, max |a|, min and
    max density, non-finite values, coordinates outside the domain."""
    vmax2 = raw[0, fluid.STAT_MAX_SPEED2]
    amax2 = raw[0, fluid.STAT_MAX_ACC2]
    rmin = raw[0, fluid.STAT_MIN_RHO]
    rmax = raw[0, fluid.STAT_MAX_RHO]
    bad = 0.0
    outside = 0.0
    for c in range(raw.shape[0]):
        vmax2 = max(vmax2, raw[c, fluid.STAT_MAX_SPEED2])
        amax2 = max(amax2, raw[c, fluid.STAT_MAX_ACC2])
        rmin = min(rmin, raw[c, fluid.STAT_MIN_RHO])
        rmax = max(rmax, raw[c, fluid.STAT_MAX_RHO])
        bad += raw[c, fluid.STAT_NOT_FINITE]
        outside += raw[c, fluid.STAT_OUTSIDE]
    out[STEP_MAX_SPEED] = math.sqrt(vmax2)
    out[STEP_MAX_ACCELERATION] = math.sqrt(amax2)
    out[STEP_MIN_DENSITY] = rmin
    out[STEP_MAX_DENSITY] = rmax
    out[STEP_NOT_FINITE] = bad
    out[STEP_OUTSIDE] = outside


class Stepper(Protocol):
    """What the run loop, the board and the observables ask of a fluid stepper: the CPU's
    :class:`FluidStepper` and the GPU's :class:`surfview.physics.cuda.CudaFluidStepper`
    both are one, with the same equations."""

    constants: fluid.FluidConstants  # the fluid model's constants, fixed for its life
    paper_coupling: bool  # collect paper Eq. 20's pressure sum on board particles
    body_motion: np.ndarray  # the board's BodyMotion stored flat, for its boundary pressure
    profile: dict[str, float] | None  # {} to time each phase

    @property
    def state(self) -> ParticleState:
        """The particles (on the device: a host copy brought up to date when read)."""

    @property
    def n(self) -> int:
        """Particles in the run."""

    def particles_changed(self) -> None:
        """Take particles added, removed, reordered or with their density set."""

    def compute_forces(self) -> None:
        """Neighbour search and accelerations at the current state."""

    def advance(self, dt: float) -> StepStats:
        """Kick, continuity with the new velocities, drift."""

    def step(self, dt: float) -> StepStats:
        """:meth:`compute_forces`, then :meth:`advance`."""

    def fluid_summary(self) -> tuple[float, float, float, float, int]:
        """The fluid's kinetic energy, largest squared speed, density range and count."""

    def pressure(self) -> np.ndarray:
        """Pressure of every particle from the Tait EOS [Pa]."""

    def place_body(self, body) -> None:
        """Board particles where the body's pose says, with its rigid-body velocity."""

    def body_resultant(self, paper: bool, scale: float, center) -> np.ndarray:
        """Force and torque about ``center`` on the board."""

    def body_points(self, body) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The board particles' positions and velocities, and their indices into them."""

    def remove_fluid_outside_band(self, lo: float, hi: float) -> int:
        """Remove the fluid particles whose density is outside [lo, hi]; how many."""

    def remove_fluid_outside_domain(self, lower, upper) -> int:
        """Remove the fluid particles outside lower..upper; how many."""

    def remove_lone_fast_fluid(self, limit: float, radius: float,
                               fewer_than: float) -> tuple[int, float]:
        """Remove the fast fluid particles alone in the air; how many, the largest speed left."""

    def update_open_boundary(self, boundary, dt: float) -> bool:
        """The open boundary's rules and inflow on the particles."""

    def lay_due_layers(self, boundary) -> bool:
        """The inflow layers due after the particles."""

    def leave(self) -> None:
        """End this stepper's part in a batch of runs (nothing where it has none)."""


KEPT_SKIN = 0.3  # the kept pair list's skin, in h (studies/neighbour_search.py)


@nb.njit(cache=True, nogil=True)
def largest_moving_speed(vel, kind):
    """The largest speed of a particle that moves (anything but a wall)."""
    most = 0.0
    for i in range(vel.shape[0]):
        if kind[i] != WALL:
            most = max(most, vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2)
    return math.sqrt(most)


def lone_fast_fluid(pos, vel, kind, limit: float, radius: float,
                    fewer_than: float) -> np.ndarray:
    """Rows of the fluid particles faster than ``limit`` with fewer than ``fewer_than`` other
    fluid particles within ``radius``: splash alone in the air (the few too fast are counted
    against all the fluid, so this costs nothing on a sane step)."""
    fluid = kind == FLUID
    fast = np.nonzero(fluid & ((vel**2).sum(axis=1) > limit**2))[0]
    water = pos[fluid]
    neighbours = np.array([int((((water - pos[i]) ** 2).sum(axis=1) < radius**2).sum()) - 1
                           for i in fast], dtype=np.int64)
    return fast[neighbours < fewer_than]


class FluidStepper:
    """Advances a :class:`ParticleState` one step at a time.

    ``lower``/``upper`` bound the domain; the neighbour grid covers it.

    Wall particles far from everything that moves are *parked*: they are kept at the end of
    the arrays and left out of the step, binning included (``park_far_walls``; DualSPHysics
    does the same by cell). A wall takes part while its cell lies within 2h + ``skin`` of a
    cell holding a fluid, ghost or board particle (``reach`` cells in every axis), so it is
    at least 2h + skin away from every moving particle when the set is chosen; the set is
    chosen again, with the arrays put in cell order for cache locality, once the moving
    particles may have travelled 0.9 skin (the sum over the steps of dt times the largest
    speed), or when particles were added. A parked wall has no pair within 2h and its
    extrapolated pressure is computed afresh before it is used again, so the results are
    those of the full step to round-off (``tests/simulation/test_wall_parking.py``). Without
    parking the arrays are put in cell order every ``reorder_every`` steps.

    With the walls parked the pair list is kept over several steps (``kept_pairs``, a
    :class:`VerletPairs` of skin ``KEPT_SKIN`` h), its candidates searched again when they
    may miss a pair or the walls are chosen again; without parking the pairs are searched
    every step.
    """

    def __init__(self, state: ParticleState, constants: fluid.FluidConstants, lower, upper,
                 reorder_every: int = 20, park_far_walls: bool = True):
        self.state = state
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.grid = NeighbourGrid(self.lower, self.upper, constants.h, state.n)
        self.constants = constants
        self.reorder_every = reorder_every
        self.park_far_walls = park_far_walls
        self.skin = constants.h
        self.reach = int(math.ceil((2.0 * constants.h + self.skin) / self.grid.cell_size - 1e-9))
        # the pair list kept over several steps (with the walls parked: their reordering is
        # the list's rebuild); without parking a fresh search every step
        self.kept_pairs = VerletPairs(self.lower, self.upper, constants.h, state.n,
                                      KEPT_SKIN * constants.h)
        ncell = int(np.prod(self.grid.dims))
        self._marks = np.zeros(ncell, dtype=np.int32)
        self._marks_work = np.zeros(ncell, dtype=np.int32)
        self.active = state.n  # particles [0, active) take part in the step
        self.moved = math.inf  # distance the moving particles may have gone since parking
        self._appended_seen = state.appended
        self._n_seen = state.n
        self.paper_coupling = False  # collect paper Eq. 20's pressure sum on board particles
        # the board's motion for its boundary pressure: centre-of-mass acceleration, angular
        # acceleration, angular velocity, centre of mass (fluid.boundary_pressure)
        self.body_motion = np.zeros(MOTION_SIZE)
        self._loads = np.zeros(6)  # the board's force and torque, filled by the resultant
        self._stats = np.zeros(N_STEP_STATS)  # the last step's statistics (reduce_stats)
        self.steps = 0
        self.profile: dict[str, float] | None = None  # set to {} to time each phase
        self.particles_changed()

    # work arrays, one row per particle: views of buffers as large as the state's
    WORK = {"acc": 3, "body_pressure": 3, "drho": 0, "p_over_rho2": 0, "volume": 0,
            "_weight": 0, "_p_sum": 0, "_g_sum": 0, "moments": regularisation.N_MOMENTS,
            "density_gradient": 3, "shift": 3}
    # read only with Antuono's diffusion or shifting (FluidConstants.needs_moments); otherwise
    # a row each, which the kernels take and do not read
    MOMENT_WORK = ("moments", "density_gradient", "shift")

    def particles_changed(self) -> None:
        """Fit the work arrays to the particles after particles were added, removed, reordered
        or had their density set. The buffers behind them grow with the state's capacity,
        never per step; nothing in them outlives a step (p/rho^2 and m/rho are computed from
        the densities by the step's first pass, :func:`fluid.boundary_pressure`)."""
        s = self.state
        n = s.n
        if not self.park_far_walls:
            self.active = n
            self.kept_pairs.invalidate()  # (used only with the walls parked)
        elif s.appended != self._appended_seen:
            self.active = n  # new particles lie after the parked walls: choose again
            self.moved = math.inf
        else:
            self.active -= self._n_seen - n  # only moving particles are removed
        self._appended_seen, self._n_seen = s.appended, n
        # room for all, so that neither path grows it alone
        self.kept_pairs.resize(n, s.id_bound)
        m = self.active
        buffers = getattr(self, "_work", None)
        if buffers is None or len(buffers["acc"]) < s.capacity:
            size = s.capacity
            moment_rows = size if self.constants.needs_moments else 1
            buffers = self._work = {
                name: np.zeros(((moment_rows if name in self.MOMENT_WORK else size), width)
                               if width else size)
                for name, width in self.WORK.items()}
        for name in self.WORK:
            # no clearing: every step's kernels write these before anything reads them
            setattr(self, name, buffers[name][:m])
        self.body_index = np.flatnonzero(s.kind[:m] == BODY)  # board particles

    @property
    def work_buffers(self) -> dict[str, np.ndarray]:
        """The work arrays' whole buffers by name (:data:`WORK`), as large as the state's."""
        return self._work

    @property
    def park_marks(self) -> tuple[np.ndarray, np.ndarray]:
        """The per-cell arrays that choosing the walls works in (:func:`mark_needed`)."""
        return self._marks, self._marks_work

    def after_compiled_steps(self, active: int, moved: float, updates: int) -> None:
        """Take the state that compiled steps left (``surfview.simulation.compiled_steps``):
        ``active`` particles stepped (the particle set may have been compacted and put in cell
        order there), ``moved`` since the walls were last chosen, ``updates`` steps taken."""
        self.moved = moved
        self.steps += updates
        self.active = active
        self._n_seen = self.state.n
        self.particles_changed()

    def park_walls(self) -> None:
        """Choose the walls that take part (see the class docstring) and put the arrays in
        cell order, the parked walls last."""
        s, g = self.state, self.grid
        g.bin(s.pos, s.kind)
        needed = np.empty(s.n, dtype=np.bool_)
        mark_needed(g.cell_of, s.kind, g.box_dims, self.reach, self._marks, self._marks_work,
                    needed)
        in_cell_order = g.order
        take = needed[in_cell_order]
        s.reorder(np.concatenate([in_cell_order[take], in_cell_order[~take]]))
        self.kept_pairs.invalidate()
        self.active = int(take.sum())
        self.moved = 0.0
        self._appended_seen, self._n_seen = s.appended, s.n
        self.particles_changed()

    def reorder(self) -> None:
        """Put particles in cell order (after a neighbour build) for cache locality."""
        self.state.reorder(self.grid.order.copy())
        self.particles_changed()

    def fluid_summary(self) -> tuple[float, float, float, float, int]:
        """The fluid's kinetic energy, largest squared speed, density range and count
        (:func:`surfview.physics.particles.fluid_summary`)."""
        s = self.state
        return fluid_summary(s.vel, s.rho, s.mass, s.kind)

    def pressure(self) -> np.ndarray:
        """Pressure of every particle from the Tait EOS [Pa]."""
        k = self.constants
        return k.b * ((self.state.rho / k.rho0) ** k.gamma - 1.0)

    def _lap(self, phase: str) -> None:
        """Accumulate the wall time since the last lap under ``phase`` (when profiling)."""
        if self.profile is not None:
            now = time.perf_counter()
            self.profile[phase] = self.profile.get(phase, 0.0) + now - self._last_lap
            self._last_lap = now

    def compute_forces(self) -> None:
        """Neighbour search and accelerations at the current state (into ``self.acc``)."""
        s = self.state
        self._last_lap = time.perf_counter()
        if self.park_far_walls:
            if self.moved >= 0.9 * self.skin:
                self.park_walls()
                self._lap("reorder")
        elif self.steps % self.reorder_every == 0:
            self.grid.build(s.pos, s.kind)
            self.reorder()
            self._lap("reorder")
        m = self.active
        pos, vel, rho, mass, kind = s.pos[:m], s.vel[:m], s.rho[:m], s.mass[:m], s.kind[:m]
        if self.park_far_walls:
            self.kept_pairs.refresh(pos, kind, s.ids[:m], self.grid)
        else:
            self.grid.build(pos, kind)
        self._lap("neighbours")
        g, k = self.grid, self.constants
        fluid.boundary_pressure(pos, rho, kind, g.order, g.pairs, g.count, g.solid_from,
                                g.chunk_len, k,
                                self.body_motion, self._weight, self._p_sum, self._g_sum,
                                self.p_over_rho2, self.volume, mass)
        self._lap("boundary")
        fluid.momentum(pos, vel, rho, mass, kind, self.p_over_rho2, g.order, g.pairs,
                       g.count, g.solid_from, g.chunk_len, k, self.acc)
        if self.paper_coupling:
            fluid.paper_body_pressure(pos, mass, kind, self.p_over_rho2, g.order, g.pairs,
                                      g.count, g.solid_from, g.chunk_len, k.h,
                                      self.body_pressure)
        self._lap("momentum")

    def advance(self, dt: float) -> StepStats:
        """Kick, continuity with the new velocities, drift (see the module docstring)."""
        s = self.state
        self._last_lap = time.perf_counter()
        m = self.active
        pos, vel, rho, kind = s.pos[:m], s.vel[:m], s.rho[:m], s.kind[:m]
        fluid.kick(vel, self.acc, kind, dt)
        g, k = self.grid, self.constants
        shifted = 0.0
        if k.needs_moments:
            regularisation.particle_moments(pos, rho, self.volume, kind, g.order, g.pairs, g.count,
                                   g.solid_from, g.chunk_len, k.h, self.moments)
            shifted = regularisation.finish_moments(self.moments, vel, kind, k, dt,
                                           self.density_gradient, self.shift)
            self._lap("moments")
        fluid.continuity(pos, vel, rho, self.volume, self.density_gradient, kind, g.order,
                         g.pairs, g.count, g.chunk_len, k, self.drho)
        self._lap("continuity")
        if k.shifting > 0.0:
            regularisation.apply_shift(pos, self.shift, kind)
        chunks = 4 * nb.get_num_threads()
        raw = fluid.drift_and_update(pos, vel, self.acc, rho, self.drho, kind, dt, self.lower,
                                     self.upper, chunks)
        if self.park_far_walls:
            self.moved += dt * largest_moving_speed(vel, kind) + shifted
        self._lap("update")
        self.steps += 1
        reduce_stats(raw, self._stats)
        return StepStats.from_vector(self._stats)

    def step(self, dt: float) -> StepStats:
        self.compute_forces()
        return self.advance(dt)

    @property
    def n(self) -> int:
        """Particles in the run."""
        return self.state.n

    def leave(self) -> None:
        """Nothing: a CPU run steps alone (:class:`Stepper`)."""

    # -- the board (the GPU stepper has the same methods, on its device arrays) -------------

    def place_body(self, body) -> None:
        """Board particles where the body's pose says, with its rigid-body velocity."""
        s = self.state
        place_points(s.local, self.body_index, body.pose(), s.pos, s.vel)

    def body_resultant(self, paper: bool, scale: float, center) -> np.ndarray:
        """Force and torque about ``center`` on the board: sum of scale m_k a_k (the reaction
        of what the fluid receives), or with ``paper`` of scale times Eq. 20's pressure sum."""
        s = self.state
        values, weights = (self.body_pressure, _NO_WEIGHTS) if paper else (self.acc, s.mass)
        resultant(values, weights, scale, self.body_index, s.pos, center, self._loads)
        return self._loads.copy()

    def body_points(self, body) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The board particles' positions and velocities, and their indices into them."""
        return self.state.pos, self.state.vel, self.body_index

    # -- removals and the open boundary ------------------------------------------------------

    def remove_fluid_outside_band(self, lo: float, hi: float) -> int:
        """Remove the fluid particles whose density is outside [lo, hi]; how many."""
        s = self.state
        out = (s.kind == FLUID) & ((s.rho < lo) | (s.rho > hi))
        count = int(out.sum())
        if count:
            s.keep(~out)
        return count

    def remove_fluid_outside_domain(self, lower, upper) -> int:
        """Remove the fluid particles outside lower..upper; how many."""
        s = self.state
        outside = ~np.all((s.pos >= np.asarray(lower)) & (s.pos <= np.asarray(upper)), axis=1)
        out = outside & (s.kind == FLUID)
        count = int(out.sum())
        if count:
            s.keep(~out)
        return count

    def remove_lone_fast_fluid(self, limit: float, radius: float,
                               fewer_than: float) -> tuple[int, float]:
        """Remove the fluid particles faster than ``limit`` alone in the air
        (:func:`lone_fast_fluid`); how many, and the largest speed of a moving particle left."""
        s = self.state
        lone = lone_fast_fluid(s.pos, s.vel, s.kind, limit, radius, fewer_than)
        if len(lone):
            keep = np.ones(s.n, dtype=bool)
            keep[lone] = False
            s.keep(keep)
        return len(lone), float(largest_moving_speed(s.vel, s.kind))

    def update_open_boundary(self, boundary, dt: float) -> bool:
        """The open boundary's rules and inflow (OpenBoundary.update) on the particles."""
        return boundary.update(self.state, dt)

    def lay_due_layers(self, boundary) -> bool:
        """The inflow layers due (OpenBoundary.lay_due_layers) after the particles."""
        return boundary.lay_due_layers(self.state)


_NO_WEIGHTS = np.zeros(0)

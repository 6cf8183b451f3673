"""The fluid's side of a WCSPH step: its state, work arrays and statistics, and the
semi-implicit (symplectic) Euler update the step takes (compiled with the rest of the step in
:mod:`surfview.simulation.step`).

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
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numba as nb
import numpy as np

from . import fluid, regularisation
from .kept_pairs import VerletPairs
from .neighbours import NeighbourGrid
from .particles import BODY, FLUID, WALL, ParticleState, fluid_summary
from .rigid_body import MOTION_SIZE, resultant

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


class WorkArrays(NamedTuple):
    """A :class:`FluidStepper`'s work arrays by name, whole buffers as large as the state's
    (:meth:`FluidStepper.work_arrays`), as the compiled step reads and writes them."""

    acc: np.ndarray               # [rows, 3] the momentum equation's acceleration
    body_pressure: np.ndarray     # [rows, 3] Eq. 20's pressure sum on board particles
    drho: np.ndarray              # [rows] the continuity equation's rate
    p_over_rho2: np.ndarray       # [rows] p / rho^2
    volume: np.ndarray            # [rows] m / rho
    weight: np.ndarray            # [rows] the boundary pressure's kernel sum
    p_sum: np.ndarray             # [rows] ... its pressure sum
    g_sum: np.ndarray             # [rows] ... its hydrostatic sum
    moments: np.ndarray           # [rows, N_MOMENTS] (one row without a regularisation)
    density_gradient: np.ndarray  # [rows, 3] (one row without one)
    shift: np.ndarray             # [rows, 3] (one row without one)
    body_motion: np.ndarray       # [MOTION_SIZE] the board's motion, for its boundary pressure
    wall_normal: np.ndarray       # [rows, 3] the Riemann scheme's walls' normals (one row else)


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

    def fluid_summary(self) -> tuple[float, float, float, float, int]:
        """The fluid's kinetic energy, largest squared speed, density range and count."""

    def pressure(self) -> np.ndarray:
        """Pressure of every particle from the Tait EOS [Pa]."""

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


class PhasedStepper(Stepper, Protocol):
    """A stepper whose step :meth:`Simulation.step` takes phase by phase, the board's step
    between them: the cuda backend's (the CPU's step is compiled whole,
    :mod:`surfview.simulation.step`)."""

    def compute_forces(self) -> None:
        """Neighbour search and accelerations at the current state."""

    def advance(self, dt: float) -> StepStats:
        """Kick, continuity with the new velocities, drift."""

    def place_body(self, body) -> None:
        """Board particles where the body's pose says, with its rigid-body velocity."""


@nb.njit(cache=True, nogil=True, parallel=True)
def start_threads(out):
    """A parallel kernel for Python to call before any compiled caller of parallel kernels
    (``out``: a few rows, each set to its index): numba may cache a serial kernel that calls a
    parallel one without its note to start the threading layer (numba issue 8578), and such a
    kernel, the first of a process, dies with SIGSEGV. Once this has run, the layer is up."""
    for i in nb.prange(out.shape[0]):
        out[i] = i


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
    """The fluid of a run on the CPU backend: its particles, neighbour grids, work arrays and
    the state the step keeps between steps. The step itself is compiled whole
    (:func:`surfview.simulation.step.take_step`, over the records :meth:`work_arrays` and its
    members' ``arrays()`` give); this object holds what it reads and writes, and what the
    board, the watchdog and the observers ask of the fluid.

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
    parking every wall takes part, and the arrays are put in cell order as often.

    The pair list is kept over several steps (``kept_pairs``, a :class:`VerletPairs` of skin
    ``KEPT_SKIN`` h), its candidates searched again when they may miss a pair or the walls are
    chosen again.
    """

    def __init__(self, state: ParticleState, constants: fluid.FluidConstants, lower, upper,
                 park_far_walls: bool = True):
        self.state = state
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.grid = NeighbourGrid(self.lower, self.upper, constants.h, state.n)
        self.constants = constants
        self.park_far_walls = park_far_walls
        self.skin = constants.h
        self.reach = int(math.ceil((2.0 * constants.h + self.skin) / self.grid.cell_size - 1e-9))
        # the pair list kept over several steps (the walls' new choice builds it again)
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
        self.steps = 0
        self.profile: dict[str, float] | None = None  # set to {} to time each phase
        self.particles_changed()

    # work arrays, one row per particle: views of buffers as large as the state's
    WORK = {"acc": 3, "body_pressure": 3, "drho": 0, "p_over_rho2": 0, "volume": 0,
            "_weight": 0, "_p_sum": 0, "_g_sum": 0, "moments": regularisation.N_MOMENTS,
            "density_gradient": 3, "shift": 3, "wall_normal": 3}
    # read only with Antuono's diffusion or shifting (FluidConstants.needs_moments), and with
    # the Riemann scheme; otherwise a row each, which the kernels take and do not read
    MOMENT_WORK = ("moments", "density_gradient", "shift")
    RIEMANN_WORK = ("wall_normal",)

    def particles_changed(self) -> None:
        """Fit the work arrays to the particles after particles were added, removed, reordered
        or had their density set. The buffers behind them grow with the state's capacity,
        never per step; nothing in them outlives a step (p/rho^2 and m/rho are computed from
        the densities by the step's first pass, :func:`fluid.boundary_pressure`)."""
        s = self.state
        n = s.n
        if s.appended != self._appended_seen:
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
            rows = {name: size if self.constants.needs_moments else 1
                    for name in self.MOMENT_WORK}
            rows.update({name: size if self.constants.scheme == fluid.SCHEME_RIEMANN else 1
                         for name in self.RIEMANN_WORK})
            buffers = self._work = {
                name: np.zeros((rows.get(name, size), width) if width else size)
                for name, width in self.WORK.items()}
        for name in self.WORK:
            # no clearing: every step's kernels write these before anything reads them
            setattr(self, name, buffers[name][:m])
        self.body_index = np.flatnonzero(s.kind[:m] == BODY)  # board particles

    def work_arrays(self) -> WorkArrays:
        """The work arrays' whole buffers (as large as the state's) and the board's motion, as
        one record for the compiled step."""
        w = self._work
        return WorkArrays(w["acc"], w["body_pressure"], w["drho"], w["p_over_rho2"],
                          w["volume"], w["_weight"], w["_p_sum"], w["_g_sum"], w["moments"],
                          w["density_gradient"], w["shift"], self.body_motion,
                          w["wall_normal"])

    @property
    def park_marks(self) -> tuple[np.ndarray, np.ndarray]:
        """The per-cell arrays that choosing the walls works in (:func:`mark_needed`)."""
        return self._marks, self._marks_work

    def after_compiled_steps(self, active: int, moved: float, updates: int) -> None:
        """Take the state that compiled steps left (``surfview.simulation.step``): ``active``
        particles stepped (the particle set may have been compacted and put in cell order
        there), ``moved`` since the walls were last chosen, ``updates`` steps taken."""
        self.moved = moved
        self.steps += updates
        self.active = active
        self._n_seen = self.state.n
        self.particles_changed()

    def checkpoint(self) -> dict[str, np.ndarray]:
        """What the next steps depend on, for a checkpoint: the particles, the pair list kept
        over steps, the walls' choice (the particles stepped, how far they may have moved
        since), the board's motion and the steps taken. The work arrays and the step's own
        grid are not saved: every step writes them before anything reads them."""
        saved = {f"particles.{k}": v for k, v in self.state.checkpoint().items()}
        saved.update({f"kept_pairs.{k}": v for k, v in self.kept_pairs.checkpoint().items()})
        saved.update(body_motion=self.body_motion.copy(), moved=np.array(self.moved),
                     counters=np.array([self.active, self.steps, self.grid.capacity],
                                       dtype=np.int64))
        return saved

    def restore(self, saved: dict[str, np.ndarray]) -> None:
        """Take a :meth:`checkpoint` (of a stepper of the same scene)."""
        def part(prefix: str) -> dict[str, np.ndarray]:
            return {k[len(prefix):]: v for k, v in saved.items() if k.startswith(prefix)}

        self.state.restore(part("particles."))
        self.kept_pairs.restore(part("kept_pairs."))
        active, self.steps, capacity = (int(v) for v in saved["counters"])
        self.grid.resize(self.state.n)
        self.grid.fit_capacity(capacity)
        self.body_motion[:] = saved["body_motion"]
        self.moved = float(saved["moved"])
        self._appended_seen, self._n_seen, self.active = self.state.appended, self.state.n, active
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

    @property
    def n(self) -> int:
        """Particles in the run."""
        return self.state.n

    def leave(self) -> None:
        """Nothing: a CPU run steps alone (:class:`Stepper`)."""

    # -- the board's loads (the GPU stepper has the same methods, on its device arrays) -----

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

"""One run on the device: :class:`CudaFluidStepper`, the CPU stepper's interface over its rows
of a :class:`surfview.physics.cuda.batch.CudaBatch` (see :mod:`surfview.physics.cuda`)."""

from __future__ import annotations

import math

import numpy as np

from ..particles import BODY, WALL, ParticleState, fluid_summary
from ..rigid_body import MOTION_SIZE, POSE_CENTRE, POSE_SIZE, place_points
from ..stepper import lone_fast_fluid
from .batch import BatchError, CudaBatch
from .launch import FRAME, MOTION_AT

# -- one run ---------------------------------------------------------------------------------


class CudaFluidStepper:
    """:class:`surfview.physics.stepper.FluidStepper`'s interface on the device (see the module
    docstring): one run of a :class:`CudaBatch`, of its own (``batch=None``) or shared with
    other runs of the scene. ``state`` is the host's copy, brought up to date when read."""

    def __init__(self, state: ParticleState, constants, lower, upper,
                 batch: CudaBatch | None = None):
        self.host_state = state
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.constants = constants  # (the CPU's FluidConstants, fixed for its life)
        self.paper_coupling = False
        self.body_motion = np.zeros(MOTION_SIZE)
        self.steps = 0
        self._frame = np.zeros(FRAME)  # the board's pose, then its motion (frames[r])
        self._loads = None  # (paper, unscaled loads) of the last forces phase
        self._seen = -1  # the batch's version the host copy reflects
        self._left = False  # the run ended and left the batch: its host copy is final
        self.batch = CudaBatch() if batch is None else batch
        self.run = self.batch.register(self)
        body = state.kind[:state.n] == BODY
        self._body_local = np.ascontiguousarray(state.local[:state.n][body])
        if batch is None:
            self.batch.seal()

    # -- what the run loop and the observers read ---------------------------------------------

    @property
    def n(self) -> int:
        if self.batch.sealed and not self._left:
            return self.batch.counts[self.run]
        return self.host_state.n

    @property
    def launches(self) -> int:
        """Kernel launches of the batch since construction (one set serves all its runs)."""
        return self.batch.launches

    @property
    def profile(self) -> dict | None:
        return self.batch.profile

    @profile.setter
    def profile(self, value: dict | None) -> None:
        self.batch.profile = value

    @property
    def state(self) -> ParticleState:
        """The host's ParticleState, copied from the device if a step changed it since."""
        batch = self.batch
        if batch.sealed and not self._left and self._seen != batch.version:
            self._seen = batch.copy_to_host(self.run, self.host_state, self._seen)
        return self.host_state

    def fluid_summary(self) -> tuple[float, float, float, float, int]:
        """The fluid's kinetic energy, largest squared speed, density range and count
        (:func:`surfview.physics.particles.fluid_summary`), from the four fields it reads
        rather than a whole host copy."""
        batch = self.batch
        if batch.sealed and not self._left and self._seen != batch.version:
            vel, rho, mass, kind = batch.fields_of(self.run, ("vel", "rho", "mass", "kind"))
        else:
            s = self.host_state
            vel, rho, mass, kind = s.vel, s.rho, s.mass, s.kind
        return fluid_summary(vel, rho, mass, kind)

    def pressure(self) -> np.ndarray:
        k = self.constants
        return k.b * ((self.state.rho / k.rho0) ** k.gamma - 1.0)

    @property
    def body_index(self) -> np.ndarray:
        """Board particles' indices in the host's copy (board particles are never removed, and
        removal keeps the order, so their indices only shift)."""
        self._still_in_batch()
        return self.batch.body_rows(self.run)

    @property
    def acc(self) -> np.ndarray:
        """The last step's accelerations, copied to the host (for tests and studies)."""
        self._still_in_batch()
        return self.batch.rows_of(self.run, "acc")

    def _still_in_batch(self) -> None:
        if self._left:
            raise BatchError("this run has left its batch: its rows on the device are gone "
                             "(its particles are in .state)")

    def particles_changed(self) -> None:
        """Nothing to refit: the device's work arrays have the buffers' capacity."""

    # -- the step ----------------------------------------------------------------------------

    def compute_forces(self) -> None:
        """The board's placement, binning, boundary pressure and accelerations at the current
        state (with the batch's other runs)."""
        self._frame[MOTION_AT:] = self.body_motion
        self._loads = self.batch.meet(self.run, "forces", self._frame.copy())

    def advance(self, dt: float):
        """Kick, continuity with the kicked velocities, drift; the step's statistics."""
        stats = self.batch.meet(self.run, "advance", float(dt))
        self.steps += 1
        return stats

    def step(self, dt: float):
        self.compute_forces()
        return self.advance(dt)

    def leave(self) -> None:
        """This run has ended: the batch goes on without it."""
        if self._left:
            return
        if self.batch.sealed:
            try:
                self.state  # noqa: B018 - the final copy, before the batch frees the rows
            finally:
                self._left = True
                self.batch.leave(self.run)
        else:
            self.batch.withdraw(self)

    # -- the board ---------------------------------------------------------------------------

    def place_body(self, body) -> None:
        """Board particles where the body's pose says, with its rigid-body velocity (on the
        device at the next forces phase)."""
        self._frame[:POSE_SIZE] = body.pose()

    @property
    def body_local(self) -> np.ndarray:
        """The board particles' body-frame offsets, in the order of their rows."""
        return self._body_local

    def took_forces(self, loads) -> None:
        """A "steps" meeting did this run's forces phases: its last (paper, unscaled loads)
        and the frame they were computed with, as :meth:`compute_forces` would leave them."""
        self._loads = loads
        self._frame[:] = self.batch.frames_host[self.run]

    def body_resultant(self, paper: bool, scale: float, center) -> np.ndarray:
        """Force and torque about ``center`` on the board: sum of scale m_k a_k (the reaction),
        or with ``paper`` of scale times Eq. 20's pressure sum. Computed in the forces phase
        about the centre of mass it placed the board with; about another point (or with the
        other coupling) at once, for this run alone."""
        if not len(self._body_local):
            return np.zeros(6)
        self._still_in_batch()
        if (self._loads is not None and self._loads[0] == paper
                and np.array_equal(np.asarray(center, dtype=np.float64),
                                   self._frame[POSE_CENTRE:POSE_CENTRE + 3])):
            return scale * self._loads[1]
        return scale * self.batch.resultant_now(self.run, paper, center)

    def body_points(self, body) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The board particles' positions and velocities, computed on the host from the pose
        (the same formula as the device's placement) as compact arrays, with their indices."""
        count = len(self._body_local)
        pos = np.empty((count, 3))
        vel = np.empty((count, 3))
        place_points(self._body_local, np.arange(count), body.pose(), pos, vel)
        return pos, vel, np.arange(count)

    # -- removals and the open boundary -----------------------------------------------------

    def remove_fluid_outside_band(self, lo: float, hi: float) -> int:
        """Remove the fluid particles whose density is outside [lo, hi]; how many."""
        return self.batch.remove_fluid(self.run, (float(lo), float(hi)),
                                       (*self.batch.domain[:6], 0.0))

    def remove_fluid_outside_domain(self, lower, upper) -> int:
        """Remove the fluid particles outside lower..upper; how many."""
        return self.batch.remove_fluid(
            self.run, (-math.inf, math.inf),
            (*(float(v) for v in lower), *(float(v) for v in upper), 1.0))

    def remove_lone_fast_fluid(self, limit: float, radius: float,
                               fewer_than: float) -> tuple[int, float]:
        """The host's choice (:func:`~surfview.physics.stepper.lone_fast_fluid`, on the copy of
        the particles), removed on the device; how many, and the largest speed left."""
        s = self.state
        lone = lone_fast_fluid(s.pos, s.vel, s.kind, limit, radius, fewer_than)
        moving = s.kind != WALL
        moving[lone] = False
        fastest = float(np.sqrt((s.vel[moving] ** 2).sum(axis=1).max())) if moving.any() else 0.0
        return (self.batch.remove_rows(self.run, lone) if len(lone) else 0), fastest

    def update_open_boundary(self, boundary, dt: float) -> bool:
        """OpenBoundary.update on the device: the free-boundary rules, the removal of the
        ghosts beyond h (with the batch's other runs), and a new inflow layer from the host
        when one is due."""
        region = (*(float(v) for v in boundary.lower), *(float(v) for v in boundary.upper),
                  float(boundary.h), float(boundary.buffer_z_min()))
        converted, removed = self.batch.meet(self.run, "boundary", region)
        boundary.removed += removed
        fed = boundary.feed(_DeviceAppender(self), dt)
        return fed or removed > 0 or converted > 0

    def lay_due_layers(self, boundary) -> bool:
        """The inflow layers due (OpenBoundary.lay_due_layers), laid on the device."""
        return boundary.lay_due_layers(_DeviceAppender(self))

    def append(self, pos, vel, rho, mass, kind) -> None:
        """Add particles (an inflow layer) after the live ones, with fresh ids."""
        k = len(pos)
        self.batch.append(self.run, dict(pos=pos, vel=vel, rho=rho, mass=mass, kind=kind,
                                         ids=self.host_state.new_ids(k), local=np.zeros((k, 3))))


class _DeviceAppender:
    """What OpenBoundary.feed appends to: the device's particles."""

    def __init__(self, stepper: CudaFluidStepper):
        self.stepper = stepper

    def append(self, **fields) -> None:
        self.stepper.append(**fields)

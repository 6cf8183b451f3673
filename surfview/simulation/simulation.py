"""A scene as a running simulation: its particles, stepper, board and open boundaries, with
simulated time, one step (or many in one compiled call) at a time.

:class:`Simulation` takes a step and finishes it (the watchdog's removals, the open boundary,
the clock); what to step and when, the checks and the observers are the run loop's
(:mod:`surfview.simulation.loop`).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..control.gains import LiveGains
from ..physics.open_boundary import InflowSpec, OpenBoundary, inflow_layers
from ..physics.particles import FLUID, ParticleState
from ..physics.rigid_body import RigidBody
from ..physics.stepper import FluidStepper, StepStats, start_threads
from ..scene import validate
from ..scene.build import (
    board_orientation,
    board_points,
    build_particles,
    count_particles,
    hydrostatic_density,
)
from ..scene.live import check_live_value
from ..scene.schema import Backend, SceneConfig, Stepping
from . import stability, timestep, watchdog
from .backends import make_stepper
from .board import BoardSystem, is_released, surfer_point_masses
from .observables import Observables


class Simulation:
    """A scene's particles, stepper, board and open boundaries, with simulated time.

    Time is negative during the scene's relaxation (the board held, the controller idle) and the
    board is released at t = 0. With ``batch`` (cuda backend) the run is one of a
    :class:`surfview.physics.cuda.CudaBatch`: it steps with the batch's other runs once
    the batch is sealed, each run in a thread of its own, and leaves it when it ends
    (:meth:`leave_batch`).
    """

    def __init__(self, config: SceneConfig, batch=None):
        self.config = config
        validate.refuse(validate.scene_problems(config))
        stability.refuse_if_too_large(config)  # before a single array of the scene exists
        self._state = state = build_particles(config)
        validate.refuse(validate.particle_problems(config, state))
        self.open_boundary = self._open_boundary()
        if self.open_boundary is not None and self.open_boundary.inflow is not None:
            state.append(**self.open_boundary.initial_buffer())
        fluid = state.kind == FLUID
        self.limits = timestep.estimate_limits(config, state.pos, state.vel, fluid)
        timestep.check_fixed_step(config, self.limits)
        stability.refuse_if_short_of_memory(config, state.n)
        self.stepper = make_stepper(config, self._state, batch)
        # the live values in force, the one record of them (the configuration keeps the start's)
        self.live = LiveGains(config.controller, config.surfer)
        try:
            self.board = self._board()
            self.counts = count_particles(state)
            self.observables = Observables(config, self.board)
        except BaseException:
            self.leave_batch()  # a batch must not wait for a run that never steps
            raise
        self.start_time = -config.relaxation.duration if config.relaxation else 0.0
        self.time = self.start_time
        self.steps = 0
        self.particle_steps = 0
        self.last_stats: StepStats | None = None
        self.relaxation = None  # how the relaxation ended (loop.Relaxation), once it has
        # every parameter change made while running: (step, time, key, value, source)
        self.parameter_log: list[tuple[int, float, str, float, str]] = []
        # fluid particles the watchdog removed: out of the band, the domain, alone too fast
        self.removals = watchdog.Removals(config.watchdog.removal_window)
        # the compiled step's driver: every step of a CPU run (Simulation.step takes one, and
        # step_many many at a fixed dt); on the cuda backend at a fixed dt, a run's part in
        # its batch's steps
        self.compiled_steps = None
        if isinstance(self.stepper, FluidStepper):
            from .compiled_steps import CompiledSteps

            start_threads(np.zeros(2, dtype=np.int64))  # before any compiled caller of them
            self.compiled_steps = CompiledSteps(self)
        elif (config.time.stepping == Stepping.FIXED
              and config.physics.backend == Backend.CUDA):
            from .batch_steps import BatchedSteps

            self.compiled_steps = BatchedSteps(self)

    @property
    def state(self) -> ParticleState:
        """The particles as the host sees them (on the cuda backend, copied from the device
        when a step changed them since the last look)."""
        return self.stepper.state

    def leave_batch(self) -> None:
        """End this run's part in its batch (nothing without one): the batch's other runs go
        on without it, and its particles stay readable on the host."""
        self.stepper.leave()

    def set_parameter(self, key: str, value, source: str) -> float:
        """Change a live parameter (:mod:`surfview.scene.live`) between steps; ConfigError if
        the key may not change or the value is outside its live range. Returns the value."""
        value = check_live_value(self.config, key, value)
        self.apply_checked(key, value, source)
        return value

    def apply_checked(self, key: str, value: float, source: str) -> None:
        """:meth:`set_parameter` for a value :func:`check_live_value` has already accepted (a
        viewer checks a slider's value when it moves, and applies it between two steps): into
        :attr:`live`, the one record of the values in force, and the parameter log."""
        self.live.set(key, value)  # what the board's step, the recorder and the summary read
        if key == "surfer.weight" and self.board is not None and self.config.surfer.carried:
            # a heavier surfer is heavier on the board too: its carried mass follows W
            self.board.body.set_point_masses(surfer_point_masses(self.config, value))
        self.parameter_log.append((self.steps, self.time, key, float(value), source))

    def parameter(self, key: str) -> float:
        """The live parameter ``key``'s value in force (the configuration keeps the start's)."""
        return self.live.get(key)

    def _open_boundary(self) -> OpenBoundary | None:
        c = self.config
        if c.free_boundary is None:
            return None
        inflow = None
        if c.inflow is not None:
            top = c.inflow.y[1]
            inflow = InflowSpec(z=c.inflow.z, x_range=c.inflow.x, y_range=c.inflow.y,
                                speed=c.inflow.speed,
                                density=lambda y: hydrostatic_density(top - y, c),
                                layers=inflow_layers(c.physics.smoothing_ratio))
        dx = c.physics.dx
        return OpenBoundary(c.free_boundary.min, c.free_boundary.max, c.physics.h, dx,
                            c.physics.rho0, c.physics.rho0 * dx**3, inflow)

    def _board(self) -> BoardSystem | None:
        c = self.config
        if c.board is None:
            return None
        dx = c.physics.dx
        feet = surfer_point_masses(c)
        points = board_points(c)
        body = RigidBody(points, c.board.density * dx**3, c.board.center,
                         board_orientation(c), planar=c.board.motion == "planar",
                         point_masses=feet)
        return BoardSystem(c, self.stepper, body, self.live)

    @property
    def released(self) -> bool:
        return is_released(self.time)

    def next_dt(self) -> float:
        if self.config.time.stepping == Stepping.FIXED:
            return self.config.time.dt
        if self.last_stats is None:
            return self.limits.binding[1]
        s = self.last_stats
        return timestep.adaptive_step(self.config, max(s.max_speed, 1e-12),
                                      max(s.max_acceleration, 1e-12))

    def step(self) -> StepStats:
        """One step: on the CPU backend the compiled step (:mod:`surfview.simulation.step`),
        the one that :meth:`step_many` takes many of; on the cuda backend phase by phase, the
        board's step between the device's forces and update."""
        dt = self.next_dt()
        if self.compiled_steps is not None and not self.compiled_steps.lockstep:
            return self._compiled_steps(1, dt, self.time)
        return self._phased_step(dt)

    def _phased_step(self, dt: float) -> StepStats:
        """One step through a :class:`~surfview.physics.stepper.PhasedStepper`'s phases."""
        profile = self.stepper.profile  # {} to time each phase (benchmarks/run.py)
        lap = time.perf_counter() if profile is not None else 0.0
        if self.board is not None:
            self.board.place_particles()
            lap = _lap(profile, "board", lap)
        self.stepper.compute_forces()
        lap = time.perf_counter() if profile is not None else 0.0
        if self.board is not None:
            self.board.advance(dt, self.released)
            lap = _lap(profile, "board", lap)
        stats = self.stepper.advance(dt)
        return self._finish_step(stats, dt, time.perf_counter() if profile is not None else 0.0)

    def _finish_step(self, stats: StepStats, dt: float, lap: float = 0.0,
                     rules_applied: bool = False) -> StepStats:
        """The rest of a step after the fluid's update: the watchdog's removals, the open
        boundary, the counts and the time. ``rules_applied``: the open boundary's rules have
        run already (the compiled steps stopped for an inflow layer), only the layer is laid."""
        profile = self.stepper.profile
        changed = False
        if not rules_applied:
            if self.config.watchdog.out_of_band == "remove":
                changed = self._remove_out_of_band(stats)
            if stats.outside and self.config.watchdog.out_of_domain == "remove":
                stats = self._remove_out_of_domain(stats)
                changed = True
            if self.config.watchdog.too_fast == "remove" and stats.max_speed > self._speed_limit:
                stats = self._remove_lone_fast(stats)
                changed = True
            if (self.open_boundary is not None
                    and self.stepper.update_open_boundary(self.open_boundary, dt)):
                changed = True
        elif self.stepper.lay_due_layers(self.open_boundary):
            changed = True
        if changed:
            self.stepper.particles_changed()
        if self.open_boundary is not None or self.config.watchdog.out_of_band == "remove":
            _lap(profile, "open_boundary", lap)
        self.particle_steps += self.stepper.n
        self.steps += 1
        self._advance_clock(dt)
        self.last_stats = stats
        return stats

    def _advance_clock(self, dt: float) -> None:
        if self.config.time.stepping == Stepping.FIXED:
            # no round-off accumulates over long runs
            self.time = self.start_time + self.steps * dt
        else:
            self.time += dt

    @property
    def compiled(self) -> bool:
        """Whether :meth:`step_many` takes many steps in one compiled call: at a fixed dt, on
        the CPU backend or the cuda one (every run of the batch in one meeting,
        :mod:`surfview.simulation.batch_steps`), the phases not being timed
        (``stepper.profile``: a timed step is taken alone)."""
        return (self.compiled_steps is not None
                and self.config.time.stepping == Stepping.FIXED
                and self.stepper.profile is None)

    def steps_to_reach(self, target: float) -> int:
        """The fewest steps (at least one) after which the time is at or past ``target``, at
        the fixed dt; 1 with adaptive stepping."""
        if self.config.time.stepping != Stepping.FIXED:
            return 1
        if target == math.inf:  # (a run without end)
            return 2**62
        dt = self.config.time.dt
        j = max(1, math.ceil((target - self.start_time) / dt) - self.steps)
        while j > 1 and self.start_time + (self.steps + j - 1) * dt >= target:
            j -= 1
        while self.start_time + (self.steps + j) * dt < target:
            j += 1
        return j

    def step_many(self, max_steps: int) -> StepStats:
        """Up to ``max_steps`` steps, at least one, as many in one compiled call as may be
        taken (:attr:`compiled`; else one step): the same steps as :meth:`step` takes one by
        one. Returns the last step's statistics."""
        if not self.compiled or (max_steps <= 1 and not self.compiled_steps.lockstep):
            return self.step()
        return self._compiled_steps(max_steps, self.config.time.dt)

    def _compiled_steps(self, max_steps: int, dt: float, now: float | None = None
                        ) -> StepStats:
        """Up to ``max_steps`` compiled steps (from ``now``: one step at the run's time), the
        step cut short finished in Python."""
        from .step import EXIT_AFTER_UPDATE, EXIT_CAPACITY, EXIT_LAYER_DUE

        why, whole, _ = self.compiled_steps.advance(max_steps, dt, now)
        if whole:
            self.steps += whole
            self._advance_clock(dt)
        stats = StepStats.from_vector(self.compiled_steps.stats)
        lap = time.perf_counter() if self.stepper.profile is not None else 0.0
        if why == EXIT_AFTER_UPDATE:
            return self._finish_step(stats, dt, lap)
        if why == EXIT_LAYER_DUE:
            return self._finish_step(stats, dt, lap, rules_applied=True)
        if why == EXIT_CAPACITY:
            self.compiled_steps.grow_pairs()
            return self.step()  # the step again, with room for its pairs
        self.last_stats = stats
        return stats

    def _remove_out_of_band(self, stats: StepStats) -> bool:
        """Remove fluid particles whose density left the band (``out_of_band: remove``)."""
        lo, hi = watchdog.density_limits(self.config)
        if lo <= stats.min_density and stats.max_density <= hi:
            return False
        count = self.stepper.remove_fluid_outside_band(lo, hi)
        self.removals.add("out_of_band", count, self.time)
        return count > 0

    def _remove_out_of_domain(self, stats: StepStats) -> StepStats:
        """Remove the fluid particles outside domain.min..max (``out_of_domain: remove``); the
        step's stats, which count fluid coordinates outside, then count none (the board has its
        own check, :meth:`board_outside`)."""
        count = self.stepper.remove_fluid_outside_domain(self.config.domain.min,
                                                         self.config.domain.max)
        self.removals.add("out_of_domain", count, self.time)
        return dataclasses.replace(stats, outside=0)

    @property
    def _speed_limit(self) -> float:
        return self.config.watchdog.max_speed_fraction * self.config.physics.sound_speed

    def _remove_lone_fast(self, stats: StepStats) -> StepStats:
        """Remove the fluid particles faster than the watchdog's limit that are alone in the
        air (``too_fast: remove``, :func:`watchdog.lone_neighbours`); the step's stats then
        hold the largest speed left, which the watchdog judges (one still too fast is in the
        water: the flow itself)."""
        ph = self.config.physics
        count, fastest = self.stepper.remove_lone_fast_fluid(
            self._speed_limit, 2.0 * ph.h, watchdog.lone_neighbours(ph.smoothing_ratio))
        self.removals.add("too_fast", count, self.time)
        return dataclasses.replace(stats, max_speed=fastest)

    @property
    def removed_out_of_band(self) -> int:
        return self.removals.total["out_of_band"]

    @property
    def removed_out_of_domain(self) -> int:
        return self.removals.total["out_of_domain"]

    @property
    def removed(self) -> int:
        """Fluid particles removed in all, for leaving the density band or the domain, or
        alone too fast."""
        return sum(self.removals.total.values())

    def board_outside(self) -> bool:
        if self.board is None:
            return False
        x = self.board.body.position
        return bool(np.any(x < np.asarray(self.config.domain.min))
                    or np.any(x > np.asarray(self.config.domain.max)))

    def sample(self) -> dict[str, float]:
        return self.observables.sample(self.stepper)



def _lap(profile: dict | None, phase: str, since: float) -> float:
    """Add the wall time since ``since`` to ``profile[phase]`` (when profiling); the time now."""
    if profile is None:
        return 0.0
    now = time.perf_counter()
    profile[phase] = profile.get(phase, 0.0) + now - since
    return now


"""The run loop: a scene becomes a simulation, the loop advances it, observers watch.

The loop owns time: it picks each step (fixed, or adaptive from the stability limits), runs the
watchdog after every step, samples the observables on the scene's schedule and hands each sample
to the observers. Observers (output files, progress bar) never step the simulation; whatever
way the run ends, each observer's ``on_end`` is called with the result, so what was written up
to then is complete.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..interrupts import interrupt_reason
from ..physics.open_boundary import InflowSpec, OpenBoundary, inflow_layers
from ..physics.particles import FLUID, ParticleState
from ..physics.rigid_body import RigidBody
from ..physics.stepper import FluidStepper, StepStats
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
from .board import BoardSystem, surfer_point_masses
from .observables import Observables

log = logging.getLogger(__name__)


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
        self.relaxation: Relaxation | None = None
        # every parameter change made while running: (step, time, key, value, source)
        self.parameter_log: list[tuple[int, float, str, float, str]] = []
        # fluid particles the watchdog removed: out of the band, the domain, alone too fast
        self.removals = watchdog.Removals(config.watchdog.removal_window)
        self.compiled_steps = None  # the compiled steps' driver, where they apply (step_many)
        if config.time.stepping == Stepping.FIXED:
            if isinstance(self.stepper, FluidStepper) and self.stepper.park_far_walls:
                from .compiled_steps import CompiledSteps

                self.compiled_steps = CompiledSteps(self)
            elif config.physics.backend == Backend.CUDA:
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
        section, name = key.split(".")
        if self.board is not None:
            self.board.gains.set(key, value)  # what the board's step reads
        # and the configuration, so that what the run reports shows the values in force
        setattr(getattr(self.config, section), name, value)
        if key == "surfer.weight" and self.board is not None and self.config.surfer.carried:
            # a heavier surfer is heavier on the board too: its carried mass follows W
            self.board.body.set_point_masses(surfer_point_masses(self.config))
        self.parameter_log.append((self.steps, self.time, key, value, source))
        return value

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
        return BoardSystem(c, self.stepper, body)

    @property
    def released(self) -> bool:
        return self.time >= -1e-12

    def next_dt(self) -> float:
        if self.config.time.stepping == Stepping.FIXED:
            return self.config.time.dt
        if self.last_stats is None:
            return self.limits.binding[1]
        s = self.last_stats
        return timestep.adaptive_step(self.config, max(s.max_speed, 1e-12),
                                      max(s.max_acceleration, 1e-12))

    def step(self) -> StepStats:
        dt = self.next_dt()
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
        """Whether :meth:`step_many` runs steps in one compiled call: the CPU backend at a
        fixed dt with the walls parked, or the cuda backend at a fixed dt (every run of the
        batch in one meeting, :mod:`surfview.simulation.batch_steps`); the phases not being
        timed (``stepper.profile``), and after the first step (which starts numba's threads
        from a parallel kernel, so that no cached caller of one is a process's first: numba
        issue 8578)."""
        return (self.compiled_steps is not None and self.steps > 0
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
        """Up to ``max_steps`` steps, at least one, as many in one compiled call as
        :mod:`surfview.simulation.compiled_steps` may take (:attr:`compiled`; else one step),
        the same steps as :meth:`step` would take one by one. Returns the last step's
        statistics."""
        if not self.compiled or (max_steps <= 1 and not self.compiled_steps.lockstep):
            return self.step()
        from .compiled_steps import EXIT_AFTER_UPDATE, EXIT_CAPACITY, EXIT_LAYER_DUE

        dt = self.config.time.dt
        why, whole, _ = self.compiled_steps.advance(max_steps, dt)
        if whole:
            self.steps += whole
            self._advance_clock(dt)
        stats = StepStats.from_vector(self.compiled_steps.stats)
        if why == EXIT_AFTER_UPDATE:
            return self._finish_step(stats, dt)
        if why == EXIT_LAYER_DUE:
            return self._finish_step(stats, dt, rules_applied=True)
        if why == EXIT_CAPACITY:
            return self.step()  # the pair list grows in Python, and this step is taken there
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


RELAXATION_SAMPLE_INTERVAL = 0.01  # s between the relaxation's kinetic-energy samples


def _lap(profile: dict | None, phase: str, since: float) -> float:
    """Add the wall time since ``since`` to ``profile[phase]`` (when profiling); the time now."""
    if profile is None:
        return 0.0
    now = time.perf_counter()
    profile[phase] = profile.get(phase, 0.0) + now - since
    return now


@dataclass
class RunResult:
    status: str
    reason: str
    steps: int
    sim_time: float
    wall_time_s: float
    stepping_wall_time_s: float  # wall time of steps 2.., without the first step's JIT compile
    particle_steps_per_s: float  # all particles (fluid and wall), over the timed steps
    failed_at: dict | None = None


class Observer(Protocol):
    def on_start(self, sim: Simulation) -> None: ...
    def on_sample(self, sim: Simulation, row: dict[str, float]) -> None: ...
    def on_end(self, sim: Simulation, result: RunResult) -> None: ...


class StepObserver(Observer, Protocol):
    """An observer that also sees the steps (a recorder writing frames every k steps): its
    ``on_step`` is called after every step, or, where the steps run compiled several at a
    time (:meth:`Simulation.step_many`), after the last of as many as its optional
    ``steps_until_due(sim)`` allows (one step for an observer without it)."""

    def on_step(self, sim: Simulation) -> None: ...


class RunControl(Protocol):
    """Called by the loop before every step (relaxation included), from the stepping thread:
    the place to apply parameter changes, to wait while paused; returns False to end the run
    (status ``stopped``). Where the steps run compiled several at a time, it is called before
    each such call, of at most as many steps as its optional ``steps_until_due(sim)`` allows
    (one step for a control without it)."""

    def between_steps(self, sim: Simulation) -> bool: ...


def check_step(sim: Simulation, stats: StepStats) -> watchdog.Failure | None:
    failure = watchdog.check(stats, sim.config)
    if failure is None and sim.removed:
        failure = watchdog.removed_too_many(sim.removals.recent(sim.time),
                                            int((sim.state.kind == FLUID).sum()), sim.config)
    if failure is None and sim.board_outside():
        failure = watchdog.Failure(watchdog.BODY_LEFT_DOMAIN,
                                   f"the board's centre "
                                   f"{np.round(sim.board.body.position, 3).tolist()} "
                                   f"left the domain")
    return failure


SETTLED_CHANGE = 0.05  # relative change of the fluid's kinetic energy over the last fifth
SETTLED_ENERGY = 1e-4  # J/kg: water at rest (rms speed under 1 cm/s)


@dataclass
class Relaxation:
    """How the relaxation stage (t < 0, the board held) ended; summary.json's ``relaxation``."""

    duration: float
    settled: bool
    particles_at_release: int
    fluid_at_release: int
    kinetic_energy_change_last_fifth: float | None = None
    kinetic_energy_per_kg: float | None = None

    def as_dict(self) -> dict:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


class Schedule:
    """Calls ``action(sim)`` at the first step at or past each ``interval`` of simulated time
    from ``start`` (a late step skips the times it passed, never calls twice)."""

    def __init__(self, interval: float, action: Callable[[Simulation], None], start: float):
        self.interval, self.action, self.next_time = interval, action, start

    def steps_until_due(self, sim: Simulation) -> int:
        """How many steps may be taken before this schedule must look (at least one)."""
        return sim.steps_to_reach(self.next_time - 1e-12)

    def due(self, sim: Simulation) -> None:
        if sim.time >= self.next_time - 1e-12:
            self.action(sim)
            missed = math.floor((sim.time - self.next_time) / self.interval) + 1
            self.next_time += self.interval * max(1, missed)


def advance(sim: Simulation, until: float, control: RunControl | None = None,
            step_observers: list[StepObserver] = (), schedules: list[Schedule] = (),
            check_every: int = 1, stage: str = "") -> None:
    """Step ``sim`` until its time reaches ``until``: the one step loop of the relaxation and the
    run. Before each step ``control`` may stop it; after each, the step observers see it, the
    watchdog checks it (every ``check_every`` steps and at the end) and the schedules that are
    due run. Stops half a step early, so that rounding never adds a step past the end. A stop
    or a failed check raises :class:`_Stopped`, its reason prefixed with ``stage``."""
    while sim.time < until - 0.5 * sim.next_dt():
        if control is not None and not control.between_steps(sim):
            raise _Stopped(watchdog.STOPPED, f"stopped{' ' + stage if stage else ''}")
        stats = sim.step_many(_steps_allowed(sim, until, control, step_observers, schedules,
                                             check_every))
        for obs in step_observers:
            obs.on_step(sim)
        if sim.steps % check_every == 0 or sim.time >= until - 0.5 * sim.next_dt():
            failure = check_step(sim, stats)
            if failure is not None:
                raise _Stopped(failure.status,
                               (f"{stage}: " if stage else "") + failure.reason)
        for schedule in schedules:
            schedule.due(sim)


MAX_STEPS_PER_CALL = 20  # steps in one compiled call at most: the viewer's changes wait no longer


def _steps_allowed(sim: Simulation, until: float, control: RunControl | None, step_observers,
                   schedules, check_every: int) -> int:
    """How many steps the loop may take before anything outside the step must look: the end
    at ``until``, the next schedule due, the next watchdog check, what the run control and
    each step observer say (``steps_until_due``; one step for one that does not say). A step
    that the watchdog would stop (its statistics, a removal, the board outside the domain) ends a
    compiled call where it happens, so with a check after every step the checks still see
    every step that could fail."""
    if not sim.compiled:
        return 1
    allowed = min(MAX_STEPS_PER_CALL, sim.steps_to_reach(until - 0.5 * sim.config.time.dt))
    if check_every > 1:  # the checks at the same steps as one by one (a failing step ends a
        allowed = min(allowed, check_every - sim.steps % check_every)  # compiled call anyway)
    for schedule in schedules:
        allowed = min(allowed, schedule.steps_until_due(sim))
    for obs in [control, *step_observers] if control is not None else step_observers:
        until_due = getattr(obs, "steps_until_due", None)
        allowed = min(allowed, until_due(sim) if until_due is not None else 1)
    return max(allowed, 1)


def relax(sim: Simulation, control: RunControl | None = None,
          step_observers: list[StepObserver] = ()) -> Relaxation | None:
    """Run the relaxation stage (t < 0, board held) and say how settled it ended.

    Settled means that over the last fifth of the stage the fluid's kinetic energy changed by
    less than SETTLED_CHANGE (a flow such as the sheet on the ramp has reached its steady state)
    or stayed below SETTLED_ENERGY (water at rest). The energy is sampled every
    RELAXATION_SAMPLE_INTERVAL, or 25 times over a shorter stage, so that its last fifth holds
    several samples; with fewer than three there (a stage of a few steps) only the energy level
    can tell. A failed check raises :class:`_Stopped`.
    """
    if sim.time >= 0:
        return None
    duration = -sim.start_time
    energies: list[tuple[float, float]] = []

    def sample_energy(s: Simulation) -> None:
        energies.append((s.time, s.observables.kinetic_energy(s.stepper)))

    sampling = Schedule(min(RELAXATION_SAMPLE_INTERVAL, duration / 25.0), sample_energy,
                        sim.time)
    advance(sim, 0.0, control, step_observers, [sampling], stage="during relaxation")
    fluid = sim.state.kind == FLUID
    result = Relaxation(duration=duration, settled=False, particles_at_release=sim.state.n,
                        fluid_at_release=int(fluid.sum()))
    t = np.array([e[0] for e in energies])
    ke = np.array([e[1] for e in energies])
    late = t >= -0.2 * duration
    if not late.any():
        return result
    change = float((ke[late].max() - ke[late].min()) / max(ke[late].mean(), 1e-30))
    per_kg = float(ke[late].max() / sim.state.mass[fluid].sum())
    steady = bool(change < SETTLED_CHANGE and late.sum() >= 3)
    return dataclasses.replace(result, settled=steady or per_kg < SETTLED_ENERGY,
                               kinetic_energy_change_last_fifth=change,
                               kinetic_energy_per_kg=per_kg)


class _StepTimer:
    """Wall time and particle-steps from the end of the first step (which compiles and warms
    up) to the last, for the run's particle-steps/s."""

    def __init__(self):
        self.after_first: float | None = None
        self.first_particle_steps = 0

    def steps_until_due(self, sim: Simulation) -> int:
        return 1 if self.after_first is None else MAX_STEPS_PER_CALL

    def on_step(self, sim: Simulation) -> None:
        if self.after_first is None:
            self.after_first = time.perf_counter()
            self.first_particle_steps = sim.particle_steps


def run(sim: Simulation, duration: float, observers: list[Observer] = (),
        control: RunControl | None = None) -> RunResult:
    """Relax the scene if it asks for it, then advance ``sim`` by ``duration`` seconds of
    simulated time from the release at t = 0 (``math.inf``: until stopped), or until a check
    fails.

    Ctrl-C ends the run as ``interrupted``, ``control`` returning False as ``stopped``; observers
    still receive ``on_end``.
    """
    config = sim.config
    status, reason, failed_at = watchdog.COMPLETED, "", None
    start = time.perf_counter()
    timer = _StepTimer()
    for k, obs in enumerate(observers):
        try:
            obs.on_start(sim)
        except BaseException as err:
            # the observers already started close what they opened (a recording stream, a
            # file), then the failure goes on to the caller
            ended = watchdog.OUTPUT_FAILED if isinstance(err, OSError) else watchdog.ERROR
            failed = RunResult(ended, str(err), sim.steps, sim.time, 0.0, 0.0, 0.0,
                               {"step": sim.steps, "time": sim.time})
            for started in observers[:k]:
                try:
                    started.on_end(sim, failed)
                except Exception:
                    log.exception("could not close an observer after a failed start")
            raise
    step_observers = [obs for obs in observers if hasattr(obs, "on_step")]
    sampled = _Sampler(observers)
    try:
        sim.relaxation = relax(sim, control, step_observers)
        sampled(sim)  # the state at the release
        sampling = Schedule(config.observe.sample_interval, sampled,
                            sim.time + config.observe.sample_interval)
        advance(sim, max(sim.time, 0.0) + duration, control, [*step_observers, timer],
                [sampling], check_every=config.watchdog.every)
    except _Stopped as stop:
        status, reason = stop.status, stop.reason
        failed_at = {"step": sim.steps, "time": sim.time}
        log.warning("run stopped at step %d, t = %.4f s: %s", sim.steps, sim.time, reason)
    except KeyboardInterrupt as err:  # Ctrl-C, or SIGTERM where the command turned it into one
        status, reason = watchdog.INTERRUPTED, interrupt_reason(err)
        failed_at = {"step": sim.steps, "time": sim.time}
    except OSError as err:  # an observer could not write (disk full): end as a run, not a crash
        failure = watchdog.output_failure(err)
        status, reason = failure.status, failure.reason
        failed_at = {"step": sim.steps, "time": sim.time}  # each front end says it, once
    end = time.perf_counter()
    try:
        if status != watchdog.OUTPUT_FAILED and sim.time >= 0 and _finite_state(sim):
            sampled.finish(sim)  # the state where the run ended, even between samples
    except OSError as err:
        failure = watchdog.output_failure(err)
        status, reason = failure.status, failure.reason
        failed_at = {"step": sim.steps, "time": sim.time}
    except Exception:  # a diverged state may not even be sampleable; keep what we have
        log.exception("could not sample the final state")
    stepping = end - timer.after_first if timer.after_first is not None else 0.0
    timed = sim.particle_steps - timer.first_particle_steps
    rate = timed / stepping if stepping > 0 and timed > 0 else 0.0
    result = RunResult(status, reason, sim.steps, sim.time, end - start, stepping, rate, failed_at)
    for obs in observers:  # every observer closes its files, even when one of them cannot
        try:
            obs.on_end(sim, result)
        except OSError as err:
            failure = watchdog.output_failure(err)
            if result.status != watchdog.OUTPUT_FAILED:
                # the observers after this one (the summary last) record the failure
                result = dataclasses.replace(
                    result, status=failure.status, reason=failure.reason,
                    failed_at=failed_at or {"step": sim.steps, "time": sim.time})
            elif failure.reason != result.reason:
                log.warning("%s", failure.reason)
    return result


class _Sampler:
    """Samples the observables and hands the row to every observer; ``last`` is the time of
    the last row, ``handed`` how many observers have it."""

    def __init__(self, observers: list[Observer]):
        self.observers, self.last = observers, -math.inf
        self.row: dict = {}
        self.handed = 0

    def __call__(self, sim: Simulation) -> None:
        self.row, self.handed = {"t": sim.time, **sim.sample()}, 0
        self.last = sim.time
        for obs in self.observers:
            obs.on_sample(sim, self.row)
            self.handed += 1

    def finish(self, sim: Simulation) -> None:
        """At the run's end: a row of the state where it ended if that is past the last one;
        else the last row to the observers an interrupt (Ctrl-C, SIGTERM) kept it from, so
        that each has every row once."""
        if sim.time > self.last:
            self(sim)
            return
        for obs in self.observers[self.handed:]:
            obs.on_sample(sim, self.row)
            self.handed += 1


def _finite_state(sim: Simulation) -> bool:
    s = sim.state
    return bool(np.isfinite(s.pos).all() and np.isfinite(s.vel).all() and np.isfinite(s.rho).all())


class _Stopped(Exception):
    def __init__(self, status: str, reason: str):
        super().__init__(reason)
        self.status, self.reason = status, reason

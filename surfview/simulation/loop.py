"""The run loop: the loop advances a simulation, observers watch.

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

from ..interrupts import at_step_boundary, between_steps, deferred, interrupt_reason, raise_pending
from ..physics.particles import FLUID
from ..physics.stepper import StepStats
from . import checkpoint, watchdog
from .checkpoint import Checkpoint, Checkpointing
from .simulation import Simulation

log = logging.getLogger(__name__)


RELAXATION_SAMPLE_INTERVAL = 0.01  # s between the relaxation's kinetic-energy samples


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
    (one step for a control without it). It may raise :class:`Rewind` to take the run back to
    a checkpoint the run kept."""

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
    kept_from: str | None = None  # a relaxed start: the cached state it was read from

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
            # the next time first: an action that saves the run (a checkpoint) saves it
            missed = math.floor((sim.time - self.next_time) / self.interval) + 1
            self.next_time += self.interval * max(1, missed)
            self.action(sim)


def advance(sim: Simulation, until: float, control: RunControl | None = None,
            step_observers: list[StepObserver] = (), schedules: list[Schedule] = (),
            check_every: int = 1, stage: str = "") -> None:
    """Step ``sim`` until its time reaches ``until``: the one step loop of the relaxation and the
    run. Before each step ``control`` may stop it; after each, the step observers see it, the
    watchdog checks it (every ``check_every`` steps and at the end) and the schedules that are
    due run. Stops half a step early, so that rounding never adds a step past the end. A stop
    or a failed check raises :class:`_Stopped`, its reason prefixed with ``stage``."""
    while sim.time < until - 0.5 * sim.next_dt():
        with at_step_boundary():  # Ctrl-C and SIGTERM are taken here
            raise_pending()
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


def relax(sim: Simulation, control: RunControl | None, step_observers: list[StepObserver],
          state: _RunState) -> Relaxation | None:
    """Run the relaxation stage (t < 0, board held) and say how settled it ended.

    Settled means that over the last fifth of the stage the fluid's kinetic energy changed by
    less than SETTLED_CHANGE (a flow such as the sheet on the ramp has reached its steady state)
    or stayed below SETTLED_ENERGY (water at rest). The energy is sampled every
    RELAXATION_SAMPLE_INTERVAL, or 25 times over a shorter stage, so that its last fifth holds
    several samples; with fewer than three there (a stage of a few steps) only the energy level
    can tell. A failed check raises :class:`_Stopped`. ``state`` keeps the energy samples and
    their schedule (a checkpoint saves them; a run resumed in its relaxation goes on with them).
    """
    if sim.time >= 0:
        return None
    duration = -sim.start_time
    energies = state.relax_energies

    def sample_energy(s: Simulation) -> None:
        energies.append((s.time, s.observables.kinetic_energy(s.stepper)))

    state.relax_sampling = Schedule(min(RELAXATION_SAMPLE_INTERVAL, duration / 25.0),
                                    sample_energy, sim.time)
    if state.relax_sample_next is not None:  # (a run resumed in its relaxation)
        state.relax_sampling.next_time = state.relax_sample_next
    advance(sim, 0.0, control, step_observers, [state.relax_sampling, *state.saving_schedule],
            stage="during relaxation")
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
        control: RunControl | None = None, checkpoints: Checkpointing | None = None,
        resume: Checkpoint | None = None, start: Checkpoint | None = None,
        on_release: Callable[[Checkpoint, bool], None] | None = None) -> RunResult:
    """Relax the scene if it asks for it, then advance ``sim`` by ``duration`` seconds of
    simulated time from the release at t = 0 (``math.inf``: until stopped), or until a check
    fails.

    Ctrl-C ends the run as ``interrupted``, ``control`` returning False as ``stopped``; observers
    still receive ``on_end``. With ``checkpoints`` the run is saved every
    ``checkpoints.every`` seconds of simulated time, on Ctrl-C and SIGTERM (taken between two
    steps) and at its end (:mod:`surfview.simulation.checkpoint`); ``resume``: ``sim`` was
    restored from that checkpoint, and the run goes on from it (each observer with an
    ``on_resume(sim, state)`` takes what it saved there instead of starting afresh). ``start``:
    ``sim`` was restored from a state saved at the release (:mod:`.relaxed_start`), which the
    run starts from as if it had relaxed, its observers afresh. ``on_release`` is handed the
    state at the release of a run that relaxed, and whether a live value changed on the way.
    """
    config = sim.config
    status, reason, failed_at = watchdog.COMPLETED, "", None
    began = time.perf_counter()
    timer = _StepTimer()
    state = _RunState.starting(sim, resume, start)
    changes_before = len(sim.parameter_log)
    _start_observers(sim, observers, resume)
    step_observers = [obs for obs in observers if hasattr(obs, "on_step")]
    sampled = state.sampler = _Sampler(observers, state.sample_last)
    state.plan_checkpoints(sim, checkpoints, observers)
    try:
        with deferred():
            # (a start is a state at the release: the relaxation, which ends up to half a step
            # before t = 0, is done)
            if sim.time < 0 and start is None:
                sim.relaxation = relax(sim, control, step_observers, state)
                if on_release is not None:  # (before the row at the release, as a start has it)
                    on_release(checkpoint.capture(sim, state.as_dict()),
                               len(sim.parameter_log) > changes_before)
            if state.release_time is None:
                sampled(sim)  # the state at the release
                state.release_time = max(sim.time, 0.0)
            sampling = state.sampling = Schedule(config.observe.sample_interval, sampled,
                                                 sim.time + config.observe.sample_interval)
            if state.sample_next is not None:
                sampling.next_time = state.sample_next
            while True:
                try:
                    advance(sim, state.release_time + duration, control,
                            [*step_observers, timer], [sampling, *state.saving_schedule],
                            check_every=config.watchdog.every)
                    break
                except Rewind as back:
                    state.rewind(sim, back.checkpoint, observers)
            _save_or_warn(state, sim, "end")  # before a last row off the schedule (finish)
    except _Stopped as stop:
        status, reason = stop.status, stop.reason
        failed_at = {"step": sim.steps, "time": sim.time}
        if status == watchdog.STOPPED:  # (a failed check keeps the last sane checkpoint)
            _save_or_warn(state, sim, "stopped")
        log.warning("run stopped at step %d, t = %.4f s: %s", sim.steps, sim.time, reason)
    except KeyboardInterrupt as err:  # Ctrl-C, or SIGTERM where the command turned it into one
        status, reason = watchdog.INTERRUPTED, interrupt_reason(err)
        failed_at = {"step": sim.steps, "time": sim.time}
        if between_steps(err):  # (an interrupt anywhere else leaves half a step)
            _save_or_warn(state, sim, "interrupted")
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
    result = RunResult(status, reason, sim.steps, sim.time, end - began, stepping, rate, failed_at)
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


def _start_observers(sim: Simulation, observers: list[Observer],
                     resume: Checkpoint | None) -> None:
    """Each observer's ``on_start`` (on a resume, ``on_resume`` with what it saved, where it
    has one); one that fails has the ones started before it closed, then the failure goes on
    to the caller."""
    for k, obs in enumerate(observers):
        try:
            go_on = getattr(obs, "on_resume", None) if resume is not None else None
            if go_on is not None:
                go_on(sim, checkpoint.observer_state(resume, type(obs).__name__))
            else:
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


def _save_or_warn(state: _RunState, sim: Simulation, why: str) -> None:
    """A checkpoint (every so often, or as the run ends); one that cannot be written (a full
    disk) is said, once a run, the previous one stays, and the run goes on."""
    try:
        state.save(sim, why)
    except OSError as err:
        if not state.save_failed:
            log.warning("could not write the checkpoint at t = %.4f s: %s; the previous one is "
                        "kept and the run goes on", sim.time, err)
        state.save_failed = True


class _RunState:
    """What the run loop keeps besides the simulation, which a checkpoint saves: the
    relaxation's energy samples, the schedules (samples, checkpoints), the last row's time and
    the time of the release."""

    def __init__(self):
        self.relax_energies: list[tuple[float, float]] = []
        self.relax_sample_next: float | None = None
        self.relax_sampling: Schedule | None = None
        self.sample_next: float | None = None
        self.sample_last = -math.inf
        self.sampling: Schedule | None = None
        self.sampler: _Sampler | None = None
        self.release_time: float | None = None
        self.checkpoint_next: float | None = None
        self.saving_schedule: list[Schedule] = []
        self.save_failed = False  # a checkpoint could not be written (said once)
        self._saving: Checkpointing | None = None
        self._observers: list[Observer] = []

    @classmethod
    def starting(cls, sim: Simulation, resume: Checkpoint | None,
                 start: Checkpoint | None) -> _RunState:
        """A run's state as it starts: ``resume``'s, a relaxed ``start``'s (its checkpoints
        planned from now), or new."""
        if resume is not None:
            return cls.resumed(resume, sim)
        if start is None:
            return cls()
        state = cls.resumed(start, sim)
        state.checkpoint_next = None  # (saved from now on, as the run's own setting has it)
        if sim.relaxation is not None:
            kept = str(start.path) if start.path is not None else "the release a run kept"
            sim.relaxation = dataclasses.replace(sim.relaxation, kept_from=kept)
        return state

    @classmethod
    def resumed(cls, saved: Checkpoint, sim: Simulation) -> _RunState:
        """The state a checkpoint saved (the simulation restored from it already)."""
        state = cls()
        loop = saved.meta["loop"]
        state.relax_energies = [(float(t), float(e)) for t, e in loop["relax_energies"]]
        state.relax_sample_next = loop["relax_sample_next"]
        state.sample_next, state.sample_last = loop["sample_next"], loop["sample_last"]
        state.release_time, state.checkpoint_next = loop["release_time"], loop["checkpoint_next"]
        relaxation = saved.meta["simulation"]["relaxation"]
        if relaxation is not None:
            sim.relaxation = Relaxation(**relaxation)
        return state

    def plan_checkpoints(self, sim: Simulation, saving: Checkpointing | None,
                         observers: list[Observer]) -> None:
        """Save the run every ``saving.every`` of simulated time from now (or from where the
        checkpoint resumed from had planned it)."""
        self._saving, self._observers = saving, observers
        if saving is None or not saving.every:
            return
        # at whole multiples of the interval from the release (t = 0): 2, 4, 6 s
        first = (math.floor(sim.time / saving.every + 1e-9) + 1) * saving.every
        schedule = Schedule(saving.every, lambda s: _save_or_warn(self, s, "every"), first)
        if self.checkpoint_next is not None:
            schedule.next_time = self.checkpoint_next
        self.saving_schedule = [schedule]

    def as_dict(self) -> dict:
        def next_of(schedule: Schedule | None, saved: float | None) -> float | None:
            return schedule.next_time if schedule is not None else saved

        return {"relax_energies": [list(e) for e in self.relax_energies],
                "relax_sample_next": next_of(self.relax_sampling, self.relax_sample_next),
                "sample_next": next_of(self.sampling, self.sample_next),
                "sample_last": self.sampler.last if self.sampler else self.sample_last,
                "release_time": self.release_time,
                "checkpoint_next": next_of(self.saving_schedule[0] if self.saving_schedule
                                           else None, self.checkpoint_next)}

    def save(self, sim: Simulation, why: str) -> None:
        """A checkpoint of the run as it stands between two steps, to ``saving`` (none
        without). One kept only in memory, to go back to within this run (:class:`Rewind`),
        holds no observer's state: the observers keep their own, and cut it back by time."""
        if self._saving is None:
            return
        began = time.perf_counter()
        states = {type(obs).__name__: obs.checkpoint_state(sim) for obs in self._observers
                  if hasattr(obs, "checkpoint_state")} if self._saving.path is not None else {}
        taken = checkpoint.capture(sim, self.as_dict(), states)
        self._saving.save(taken, why, capture_s=time.perf_counter() - began)

    def rewind(self, sim: Simulation, saved: Checkpoint, observers: list[Observer]) -> None:
        """Back to ``saved``, a checkpoint this run took after its release: the simulation, the
        schedules as they stood then, then each observer's ``on_rewind``."""
        checkpoint.restore(sim, saved)
        loop = saved.meta["loop"]
        self.sampling.next_time = loop["sample_next"]
        self.sampler.last = loop["sample_last"]
        if self.saving_schedule and loop["checkpoint_next"] is not None:
            self.saving_schedule[0].next_time = loop["checkpoint_next"]
        for obs in observers:
            on_rewind = getattr(obs, "on_rewind", None)
            if on_rewind is not None:
                on_rewind(sim, saved)


class _Sampler:
    """Samples the observables and hands the row to every observer; ``last`` is the time of
    the last row, ``handed`` how many observers have it."""

    def __init__(self, observers: list[Observer], last: float = -math.inf):
        self.observers, self.last = observers, last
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


class Rewind(Exception):
    """Raised by a :class:`RunControl` between two steps to take the run back to ``checkpoint``
    (one this run kept, at or after the release) and on from there: the run restores it and
    its schedules as they stood then, and each observer with an ``on_rewind(sim, checkpoint)``
    takes the going back (a live view branches, the run folder keeps the earlier rows)."""

    def __init__(self, checkpoint: Checkpoint):
        super().__init__(f"back to t = {checkpoint.time:.4f} s")
        self.checkpoint = checkpoint


class _Stopped(Exception):
    def __init__(self, status: str, reason: str):
        super().__init__(reason)
        self.status, self.reason = status, reason

"""The run loop: a scene becomes a simulation, the loop advances it, observers watch.

The loop owns time: it picks each step (fixed, or adaptive from the stability limits), runs the
watchdog after every step, samples the observables on the scene's schedule and hands each sample
to the observers. Observers (output files, progress bar, later viewer and recorder) never step
the simulation; whatever way the run ends, each observer's ``on_end`` is called with the result,
so what was written up to then is complete.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np


from ..physics.neighbours import FLUID
from ..physics.stepper import FluidStepper, StepStats
from ..scene.build import build_particles, count_particles, fluid_parameters
from ..scene.loader import ConfigError
from ..scene.schema import SceneConfig
from . import timestep, watchdog
from .observables import Observables

log = logging.getLogger(__name__)


class Simulation:
    """A scene's particles and stepper, with simulated time and step count."""

    def __init__(self, config: SceneConfig):
        self.config = config
        self.state = build_particles(config)
        if not (self.state.kind == FLUID).any():
            raise ConfigError("fluid = []: the scene has no fluid; add at least one block under 'fluid'")
        self.counts = count_particles(config)
        lower, upper = np.asarray(config.domain.min), np.asarray(config.domain.max)
        outside = ~np.all((self.state.pos >= lower) & (self.state.pos <= upper), axis=1)
        if outside.any():
            lo, hi = self.state.pos.min(axis=0), self.state.pos.max(axis=0)
            raise ConfigError(
                f"domain.min = {list(config.domain.min)}, domain.max = {list(config.domain.max)}: "
                f"{int(outside.sum())} particle(s) of the scene start outside; the particles span "
                f"{np.round(lo, 3).tolist()} .. {np.round(hi, 3).tolist()}, so the domain must "
                f"contain that box")
        fluid = self.state.kind == FLUID
        self.limits = timestep.estimate_limits(config, self.state.pos, self.state.vel, fluid)
        timestep.check_fixed_step(config, self.limits)
        self.stepper = FluidStepper(self.state, fluid_parameters(config), config.domain.min,
                                    config.domain.max)
        self.observables = Observables(config)
        self.time = 0.0
        self.steps = 0
        self.last_stats: StepStats | None = None

    def next_dt(self) -> float:
        if self.config.time.stepping == "fixed":
            return self.config.time.dt
        if self.last_stats is None:
            return self.limits.binding[1]
        s = self.last_stats
        return timestep.adaptive_step(self.config, max(s.max_speed, 1e-12),
                                      max(s.max_acceleration, 1e-12))

    def step(self) -> StepStats:
        dt = self.next_dt()
        stats = self.stepper.step(dt)
        self.steps += 1
        if self.config.time.stepping == "fixed":
            self.time = self.steps * dt  # no round-off accumulates over long runs
        else:
            self.time += dt
        self.last_stats = stats
        return stats

    def sample(self) -> dict[str, float]:
        return self.observables.sample(self.stepper)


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


def run(sim: Simulation, duration: float, observers: list[Observer] = ()) -> RunResult:
    """Advance ``sim`` by ``duration`` seconds of simulated time, or until a check fails.

    Ctrl-C ends the run as ``interrupted``; observers still receive ``on_end``.
    """
    config = sim.config
    end_time = sim.time + duration
    interval = config.observe.sample_interval
    next_sample = sim.time
    status, reason, failed_at = watchdog.COMPLETED, "", None
    start = time.perf_counter()
    after_first = None
    first_step = sim.steps
    for obs in observers:
        obs.on_start(sim)

    last_emitted = [-math.inf]

    def emit() -> None:
        row = {"t": sim.time, **sim.sample()}
        last_emitted[0] = sim.time
        for obs in observers:
            obs.on_sample(sim, row)

    try:
        emit()
        next_sample += interval
        # Stop half a step early so that rounding never adds a step past the end.
        while sim.time < end_time - 0.5 * sim.next_dt():
            stats = sim.step()
            if after_first is None:
                after_first = time.perf_counter()
            if sim.steps % config.watchdog.every == 0 or sim.time >= end_time:
                failure = watchdog.check(stats, config)
                if failure is not None:
                    status, reason = failure.status, failure.reason
                    failed_at = {"step": sim.steps, "time": sim.time}
                    log.warning("run stopped at step %d, t = %.4f s: %s", sim.steps, sim.time, reason)
                    break
            if sim.time >= next_sample - 1e-12:
                emit()
                next_sample += interval * max(1, math.floor((sim.time - next_sample) / interval) + 1)
    except KeyboardInterrupt:
        status, reason = watchdog.INTERRUPTED, "interrupted (Ctrl-C)"
        failed_at = {"step": sim.steps, "time": sim.time}
    end = time.perf_counter()
    try:
        if sim.time > last_emitted[0]:
            emit()  # the state where the run ended, even between samples
    except Exception:  # a diverged state may not even be sampleable; keep what we have
        log.exception("could not sample the final state")
    stepping = end - after_first if after_first is not None else 0.0
    steps_timed = sim.steps - first_step - 1
    rate = sim.state.n * steps_timed / stepping if stepping > 0 and steps_timed > 0 else 0.0
    result = RunResult(status, reason, sim.steps, sim.time, end - start, stepping, rate, failed_at)
    for obs in observers:
        obs.on_end(sim, result)
    return result

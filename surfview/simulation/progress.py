"""A one-line progress bar on stderr: simulated time, steps per second, ETA."""

from __future__ import annotations

import sys
import time

from .loop import RunResult
from .simulation import Simulation


class ProgressBar:
    """Observer that redraws a bar on a terminal, or prints a line every few seconds elsewhere."""

    def __init__(self, duration: float, stream=None, every_s: float = 0.2):
        self.duration = duration
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.every_s = every_s if self.tty else 5.0

    def on_start(self, sim: Simulation) -> None:
        self.t0 = sim.time
        # the run's end: ``duration`` past the release at t = 0, after a relaxation from
        # t0 < 0 (:func:`surfview.simulation.loop.run`), or past t0 without one
        self.end = max(sim.time, 0.0) + self.duration
        self.steps0 = sim.steps
        self.wall0 = time.perf_counter()
        self.last = 0.0

    def on_sample(self, sim: Simulation, row: dict[str, float]) -> None:
        now = time.perf_counter()
        if now - self.last < self.every_s:
            return
        self.last = now
        self._draw(sim, now)

    def _draw(self, sim: Simulation, now: float, end: str = "") -> None:
        span = self.end - self.t0
        done = min(max((sim.time - self.t0) / span, 0.0), 1.0) if span > 0 else 1.0
        elapsed = now - self.wall0
        rate = (sim.steps - self.steps0) / elapsed if elapsed > 0 else 0.0
        eta = elapsed * (1 - done) / done if done > 0 else float("inf")
        width = 24
        bar = "#" * int(done * width) + "-" * (width - int(done * width))
        line = (f"[{bar}] t = {sim.time:7.3f} / {self.end:.3f} s  "
                f"{rate:7.1f} steps/s  ETA {_fmt(eta)}")
        try:
            if self.tty:
                self.stream.write("\r" + line + end)
            else:
                self.stream.write(line + "\n")
            self.stream.flush()
        except OSError:  # a closed terminal or pipe (ssh gone, `| head`): the run goes on
            self.stream = _Discard()

    def on_end(self, sim: Simulation, result: RunResult) -> None:
        self._draw(sim, time.perf_counter(), end="\n")


def _fmt(seconds: float) -> str:
    if seconds == float("inf"):
        return "--:--"
    m, s = divmod(int(seconds + 0.5), 60)
    return f"{m:02d}:{s:02d}" if m < 60 else f"{m // 60}h{m % 60:02d}m"


class _Discard:
    """Where the bar goes once its stream is gone."""

    def write(self, text: str) -> None:
        pass

    def flush(self) -> None:
        pass

"""A run that steps in the background while people watch and steer it.

:class:`LiveRun` runs the ordinary run loop (:func:`surfview.simulation.loop.run`) in a thread
of its own, with no end time, and plugs into it twice: as an observer (it keeps the sampled
series for the live plots) and as the loop's :class:`~surfview.simulation.loop.RunControl`
(between two steps it applies the parameter changes that arrived, waits while paused, ends the
run when stopped, and copies a frame when the viewer asked for one). The stepping thread never
waits for a viewer: a frame is copied only when one was requested, and a viewer that never asks
costs nothing.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..physics.particles import FLUID, WALL
from ..scene.live import check_live_value
from ..scene.schema import SceneConfig
from ..simulation import checkpoint, loop
from ..simulation.checkpoint import Checkpoint, Checkpointing
from ..simulation.loop import Rewind, RunResult, run
from ..simulation.simulation import Simulation
from ..simulation.threads import use_numba_threads

log = logging.getLogger(__name__)

# what the live plots show, when the scene has it
PLOTTED = ("z", "abs_error", "theta_target", "theta_observed", "T")
KEEP_EVERY_S = 0.25  # simulated time between two of the checkpoints a live run keeps
KEEP_MB = 400.0  # what they may hold together: past it the older half is thinned out
EARLIER_SHOWN = 2  # earlier branches whose lines the plots keep


@dataclass
class BoardFrame:
    position: np.ndarray      # particles' centroid [3]
    wxyz: np.ndarray          # orientation (viser's order)
    extent: np.ndarray        # box size [3]
    nose: np.ndarray          # contact points, world [3]
    tail: np.ndarray
    weight_ratio: float       # T
    weight: float             # W [N]


@dataclass
class Frame:
    """What the viewer draws: a copy, so that the stepping thread may go on at once."""

    serial: int
    sim_time: float
    steps: int
    fluid_positions: np.ndarray   # float32 [n, 3]
    fluid_speeds: np.ndarray      # float32 [n]
    particles: int
    board: BoardFrame | None


@dataclass
class Rates:
    """Real-time factor and particle-steps per second over the last few seconds of stepping."""

    window_s: float = 3.0
    marks: deque = field(default_factory=deque)  # (wall, sim_time, particle_steps)

    def add(self, wall: float, sim_time: float, particle_steps: int) -> None:
        self.marks.append((wall, sim_time, particle_steps))
        while len(self.marks) > 2 and wall - self.marks[0][0] > self.window_s:
            self.marks.popleft()

    def reset(self) -> None:
        self.marks.clear()

    def values(self) -> tuple[float, float]:
        if len(self.marks) < 2:
            return float("nan"), float("nan")
        (w0, t0, p0), (w1, t1, p1) = self.marks[0], self.marks[-1]
        if w1 <= w0:
            return float("nan"), float("nan")
        return (t1 - t0) / (w1 - w0), (p1 - p0) / (w1 - w0)


class LiveRun:
    """One scene, stepped continuously in a background thread until stopped.

    ``observers`` (output files, a recorder) receive the run's samples and its end like those of
    a headless run; ``threads`` is how many numba threads step it (None: every core), and
    :meth:`use_threads` changes that count between two compiled calls.
    ``set_parameter`` may be called from any thread; the change is checked at once (a
    ConfigError names what is allowed) and applied between two steps.
    """

    def __init__(self, config: SceneConfig, observers=(), initial_changes=(),
                 threads: int | None = None, start: Checkpoint | None = None,
                 on_release=None, keep_every: float = KEEP_EVERY_S):
        self.config = config
        # the state at the release (t = 0): a start's (a reset, a relaxed start) or the run's
        self.start_state = start
        self.release: Checkpoint | None = start
        self._on_release = on_release  # also hands the release on (a relaxed start's keeper)
        self._kept: list[Checkpoint] = []  # recent states, from the release on, by time
        self._keeping = Checkpointing(keep_every, keep=self._keep)
        self._rewind_to: Checkpoint | None = None
        self.branches: list[dict] = []  # each branch: from which time, with which values
        self._earlier: list[dict[str, np.ndarray]] = []  # the earlier branches' series
        # numba's thread count is per thread: the stepping thread sets its own (None: all)
        self.threads = threads
        self.numba_threads: int | None = None  # as the stepping thread found it
        self._threads_wanted: int | None = None  # a count for the stepping thread to take
        self.observers = list(observers)
        self.sim: Simulation | None = None
        self.status = "starting"
        self.reason = ""
        self.result: RunResult | None = None
        self.error: str = ""
        self._lock = threading.Lock()
        self._pending: list[tuple[str, float, str]] = []
        self._paused = threading.Event()
        self._stop = threading.Event()
        self._frame_wanted = threading.Event()
        self._frame: Frame | None = None
        self._serial = 0
        self._history: dict[str, list[float]] = {}
        self._rates = Rates()
        self._last_mark = 0
        for key, value, source in initial_changes:
            check_live_value(config, key, value)
            self._pending.append((key, float(value), source))
        self._thread = threading.Thread(target=self._main, name="surfview-stepper", daemon=True)

    # -- control, from any thread ------------------------------------------------------------

    def start(self) -> "LiveRun":
        self._thread.start()
        return self

    def pause(self) -> None:
        self._paused.set()

    def resume(self) -> None:
        self._rates.reset()
        self._paused.clear()

    @property
    def paused(self) -> bool:
        return self._paused.is_set()

    def stop(self, timeout: float = 30.0) -> None:
        """End the run (status ``stopped``) and wait for its outputs to be closed."""
        self._stop.set()
        self._paused.clear()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def set_parameter(self, key: str, value, source: str = "slider") -> float:
        """Check a change at once (ConfigError naming what is allowed) and queue it for the
        stepping thread, which applies it between two steps; returns the value."""
        value = check_live_value(self.config, key, value)
        with self._lock:
            self._pending.append((key, value, source))
        return value

    def parameter(self, key: str) -> float:
        """The value of ``key`` as the user last set it: a change still queued, else the run's
        value in force (:attr:`Simulation.live`), else the scene's."""
        with self._lock:
            queued = self._queued(key)
        if queued is not None:
            return queued
        sim = self.sim
        if sim is not None:
            return sim.parameter(key)
        section, name = key.split(".")
        return float(getattr(getattr(self.config, section), name))

    def changed_values(self) -> dict[str, float]:
        """Every live value this run changed (applied or queued), as it stands now: what a
        reset carries over to the next run."""
        sim = self.sim
        changed = {key: value for _, _, key, value, _ in (sim.parameter_log if sim else [])}
        with self._lock:
            changed.update((key, value) for key, value, _ in self._pending)
        return changed

    def timeline(self) -> list[float]:
        """The simulated times of the states kept to go back to (the release first)."""
        with self._lock:
            return [cp.time for cp in self._kept]

    def branch(self, at: float) -> float:
        """Go back to the kept state nearest ``at`` and go on from there with the live values
        as they are now (queued ones included): the run branches, between two steps. Returns
        the time gone back to; ValueError when nothing is kept yet (before the release)."""
        with self._lock:
            if not self._kept:
                raise ValueError("nothing to go back to before the release (t = 0)")
            chosen = min(self._kept, key=lambda cp: abs(cp.time - at))
            self._rewind_to = chosen
        self._paused.clear()  # (a paused run branches too)
        return chosen.time

    def earlier_branches(self) -> list[dict[str, np.ndarray]]:
        """The series of the last :data:`EARLIER_SHOWN` branches the run left, newest last."""
        with self._lock:
            return list(self._earlier)

    def use_threads(self, threads: int) -> None:
        """Step with ``threads`` numba threads from the next compiled call on (at most the
        pool's size). The pairs and sums stay the same; only how the slots are cut into chunks
        for the threads, and so the round-off of the sums, may change."""
        self._threads_wanted = int(threads)

    def request_frame(self) -> None:
        self._frame_wanted.set()

    def latest_frame(self) -> Frame | None:
        return self._frame

    def history(self) -> dict[str, np.ndarray]:
        with self._lock:
            return {k: np.asarray(v) for k, v in self._history.items()}

    def rates(self) -> tuple[float, float]:
        return self._rates.values()

    @property
    def sim_time(self) -> float:
        return self.sim.time if self.sim is not None else float("nan")

    @property
    def steps(self) -> int:
        return self.sim.steps if self.sim is not None else 0

    # -- the stepping thread -----------------------------------------------------------------

    def _main(self) -> None:
        try:
            self.numba_threads = use_numba_threads(self.threads)
            self.status = "compiling"
            sim = Simulation(self.config)
            if self.start_state is not None:  # (before the viewer sees it: it starts at t = 0)
                checkpoint.restore(sim, self.start_state)
                self._keep(self.start_state, "release")
            self.sim = sim
            self.status = "relaxing" if self.sim.time < 0 else "running"
            self._make_frame(self.sim)
            self.result = run(self.sim, math.inf, [self, *self.observers], control=self,
                              checkpoints=self._keeping, start=self.start_state,
                              on_release=self._released)
            self.status, self.reason = self.result.status, self.result.reason
        except ConfigError as err:
            self.status, self.error = "bad_input", str(err)
        except Exception as err:  # a viewer must show what went wrong, not die with the thread
            log.exception("live run failed")
            self.status, self.error = "error", f"{type(err).__name__}: {err}"

    def steps_until_due(self, sim: Simulation) -> int:
        # a change or a frame waits for at most one compiled call of the loop's largest size
        return loop.MAX_STEPS_PER_CALL

    def _released(self, state: Checkpoint, changed: bool) -> None:
        self.release = state
        self._keep(state, "release")
        if self._on_release is not None:
            self._on_release(state, changed)

    def _keep(self, state: Checkpoint, why: str) -> None:
        """Keep a state to go back to (from the release on), within :data:`KEEP_MB`: past it
        every second one of the older half goes, so that recent times stay finely kept."""
        if state.time < 0 or why in ("end", "stopped", "interrupted"):
            return
        with self._lock:
            if self._kept and state.time <= self._kept[-1].time:
                return
            self._kept.append(state)
            size = sum(a.nbytes for a in state.arrays.values())
            if len(self._kept) > 2 and len(self._kept) * size > KEEP_MB * 1e6:
                half = len(self._kept) // 2
                self._kept = [*self._kept[:half:2], *self._kept[half:]]

    def between_steps(self, sim: Simulation) -> bool:
        if self._rewind_to is not None and not self._stop.is_set():
            with self._lock:
                target, self._rewind_to = self._rewind_to, None
                # the values the sliders hold now, which the branch goes on with
                self._branch_values = {**sim.live.as_dict(),
                                       **{key: value for key, value, _ in self._pending}}
                self._pending = []  # (in those values)
            raise Rewind(target)
        self._serve(sim)
        # Paused, the run still applies changes and draws the frames asked for, in this loop:
        # the publisher asks for frames all along, and a paused run must last any time.
        while self._paused.is_set() and not self._stop.is_set():
            if self._pending or self._frame_wanted.is_set():
                self._serve(sim)
                continue
            time.sleep(0.02)
            self._rates.reset()
        return not self._stop.is_set()

    def _serve(self, sim: Simulation) -> None:
        """Apply the pending changes and draw a frame if one is wanted, between two steps."""
        if self._pending:
            with self._lock:
                changes, self._pending = self._pending, []
            for key, value, source in changes:
                sim.apply_checked(key, value, source)  # (checked when it was queued)
        wanted, self._threads_wanted = self._threads_wanted, None
        if wanted is not None:
            taken = use_numba_threads(wanted)  # (clamped to the pool)
            if taken != self.numba_threads:
                self.numba_threads = taken
                self._rates.reset()  # a rate of the old count is not one of the new
        if sim.steps - self._last_mark >= 20:
            self._last_mark = sim.steps
            self._rates.add(time.perf_counter(), sim.time, sim.particle_steps)
        if self._frame_wanted.is_set():
            self._frame_wanted.clear()
            self._make_frame(sim)
        if self.status in ("relaxing", "running"):
            self.status = "relaxing" if sim.time < 0 else "running"

    def _make_frame(self, sim: Simulation) -> None:
        s = sim.state
        fluid = s.kind == FLUID
        board = None
        if sim.board is not None:
            b = sim.board
            body = b.body
            nose, tail = body.world(np.array([b.nose_local, b.tail_local]))
            board = BoardFrame(body.position.copy(), body.orientation.copy(), b.extent.copy(),
                               nose, tail, float(b.weight_ratio),
                               sim.parameter("surfer.weight") if sim.config.surfer else 0.0)
        self._serial += 1
        self._frame = Frame(self._serial, sim.time, sim.steps,
                            s.pos[fluid].astype(np.float32),
                            np.linalg.norm(s.vel[fluid], axis=1).astype(np.float32),
                            int(s.n), board)

    def wall_points(self) -> np.ndarray:
        """Positions of the fixed boundary particles (walls, ramp), drawn once."""
        s = self.sim.state
        return s.pos[s.kind == WALL].astype(np.float32)

    def _queued(self, key: str) -> float | None:
        """The last change of ``key`` still queued, or None; under the lock."""
        queued = [value for k, value, _ in self._pending if k == key]
        return queued[-1] if queued else None

    # -- observer ----------------------------------------------------------------------------

    def on_start(self, sim: Simulation) -> None:
        pass

    def on_rewind(self, sim: Simulation, saved: Checkpoint) -> None:
        """Back at ``saved``: the values the sliders held go on (logged as the branch's), the
        series so far become an earlier branch's, cut back to ``saved``'s time for this one,
        and the states kept after it go (they were the earlier branch's)."""
        for key, value in self._branch_values.items():
            if value != sim.parameter(key):
                sim.apply_checked(key, value, "branch")
        with self._lock:
            self._earlier = [*self._earlier, {k: np.asarray(v) for k, v in
                                              self._history.items()}][-EARLIER_SHOWN:]
            t = self._history.get("t", [])
            keep = sum(1 for v in t if v <= saved.time)
            self._history = {k: v[:keep] for k, v in self._history.items()}
            self._kept = [cp for cp in self._kept if cp.time <= saved.time]
            self.branches.append({"branch": len(self.branches) + 1, "from_time": saved.time,
                                  "from_step": saved.steps, "values": sim.live.as_dict()})
        self._rates.reset()
        self._make_frame(sim)

    def on_sample(self, sim: Simulation, row: dict[str, float]) -> None:
        if row["t"] < 0:
            return
        with self._lock:
            self._history.setdefault("t", []).append(row["t"])
            for key in (*PLOTTED, *sim.observables.pressure_names,
                        *sim.observables.height_names):
                if key in row:
                    self._history.setdefault(key, []).append(row[key])
            if sim.board is not None and sim.board.controller is not None:
                self._history.setdefault("z_target", []).append(sim.board.controller.z_target)

    def on_end(self, sim: Simulation, result: RunResult) -> None:
        self.status, self.reason = result.status, result.reason
        self._make_frame(sim)


def default_output(config: SceneConfig, root: Path = Path("runs")) -> Path:
    """``runs/<scene>-<UTC time>-<ms>``: one folder per live run, resets included."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    return root / f"{config.scene.name}-{stamp}-{int(time.time() * 1000) % 1000:03d}"


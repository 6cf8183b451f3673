"""The lockstep of a batch's runs: each run steps in a thread of its own and meets the others
at every phase that the device does for all of them at once.

:meth:`Lockstep.meet` does a device phase itself, by the last run to arrive, while the others
wait; :meth:`Lockstep.gather` is a barrier only: its last arrival gets every run's request and
does the work, whatever it is (several whole steps, :mod:`surfview.simulation.batch_steps`), and
ends the meeting with :meth:`~Lockstep.scatter`. A batch calls no code above the physics.
"""

from __future__ import annotations

import threading


class BatchError(RuntimeError):
    """A batch of runs cannot go on: its runs differ where they must not, or fell out of step,
    or a batched launch failed (every run of the batch ends with it)."""


class Lockstep:
    """The meetings of a batch's runs (:class:`surfview.physics.cuda.CudaBatch` is one): the
    active runs (``_active``), the pending phase and its requests, the results of the last
    meeting, the first failure; ``device_lock`` is held while a phase uses the device.
    ``_phase_work(phase)`` names what :meth:`meet` does for a phase."""

    def __init__(self):
        self.phases: dict[str, int] = {}  # how many times each phase was done (for all runs)
        self.device_lock = threading.RLock()
        self._meeting = threading.Condition()
        self._active: set[int] = set()
        self._requests: dict[int, object] = {}
        self._phase: str | None = None
        self._generation = 0
        self._results: dict[int, object] = {}
        self._gathering = False  # the pending phase is a gather's: its leader does the work
        self._leading = False  # a gather's leader has its requests and works
        self._error: BaseException | None = None

    def _phase_work(self, phase: str):  # pragma: no cover - every batch names its phases
        raise NotImplementedError

    def meet(self, run: int, phase: str, request):
        """Wait for every active run to ask for ``phase``, do it for all of them at once (the
        last to arrive does the launches), and return this run's share of the result."""
        with self._meeting:
            self._check()
            generation = self._generation
            if self._phase is None:
                self._phase = phase
            elif phase != self._phase:
                self._fail(BatchError(
                    f"the runs of a batch fell out of step: run {run} asks for '{phase}' while "
                    f"others wait in '{self._phase}' (batch only runs of the same scene and "
                    f"time.stepping)"))
            if self._gathering:
                self._fail(BatchError(f"run {run} asks for '{phase}' while the others gather"))
            self._requests[run] = request
            if self._active <= set(self._requests):
                self._execute()
            else:
                while self._generation == generation and self._error is None:
                    self._meeting.wait()
                self._check()
            return self._results.get(run)

    def gather(self, run: int, phase: str, request) -> tuple[bool, object]:
        """A barrier whose work the caller does: wait for every active run to ask for
        ``phase``. The last to arrive (or, after a run left the batch, the first waiting run
        to wake) gets every run's request, ``(True, {run: request})``, does the phase and ends
        the meeting with :meth:`scatter` (or :meth:`abandon` if it fails); the others get
        ``(False, their share of the results)``. The batch knows nothing of the work: it is the
        barrier and the device, and calls no code of the layers above it."""
        with self._meeting:
            self._check()
            generation = self._generation
            if self._phase is None:
                self._phase, self._gathering = phase, True
            elif phase != self._phase or not self._gathering:
                self._fail(BatchError(
                    f"the runs of a batch fell out of step: run {run} asks for '{phase}' while "
                    f"others wait in '{self._phase}' (batch only runs of the same scene and "
                    f"time.stepping)"))
            self._requests[run] = request
            while self._generation == generation:
                if not self._leading and self._active <= set(self._requests):
                    self._leading = True
                    return True, dict(self._requests)
                self._meeting.wait()
                self._check()
            return False, self._results.get(run)

    def scatter(self, results: dict) -> None:
        """End the meeting a :meth:`gather`'s leader did the work of: ``results[run]`` is
        what each waiting run's gather returns."""
        with self._meeting:
            self._results = results
            self.phases[self._phase] = self.phases.get(self._phase, 0) + 1
            self._end_meeting()

    def abandon(self, err: BaseException) -> None:
        """A gather's leader failed: every waiting run raises a BatchError naming ``err``."""
        with self._meeting:
            self._error = self._error or err
            self._end_meeting()

    def _end_meeting(self) -> None:
        self._phase, self._requests = None, {}
        self._gathering = self._leading = False
        self._generation += 1
        self._meeting.notify_all()

    def _execute(self) -> None:
        """Do the pending phase for every run waiting (with the meeting's lock held)."""
        phase, requests = self._phase, self._requests
        try:
            with self.device_lock:
                self._results = self._phase_work(phase)(requests)
                self.phases[phase] = self.phases.get(phase, 0) + 1
        except BaseException as err:
            self._fail(err)
        finally:
            self._phase, self._requests = None, {}
            self._generation += 1
            self._meeting.notify_all()

    def _phase_work(self, phase: str):
        """What a meeting for ``phase`` does, for every run's request at once."""
        work = {"forces": self._forces, "advance": self._advance, "boundary": self._boundary}
        if phase not in work:
            raise BatchError(f"no phase '{phase}' in a batch (one of {', '.join(work)})")
        return work[phase]

    def _fail(self, err: BaseException) -> None:
        self._error = err
        self._meeting.notify_all()
        raise err

    def _check(self) -> None:
        if self._error is not None:
            raise BatchError(f"the batch stopped: {type(self._error).__name__}: "
                             f"{self._error}") from self._error


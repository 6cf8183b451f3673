"""SIGTERM handled as Ctrl-C.

``timeout``, systemd, Slurm's ``scancel``, Docker and Dask stop a program with SIGTERM, whose
default action ends the process at once: a run would keep the ``running`` summary of its last
periodic write, no figures and an open recording. Every long-running command therefore turns
SIGTERM into :class:`Terminated`, a ``KeyboardInterrupt``, so that the one path Ctrl-C takes
(the run ends ``interrupted``, its outputs closed, exit 130) serves both.

Inside a run loop (:func:`deferred`) neither raises where it lands: the interrupt is kept and
raised at the next step boundary, where the run's state is whole, so that the run can save a
checkpoint of it before it ends (docs/checkpoints.md).
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager


class Terminated(KeyboardInterrupt):
    """A SIGTERM received: ends what it reaches as Ctrl-C does."""


def interrupt_reason(err: BaseException) -> str:
    """What summary.json says of a run ended by ``err`` (a KeyboardInterrupt)."""
    return "interrupted (SIGTERM)" if isinstance(err, Terminated) else "interrupted (Ctrl-C)"


def sigterm_as_interrupt() -> None:
    """From now on the first SIGTERM raises :class:`Terminated` in the main thread, between two
    of its Python instructions (a compiled call of many steps ends first; in a run loop, at the
    next step boundary: :func:`deliver`); later ones are
    ignored, so that a second SIGTERM cannot cut short the closing of the outputs (SIGKILL
    still ends the process). Call it from the main thread."""

    def terminated(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        deliver(Terminated("SIGTERM"))

    signal.signal(signal.SIGTERM, terminated)


_WORKER = {"busy": False, "pending": None}  # a sweep's worker: in a run?, an interrupt kept


def interrupt_once() -> None:
    """For a worker process of a sweep: the first SIGINT or SIGTERM raises (KeyboardInterrupt,
    or :class:`Terminated`) in the run it is doing (:func:`worker_run`), and every later one of
    either is ignored. Ctrl-C at a terminal reaches the workers directly and the sweep passes a
    SIGTERM on as well; the second must not cut short the closing of the first's run. A worker
    waiting for its next run keeps the interrupt (the sweep is ending and gives it none, and it
    leaves when the pool shuts down) instead of dying with a traceback; a run it were given
    after all would end at once."""

    def interrupted(signum, frame):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        err = Terminated("SIGTERM") if signum == signal.SIGTERM else KeyboardInterrupt()
        if _WORKER["busy"]:
            deliver(err)
            return
        _WORKER["pending"] = err

    signal.signal(signal.SIGINT, interrupted)
    signal.signal(signal.SIGTERM, interrupted)


@contextmanager
def worker_run():
    """A sweep worker's run: an interrupt that arrives in it raises there (see
    :func:`interrupt_once`), one that came before raises at once."""
    if _WORKER["pending"] is not None:
        raise _WORKER["pending"]
    _WORKER["busy"] = True
    try:
        yield
    finally:
        _WORKER["busy"] = False


# -- interrupts taken between two steps ---------------------------------------------------------

_DEFERRED = {"depth": 0, "pending": None}  # the main thread in a run loop; an interrupt kept


def deliver(err: KeyboardInterrupt) -> None:
    """Raise ``err`` now, or, while the main thread runs a run loop (:func:`deferred`), keep
    it for the loop to raise between two steps (:func:`raise_pending`), where the run's state
    is whole and may be saved. A second interrupt while one is kept raises at once."""
    if _DEFERRED["depth"] and _DEFERRED["pending"] is None:
        _DEFERRED["pending"] = err
        return
    raise err


def _sigint(signum, frame):
    deliver(KeyboardInterrupt())


@contextmanager
def deferred():
    """While in it (in the main thread; elsewhere it does nothing), Ctrl-C and a SIGTERM
    turned into an interrupt are kept until the next :func:`raise_pending`; one still kept
    when it ends is raised then, marked as between steps (:func:`between_steps`)."""
    main = threading.current_thread() is threading.main_thread()
    if not main:
        yield
        return
    own_sigint = signal.getsignal(signal.SIGINT) is signal.default_int_handler
    if own_sigint:
        signal.signal(signal.SIGINT, _sigint)
    _DEFERRED["depth"] += 1
    try:
        yield
    finally:
        _DEFERRED["depth"] -= 1
        if own_sigint:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    if _DEFERRED["depth"] == 0:
        with at_step_boundary():
            raise_pending()


def raise_pending() -> None:
    """Raise the interrupt :func:`deferred` kept, if any."""
    err, _DEFERRED["pending"] = _DEFERRED["pending"], None
    if err is not None:
        raise err


@contextmanager
def at_step_boundary():
    """An interrupt raised in it is marked as raised between two steps (:func:`between_steps`):
    the run's state is whole there."""
    try:
        yield
    except KeyboardInterrupt as err:
        err.between_steps = True
        raise


def between_steps(err: BaseException) -> bool:
    """Whether ``err`` was raised between two steps (:func:`at_step_boundary`)."""
    return bool(getattr(err, "between_steps", False))

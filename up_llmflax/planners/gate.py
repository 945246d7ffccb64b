"""A planner call that runs only while it is given time, and loses nothing while it waits.

On one core the loop cannot plan the full task beside its pruned sets without halving what each
call gets (its caps are wall-clock), and a full-task call that is cut short to give pruned sets
their turn used to lose everything it had done: the grounding and the search so far.
:class:`PausableCall` runs one planner call in a thread of its own whose processes are *stopped*
(SIGSTOP) whenever its :class:`Gate` is closed and go on (SIGCONT) when it opens again; a stopped
process uses no CPU, so the call's progress is kept and the pruned calls have the core to
themselves.  :meth:`PausableCall.run_for` gives it time; :meth:`PausableCall.finish` ends it and
waits until its processes are gone.

A call is gated through :func:`gated`: the planner code that starts processes
(:func:`.child.run_forked` and Fast Downward's ``_run``) registers each process group with the
gate of the thread it runs in (:func:`.scope.started` / :func:`.scope.ending`), and a group that
starts while the gate is closed is stopped at once.  The Python of the calling thread itself (between a planner's
phases) is not stopped; it only starts the next process, which the gate then stops.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
import time
from collections.abc import Callable

from ..results import Status
from ..task.model import Task
from .base import PlanOutcome, SubtaskPlanner
from .scope import ThreadScoped

log = logging.getLogger(__name__)


class Gate:
    """Open: the registered process groups run; closed: they are stopped (SIGSTOP)."""

    def __init__(self, is_open: bool = True):
        self._lock = threading.Lock()
        self._open = is_open
        self._groups: set[int] = set()
        self._closed_total = 0.0  # seconds spent closed before the current closing
        self._closed_at = None if is_open else time.monotonic()

    @property
    def is_open(self) -> bool:
        return self._open

    @property
    def groups(self) -> frozenset[int]:
        """The process groups registered now."""
        with self._lock:
            return frozenset(self._groups)

    def add(self, pgid: int) -> None:
        with self._lock:
            self._groups.add(pgid)
            if not self._open:
                _signal(pgid, signal.SIGSTOP)

    def discard(self, pgid: int) -> None:
        with self._lock:
            self._groups.discard(pgid)

    def open(self) -> None:
        with self._lock:
            self._open = True
            if self._closed_at is not None:
                self._closed_total += time.monotonic() - self._closed_at
                self._closed_at = None
            for pgid in self._groups:
                _signal(pgid, signal.SIGCONT)

    def close(self) -> None:
        with self._lock:
            self._open = False
            if self._closed_at is None:
                self._closed_at = time.monotonic()
            for pgid in self._groups:
                _signal(pgid, signal.SIGSTOP)

    def closed_seconds(self) -> float:
        """Seconds the gate has been closed so far (the time its calls' processes were stopped)."""
        with self._lock:
            now = time.monotonic() - self._closed_at if self._closed_at is not None else 0.0
            return self._closed_total + now


def _signal(pgid: int, sig: int) -> None:
    try:
        os.killpg(pgid, sig)
    except (ProcessLookupError, PermissionError):  # the group has just ended
        pass


_SCOPE: ThreadScoped[Gate] = ThreadScoped()


def gated(gate: Gate) -> contextlib.AbstractContextManager[Gate]:
    """Planner calls made in this thread inside the block register their processes with ``gate``."""
    return _SCOPE.bound(gate)


def current() -> Gate | None:
    """The gate of this thread's planner calls, if any (never one inherited by a forked child)."""
    return _SCOPE.current()


def paused_seconds() -> float:
    """Seconds this thread's planner call has been paused so far (0 when it is not gated): a
    planner subtracts what passed during a phase from the phase's wall-clock seconds."""
    gate = current()
    return 0.0 if gate is None else gate.closed_seconds()


class PausableCall:
    """``planner.solve(task, time_limit)`` in a thread of its own that runs only inside
    :meth:`run_for` (or, once :meth:`start` is called, until it ends: ``parallel=2``'s run beside
    the loop); the planner must be :attr:`~.base.SubtaskPlanner.stoppable` (its ``stop`` event is
    how :meth:`finish` ends it).  ``time_limit`` is wall-clock from the start, pauses included:
    the call's hard limit, not the time it is given.  ``on_end``, if given, is called in the
    call's thread with its outcome before :attr:`done` is set."""

    def __init__(self, planner: SubtaskPlanner, task: Task, time_limit: float,
                 clock: Callable[[], float] = time.monotonic,
                 on_end: Callable[[PlanOutcome], None] | None = None, options: dict | None = None):
        if not planner.stoppable:
            raise ValueError(f"{planner.name} cannot be paused: its calls take no stop event")
        self.planner = planner
        self.task = task
        self.time_limit = time_limit
        self.clock = clock
        self.on_end = on_end
        #: keyword arguments of the planner's ``solve`` besides ``stop`` (such as Fast Downward's ``searches``)
        self.options = dict(options or {})
        self.gate = Gate(is_open=False)
        self._stop = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self.outcome: PlanOutcome | None = None
        #: seconds the call has had to run (the sum of its slices)
        self.given = 0.0
        #: slices it has had
        self.slices = 0

    @property
    def started(self) -> bool:
        return self._thread is not None

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def _run(self) -> None:
        t0 = self.clock()
        with gated(self.gate):
            try:
                out = self.planner.solve(self.task, self.time_limit, stop=self._stop, **self.options)
            except Exception as exc:  # the caller gets an ERROR outcome, not a dead thread
                log.warning("%s on the full task %s failed: %s", self.planner.name, self.task.name, exc)
                out = PlanOutcome(Status.ERROR, None, self.clock() - t0, None, str(exc))
        if self.on_end is not None:
            self.on_end(out)
        self.outcome = out
        self._done.set()

    def start(self) -> "PausableCall":
        """Let the call run (started if it was not) until it ends, :meth:`run_for` pauses it or
        :meth:`finish` ends it."""
        self.gate.open()
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="llmflax-planner-call", daemon=True)
            self._thread.start()
        return self

    def wait(self, seconds: float) -> bool:
        """Wait at most ``seconds`` for the call's end; True when it has ended."""
        return self._done.wait(max(0.0, seconds))

    def run_for(self, seconds: float) -> PlanOutcome:
        """Let the call run for at most ``seconds`` (less when it ends first), then pause it.  The
        call's own outcome once it has ended; else a TIMEOUT outcome of this slice that says it is
        paused (no costs: they are known when the call ends)."""
        if self.done:
            return self.outcome
        t0 = self.clock()
        self.start()
        try:
            self.wait(seconds)
        finally:
            self.gate.close()
        spent = self.clock() - t0
        self.given += spent
        self.slices += 1
        if self.done:
            return self.outcome
        return PlanOutcome(Status.TIMEOUT, None, spent, None,
                           f"paused after {self.given:.1f}s in {self.slices} turn(s); its progress is kept")

    def finish(self) -> None:
        """End the call if it is still going and wait until its processes are gone."""
        if self._thread is None:
            return
        self._stop.set()  # the call's wait sees it within a tick and kills its group, stopped or not
        self._thread.join()


__all__ = ["Gate", "PausableCall", "current", "gated", "paused_seconds"]

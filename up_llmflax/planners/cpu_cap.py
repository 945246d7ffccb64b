"""A cap on the CPU seconds of a planner call's own processes.

The loop's pruned calls are capped at a few times their predicted seconds.  A wall-clock cap
makes that decision depend on everything else the machine runs: a set whose translator needs
1.3 s of CPU is "timed out" at a 1.5 s cap whenever a neighbour takes a fifth of its core, and
the loop then grows past a set that held a plan.  :func:`capped` makes the cap count the CPU
seconds (user and system) of the processes the call starts instead: the same work gets the same
verdict on a quiet machine and on a busy one.  The wall-clock deadline the call is given stays
its outer bound.

The planner code that starts processes (:func:`.child.run_forked` and Fast Downward's ``_run``)
registers each process group with the cap of the thread it runs in (:func:`.scope.started` /
:func:`.scope.ending`, as with the gate of :mod:`.gate`) and waits with :func:`watch`, which
says stop once the groups' CPU seconds reach the cap.  A group's seconds are its leader's, its
children's that the leader reaped, and those of its live descendants (read from ``/proc``).
Where there is no ``/proc`` (:func:`available` is false) a cap is never reached; the loop then
caps its calls on the clock as before.
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Callable, Iterator

from .scope import ThreadScoped

_TICKS = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def available() -> bool:
    """True where a process's CPU seconds can be read (Linux ``/proc``)."""
    return os.path.isfile("/proc/self/stat")


def _stat_seconds(pid: int) -> float | None:
    """utime + stime + cutime + cstime of ``pid`` (a zombie's too), or None when it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            text = f.read().decode(errors="replace")
    except OSError:
        return None
    fields = text[text.rfind(")") + 2:].split()  # after "pid (comm) ": fields 3 onwards
    try:
        return sum(int(fields[i]) for i in (11, 12, 13, 14)) / _TICKS
    except (IndexError, ValueError):
        return None


def _children(pid: int) -> list[int]:
    out: list[int] = []
    try:
        threads = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in threads:
        try:
            with open(f"/proc/{pid}/task/{tid}/children") as f:
                out.extend(int(c) for c in f.read().split())
        except (OSError, ValueError):
            continue
    return out


def process_tree_seconds(pid: int) -> float | None:
    """CPU seconds of ``pid`` and its live descendants so far (children they reaped included);
    None when ``pid`` is gone."""
    own = _stat_seconds(pid)
    if own is None:
        return None
    total, todo, seen = own, _children(pid), {pid}
    while todo:
        child = todo.pop()
        if child in seen:
            continue
        seen.add(child)
        seconds = _stat_seconds(child)
        if seconds is not None:
            total += seconds
            todo.extend(_children(child))
    return total


class CpuCap:
    """At most ``seconds`` CPU seconds for the process groups of one call, counted across them."""

    def __init__(self, seconds: float):
        self.seconds = seconds
        self._lock = threading.Lock()
        self._ended = 0.0                   # seconds of the groups that have left
        self._live: dict[int, float] = {}   # leader -> its seconds at the last reading
        #: True once the cap was reached (the call then counts as timed out)
        self.reached = False

    def add(self, pid: int) -> None:
        with self._lock:
            self._live[pid] = 0.0

    def discard(self, pid: int) -> None:
        """The group of ``pid`` is done (its leader not yet reaped): its last seconds are kept."""
        seconds = process_tree_seconds(pid)
        with self._lock:
            last = self._live.pop(pid, 0.0)
            self._ended += max(last, seconds or 0.0)

    def used(self) -> float:
        """CPU seconds the call's processes have used so far."""
        with self._lock:
            pids = list(self._live)
        for pid in pids:
            seconds = process_tree_seconds(pid)
            if seconds is not None:
                with self._lock:
                    if pid in self._live:
                        self._live[pid] = max(self._live[pid], seconds)
        with self._lock:
            return self._ended + sum(self._live.values())

    def exceeded(self) -> bool:
        if not self.reached and self.used() >= self.seconds:
            self.reached = True
        return self.reached


_SCOPE: ThreadScoped[CpuCap] = ThreadScoped()


@contextlib.contextmanager
def capped(seconds: float | None) -> Iterator[CpuCap | None]:
    """Planner calls made in this thread inside the block end (as timed out) once their processes
    have used ``seconds`` CPU seconds; ``None``: no cap (the block runs as it is)."""
    if seconds is None:
        yield None
        return
    with _SCOPE.bound(CpuCap(seconds)) as cap:
        yield cap


def current() -> CpuCap | None:
    """The CPU cap of this thread's planner calls, if any (never one inherited by a forked child)."""
    return _SCOPE.current()


def watch(stop: Callable[[], bool] | None) -> Callable[[], bool] | None:
    """``stop`` for a wait (see :func:`.child.wait_pid`), also true once this thread's CPU cap is
    reached; ``stop`` itself when there is no cap."""
    cap = current()
    if cap is None:
        return stop
    if stop is None:
        return cap.exceeded
    return lambda: stop() or cap.exceeded()


__all__ = ["CpuCap", "available", "capped", "current", "process_tree_seconds", "watch"]

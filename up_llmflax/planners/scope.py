"""What a planner call of one thread is run under, and the hooks that tell it about its processes.

A :class:`ThreadScoped` holds a value (a pause gate, :mod:`.gate`; a CPU cap, :mod:`.cpu_cap`)
that the planner calls of one thread see inside a block and that a forked child never sees (it
copies the thread's memory, not its role).  The planner code that starts process groups
(:func:`.child.run_forked` and Fast Downward's ``_run``) calls :func:`started` when a group
exists and :func:`ending` just before it is killed (its leader not yet reaped); both pass the
group on to the value of every scope of this thread, which has ``add(pgid)`` and
``discard(pgid)``.
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Iterator
from typing import Generic, Protocol, TypeVar


class WatchesGroups(Protocol):
    def add(self, pgid: int) -> None: ...

    def discard(self, pgid: int) -> None: ...


T = TypeVar("T", bound=WatchesGroups)

_SCOPES: list[ThreadScoped] = []


class ThreadScoped(Generic[T]):
    """A value bound for a block in one thread (see the module docstring)."""

    def __init__(self):
        self._local = threading.local()
        _SCOPES.append(self)

    @contextlib.contextmanager
    def bound(self, value: T) -> Iterator[T]:
        previous = getattr(self._local, "entry", None)
        self._local.entry = (value, os.getpid())
        try:
            yield value
        finally:
            self._local.entry = previous

    def current(self) -> T | None:
        """The value bound in this thread, if any (never one inherited by a forked child)."""
        entry = getattr(self._local, "entry", None)
        return entry[0] if entry is not None and entry[1] == os.getpid() else None


def started(pgid: int) -> None:
    """A planner call of this thread started the process group led by ``pgid``."""
    for scope in _SCOPES:
        value = scope.current()
        if value is not None:
            value.add(pgid)


def ending(pgid: int) -> None:
    """The group led by ``pgid`` has ended or is about to be killed (its leader not reaped yet)."""
    for scope in _SCOPES:
        value = scope.current()
        if value is not None:
            value.discard(pgid)


__all__ = ["ThreadScoped", "ending", "started"]

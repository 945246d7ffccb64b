"""Nothing we start outlives us: a watchdog that kills our planner processes when this process dies.

Planner calls run in process groups of their own, which are killed when a call ends, times out or
is interrupted.  That covers every ending Python sees; it does not cover this process being
killed (SIGKILL, SIGTERM without a handler, a UP portfolio terminating its losing engine, an
out-of-memory kill): the groups would live on with PID 1 as their parent, and their temporary
folders would stay.  So the first planner call starts a small watchdog process in a session of its
own, holding the read end of a pipe; every group and folder is registered with it while in use.
When this process dies, however it dies, the pipe closes, and the watchdog kills every group still
registered (SIGKILL), removes every folder still registered, and exits.  A forked child starts a
watchdog of its own.

The benchmark runner registers its worker processes the same way, so a killed runner leaves no
worker, no Fast Downward and no job folder behind.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tempfile
import threading
from collections.abc import Iterator

_WATCHDOG = r"""
import os, shutil, signal, sys
groups, dirs = set(), set()
for line in sys.stdin:
    op, _, arg = line.rstrip("\n").partition(" ")
    if op == "+g": groups.add(int(arg))
    elif op == "-g": groups.discard(int(arg))
    elif op == "+d": dirs.add(arg)
    elif op == "-d": dirs.discard(arg)
for g in groups:
    try:
        os.killpg(g, signal.SIGKILL)
    except OSError:
        pass
for d in dirs:
    shutil.rmtree(d, ignore_errors=True)
"""


class Reaper:
    """The watchdog of this process (see the module docstring); one per process, started lazily."""

    def __init__(self):
        self._lock = threading.Lock()
        self._proc: subprocess.Popen | None = None
        self._pid = os.getpid()

    def _send(self, line: str) -> None:
        with self._lock:
            if self._pid != os.getpid():  # a forked child: its parent's watchdog is not its own
                self._proc, self._pid = None, os.getpid()
            if self._proc is None or self._proc.poll() is not None:
                self._proc = subprocess.Popen([sys.executable, "-I", "-c", _WATCHDOG], stdin=subprocess.PIPE,
                                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                              start_new_session=True, text=True, close_fds=True)
            try:
                self._proc.stdin.write(line + "\n")
                self._proc.stdin.flush()
            except (BrokenPipeError, OSError):
                self._proc = None

    def add_group(self, pgid: int) -> None:
        self._send(f"+g {pgid}")

    def drop_group(self, pgid: int) -> None:
        self._send(f"-g {pgid}")

    def add_dir(self, path: str) -> None:
        self._send(f"+d {path}")

    def drop_dir(self, path: str) -> None:
        self._send(f"-d {path}")

    def _after_fork(self) -> None:
        proc = self._proc
        self._lock = threading.Lock()  # another thread may have held it at the fork
        self._proc, self._pid = None, os.getpid()
        if proc is not None and proc.stdin is not None:
            try:  # the child must not keep its parent's watchdog waiting
                proc.stdin.close()
            except OSError:
                pass


REAPER = Reaper()
os.register_at_fork(after_in_child=REAPER._after_fork)


@contextlib.contextmanager
def watched_dir(prefix: str) -> Iterator[str]:
    """A private temporary folder that the watchdog removes should this process be killed while it
    exists (it is removed as usual when the block ends)."""
    with tempfile.TemporaryDirectory(prefix=prefix) as tmp:
        REAPER.add_dir(tmp)
        try:
            yield tmp
        finally:
            REAPER.drop_dir(tmp)

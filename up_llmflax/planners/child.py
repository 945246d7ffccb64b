"""Work in a forked child process, killed with its whole process group at a deadline.

:func:`run_forked` runs work (Mimir's search, a UP engine) so: the work runs in a
forked child in a process group of its own, registered with the watchdog while it runs; its
standard output and error (also C++ code's) go to a log file; its result comes back as JSON;
at the hard deadline, when ``stop`` is set, when the work is done or when the caller is
interrupted, the whole group is killed (SIGKILL) and the child reaped.  A fork copies only the
calling thread: the work must not need a lock another thread may hold (it runs parsing and
planning code and the engine's own subprocesses, nothing of ours that is shared).
"""

from __future__ import annotations

import faulthandler
import json
import logging
import os
import resource
import select
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import PlannerError
from . import cpu_cap, scope
from .reaper import REAPER

log = logging.getLogger(__name__)

#: how often a waiting call looks at its ``stop`` event
STOP_TICK = 0.05
#: the most of a child's log an outcome keeps (its end)
LOG_CHARS = 200_000
#: a child's exit code when its work raised (the traceback is at the end of its log)
WORK_FAILED = 70


@dataclass(frozen=True)
class ChildRun:
    """How a :func:`run_forked` call ended."""

    result: dict[str, Any] | None  # what the work returned; None when it did not finish
    exit_code: int | None          # the child's exit code (-N: ended by signal N); None when we killed it
    timed_out: bool                # killed at the hard deadline
    stopped: bool                  # killed because ``stop`` was set
    log: str                       # the end of the child's standard output and error
    seconds: float


def _stop_check(stop: threading.Event | Callable[[], bool] | None) -> Callable[[], bool] | None:
    """``stop`` as a function to call: an event's ``is_set``, a function itself, or None."""
    return stop.is_set if isinstance(stop, threading.Event) else stop


def wait_pid(pid: int, deadline: float, stop: threading.Event | Callable[[], bool] | None = None,
             tick: float = STOP_TICK) -> bool:
    """Wait until the child ``pid`` has ended (True), the deadline has passed or ``stop`` says so
    (False); ``stop`` (an event, or a function that may also do work of its own) is looked at
    every ``tick`` seconds.  Woken by the exit itself (a pidfd) where the kernel has them, not by
    polling: a translator and a search that each take 0.1 s would otherwise pay a polling delay
    twice.  The child is not reaped."""
    return bool(wait_pids([pid], deadline, stop, tick))


def has_ended(pid: int) -> bool:
    """True when the child ``pid`` has ended (or was reaped already); it is not reaped here."""
    try:
        return os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None
    except ChildProcessError:  # reaped already
        return True


def wait_pids(pids: list[int], deadline: float, stop: threading.Event | Callable[[], bool] | None = None,
              tick: float = STOP_TICK) -> list[int]:
    """Wait until at least one of the children ``pids`` has ended: those that have (none when the
    deadline passed or ``stop`` said so first); as :func:`wait_pid`, the children are not reaped."""
    should_stop = _stop_check(stop)
    fds: dict[int, int] = {}
    try:
        for pid in pids:
            try:
                fds[os.pidfd_open(pid)] = pid
            except (AttributeError, OSError):
                break
        poller = None
        if len(fds) == len(pids):
            poller = select.poll()
            for fd in fds:
                poller.register(fd, select.POLLIN)
        while True:
            if should_stop is not None and should_stop():
                return []
            left = deadline - time.monotonic()
            if left <= 0:
                return []
            step = min(left, tick) if should_stop is not None or poller is None else left
            if poller is not None:
                ready = poller.poll(max(1, int(step * 1000)))
                if ready:
                    return [fds[fd] for fd, _ in ready]
            else:  # no pidfd: look every few milliseconds
                done = [pid for pid in pids if has_ended(pid)]
                if done:
                    return done
                time.sleep(min(step, 0.005))
    finally:
        for fd in fds:
            os.close(fd)


def _child(work: Callable[[], dict[str, Any]], log_fd: int, result_path: str, cpu_seconds: int) -> None:
    """The forked child: run ``work``, write its result, and end (never returns)."""
    code = WORK_FAILED
    try:
        os.setpgid(0, 0)
        os.dup2(log_fd, 1)
        os.dup2(log_fd, 2)
        os.close(log_fd)
        # Python's own streams too (the caller's may be anything, such as a test runner's capture)
        sys.stdout = open(1, "w", encoding="utf-8", errors="replace", buffering=1, closefd=False)
        sys.stderr = open(2, "w", encoding="utf-8", errors="replace", buffering=1, closefd=False)
        if faulthandler.is_enabled():  # a crash's traceback goes to the log, not to the caller's stderr
            faulthandler.enable(file=sys.stderr)
        resource.setrlimit(resource.RLIMIT_CPU, (cpu_seconds, cpu_seconds + 5))  # a last line of defence
        out = work()
        part = result_path + ".part"
        with open(part, "w", encoding="utf-8") as f:
            json.dump(out, f)
        os.replace(part, result_path)
        code = 0
    except BaseException:  # noqa: BLE001 - whatever happens, the child must not return into the caller's code
        try:
            sys.stdout.flush()
            os.write(2, traceback.format_exc().encode("utf-8", "replace"))
        except BaseException:  # noqa: BLE001
            pass
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except BaseException:  # noqa: BLE001
            pass
        os._exit(code)


_INTERRUPTS = {signal.SIGINT, signal.SIGTERM}


def _block(signals: set) -> set | None:
    """Block ``signals`` in this thread; the previous mask (None where masks are not available)."""
    if not hasattr(signal, "pthread_sigmask"):
        return None
    return signal.pthread_sigmask(signal.SIG_BLOCK, signals)


def _unblock(previous: set | None) -> None:
    """Restore the mask :func:`_block` returned; a signal that came meanwhile is delivered now."""
    if previous is not None:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def run_forked(work: Callable[[], dict[str, Any]], tmp: str, hard_deadline: float,
               stop: threading.Event | Callable[[], bool] | None = None) -> ChildRun:
    """Run ``work()`` in a forked child in a process group of its own (see the module docstring);
    ``tmp`` is the call's private folder (it holds the child's log and result); ``stop`` is an
    event or a function looked at while the child runs (see :func:`wait_pid`)."""
    should_stop = _stop_check(stop)
    start = time.monotonic()
    log_path, result_path = os.path.join(tmp, "child.log"), os.path.join(tmp, "result.json")
    if os.path.exists(result_path):  # an earlier call's
        os.remove(result_path)
    cpu_seconds = int(max(1.0, hard_deadline - start)) + 5
    log_fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    pid = 0
    ended = False
    status = None
    masked = None
    try:
        # SIGINT/SIGTERM wait until the child is known here: a handler that raised between the
        # fork and ``pid = ...`` would leave the child running, unkilled and unreaped
        masked = _block(_INTERRUPTS)
        try:
            pid = os.fork()
        except OSError as exc:
            raise PlannerError(f"cannot start a child process: {exc}") from exc
        if pid == 0:
            _unblock(masked)
            _child(work, log_fd, result_path, cpu_seconds)
        try:
            os.setpgid(pid, pid)  # the child does it too: whichever comes first, the group exists before a kill
        except OSError:  # it did it already, or has already ended
            pass
        REAPER.add_group(pid)  # killed even if this process is
        _unblock(masked)
        masked = None
        os.close(log_fd)
        log_fd = -1
        scope.started(pid)  # paused call: the child waits stopped (.gate); capped: it ends at its CPU seconds
        ended = wait_pid(pid, hard_deadline, cpu_cap.watch(should_stop))
    finally:
        try:
            if log_fd >= 0:
                os.close(log_fd)
            if pid > 0:
                scope.ending(pid)
                kill_group(pid)  # before reaping: whatever the work started in the group goes too
                try:
                    os.kill(pid, signal.SIGKILL)  # the child itself, should its group not exist yet
                except ProcessLookupError:
                    pass
                try:
                    _, status = os.waitpid(pid, 0)
                except ChildProcessError:  # reaped by someone else
                    status = None
                REAPER.drop_group(pid)
        finally:
            # only now, with the child killed and reaped: a signal that came before the child was
            # known (or on a path that raised meanwhile) is delivered here
            _unblock(masked)
    result = None
    if os.path.exists(result_path):
        try:
            result = json.loads(Path(result_path).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            log.debug("unreadable result of child %d: %s", pid, exc)
    text = Path(log_path).read_text(encoding="utf-8", errors="replace") if os.path.exists(log_path) else ""
    exit_code = os.waitstatus_to_exitcode(status) if (ended and status is not None) else None
    stopped = not ended and should_stop is not None and bool(should_stop())
    return ChildRun(result, exit_code, timed_out=not ended and not stopped, stopped=stopped,
                    log=text[-LOG_CHARS:], seconds=time.monotonic() - start)


def child_failure(run: ChildRun, what: str) -> str:
    """One line on why a child gave no result, for the outcome's log."""
    if run.exit_code is not None and run.exit_code < 0:
        try:
            name = signal.Signals(-run.exit_code).name
        except ValueError:
            name = f"signal {-run.exit_code}"
        hint = " (out of memory?)" if run.exit_code == -signal.SIGKILL else \
            " (its CPU-time limit)" if run.exit_code == -signal.SIGXCPU else ""
        return f"{what}: the child process was ended by {name}{hint}"
    if run.exit_code == WORK_FAILED:
        return f"{what}: the child process raised (traceback above)"
    return f"{what}: the child process ended with exit code {run.exit_code} and no result"

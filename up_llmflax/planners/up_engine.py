"""Any installed unified-planning OneshotPlanner as a sub-task planner (``planner="up:<engine>"``).

:class:`UPEnginePlanner` turns the task into a UP problem (UP's PDDL reader on the task's PDDL
text, as :func:`~up_llmflax.task.to_up.read_pddl` does after its own parse) and runs
``OneshotPlanner(name=engine).solve(problem)``, all of it in a **forked child process**, which
is killed (with its whole process group) at the call's limit.  In-process the limit cannot be
honoured, nor cleanup guaranteed, even for an engine that takes a ``timeout``: measured on
``up-fast-downward`` 1.0 with unified-planning 1.3, its ``timeout`` counts only the planner
subprocess, not the ``PDDLWriter`` before it (seconds on a 15x15 MazeNamo task); on expiry it
sends SIGTERM and does not wait for the process; and Fast Downward runs in a session of its own,
which neither a Ctrl-C of ours (``communicate`` gives up and re-raises, the planner runs on) nor
our watchdog (:mod:`.reaper`) reaches.  So the child keeps every process the engine starts in
its own process group (a new session asked for through :class:`subprocess.Popen` is not
granted), the engine gets no timeout of its own, and its temporary files go into the call's
private folder.  A fork, not a fresh interpreter: importing unified-planning takes 4 to 5 s,
which every call would pay.

:func:`run_forked` is that child-process runner, shared with :mod:`.mimir`: the work runs in a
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
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from unified_planning.engines.mixins.oneshot_planner import OneshotPlannerMixin
from unified_planning.environment import get_environment
from unified_planning.io import PDDLReader
from unified_planning.shortcuts import OneshotPlanner

from ..errors import ConfigError, PlannerError
from ..results import Status
from ..task.model import Task
from ..task.to_pddl import domain_pddl, problem_pddl
from .base import MIN_CALL_SECONDS, PlanOutcome, SubtaskPlanner
from .fast_downward import costs as fd_costs
from .reaper import REAPER

log = logging.getLogger(__name__)

#: the prefix of a UP engine's name as a sub-task planner
UP_PREFIX = "up:"
#: how often a waiting call looks at its ``stop`` event
STOP_TICK = 0.05
#: the most of a child's log an outcome keeps (its end)
LOG_CHARS = 200_000
#: a child's exit code when its work raised (the traceback is at the end of its log)
WORK_FAILED = 70

#: unified-planning's result statuses (by name) in our vocabulary
UP_STATUS = {"SOLVED_SATISFICING": Status.SOLVED, "SOLVED_OPTIMALLY": Status.SOLVED,
             "UNSOLVABLE_PROVEN": Status.UNSOLVABLE_PROVEN,
             "UNSOLVABLE_INCOMPLETELY": Status.UNSOLVABLE_INCOMPLETE,
             "TIMEOUT": Status.TIMEOUT, "MEMOUT": Status.MEMOUT}


# ---------------------------------------------------------------------------------- forked children
@dataclass(frozen=True)
class ChildRun:
    """How a :func:`run_forked` call ended."""

    result: dict[str, Any] | None  # what the work returned; None when it did not finish
    exit_code: int | None          # the child's exit code (-N: ended by signal N); None when we killed it
    timed_out: bool                # killed at the hard deadline
    stopped: bool                  # killed because ``stop`` was set
    log: str                       # the end of the child's standard output and error
    seconds: float


def _wait_for(pid: int, deadline: float, stop: threading.Event | None) -> bool:
    """Wait until the child ``pid`` has ended (True), the deadline has passed or ``stop`` is set
    (False).  Woken by the exit itself (a pidfd) where the kernel has them."""
    try:
        fd = os.pidfd_open(pid)
    except (AttributeError, OSError):
        fd = None
    try:
        poller = None
        if fd is not None:
            poller = select.poll()
            poller.register(fd, select.POLLIN)
        while True:
            if stop is not None and stop.is_set():
                return False
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            step = min(left, STOP_TICK) if stop is not None or poller is None else left
            if poller is not None:
                if poller.poll(max(1, int(step * 1000))):
                    return True
            else:  # no pidfd: look every few milliseconds
                if os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None:
                    return True
                time.sleep(min(step, 0.005))
    finally:
        if fd is not None:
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


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def run_forked(work: Callable[[], dict[str, Any]], tmp: str, hard_deadline: float,
               stop: threading.Event | None = None) -> ChildRun:
    """Run ``work()`` in a forked child in a process group of its own (see the module docstring);
    ``tmp`` is the call's private folder (it holds the child's log and result)."""
    start = time.monotonic()
    log_path, result_path = os.path.join(tmp, "child.log"), os.path.join(tmp, "result.json")
    if os.path.exists(result_path):  # an earlier call's
        os.remove(result_path)
    cpu_seconds = int(max(1.0, hard_deadline - start)) + 5
    log_fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    pid = 0
    ended = False
    status = None
    try:
        try:
            pid = os.fork()
        except OSError as exc:
            raise PlannerError(f"cannot start a child process: {exc}") from exc
        if pid == 0:
            _child(work, log_fd, result_path, cpu_seconds)
        os.close(log_fd)
        log_fd = -1
        try:
            os.setpgid(pid, pid)  # the child does it too: whichever comes first, the group exists before a kill
        except OSError:  # it did it already, or has already ended
            pass
        REAPER.add_group(pid)  # killed even if this process is
        ended = _wait_for(pid, hard_deadline, stop)
    finally:
        if log_fd >= 0:
            os.close(log_fd)
        if pid > 0:
            _kill_group(pid)  # before reaping: whatever the work started in the group goes too
            try:
                _, status = os.waitpid(pid, 0)
            except ChildProcessError:  # reaped by someone else
                status = None
            REAPER.drop_group(pid)
    result = None
    if os.path.exists(result_path):
        try:
            result = json.loads(Path(result_path).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            log.debug("unreadable result of child %d: %s", pid, exc)
    text = Path(log_path).read_text(encoding="utf-8", errors="replace") if os.path.exists(log_path) else ""
    exit_code = os.waitstatus_to_exitcode(status) if (ended and status is not None) else None
    stopped = not ended and stop is not None and stop.is_set()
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


# ---------------------------------------------------------------------------------- UP engines
def installed_oneshot_planners() -> list[str]:
    """Names of the unified-planning engines installed here that can act as a OneshotPlanner
    (meta engines such as ``oversubscription[...]`` left out)."""
    factory = get_environment().factory
    out = []
    for name in factory.engines:
        if "[" in name:
            continue
        try:
            cls = factory.engine(name)
        except Exception as exc:  # noqa: BLE001 - a broken plug-in is simply not offered
            log.debug("UP engine %s cannot be loaded: %s", name, exc)
            continue
        if isinstance(cls, type) and issubclass(cls, OneshotPlannerMixin):
            out.append(name)
    return sorted(out)


def _keep_children_in_our_group() -> None:
    """In the child: every process started through :class:`subprocess.Popen` stays in the child's
    process group, so that killing the group kills it (UP's PDDL planners ask for a new session)."""
    import subprocess

    base = subprocess.Popen

    class SameGroupPopen(base):  # type: ignore[misc, valid-type]
        def __init__(self, *args, **kwargs):
            kwargs["start_new_session"] = False
            kwargs.pop("process_group", None)
            super().__init__(*args, **kwargs)

    subprocess.Popen = SameGroupPopen  # type: ignore[misc]


def _solve_with_up(engine: str, params: Mapping[str, Any], domain: str, problem: str, tmp: str) -> dict[str, Any]:
    """In the child: the UP problem of the PDDL text, solved by ``engine``; JSON values only."""
    _keep_children_in_our_group()
    tempfile.tempdir = tmp  # the engine's own files go into the call's folder
    env = get_environment()
    env.credits_stream = None
    t0 = time.monotonic()
    up_problem = PDDLReader(env).parse_problem_string(domain, problem)
    t1 = time.monotonic()
    with OneshotPlanner(name=engine, params=dict(params)) as planner:
        res = planner.solve(up_problem)
    t2 = time.monotonic()
    plan = None
    if res.plan is not None:
        actions = getattr(res.plan, "actions", None)
        if actions is None:
            raise PlannerError(f"up:{engine} returned a {type(res.plan).__name__}, not a sequential plan")
        plan = [[a.action.name.lower(), *(str(p).lower() for p in a.actual_parameters)] for a in actions]
    return {"status": res.status.name, "plan": plan, "convert_seconds": t1 - t0, "solve_seconds": t2 - t1,
            "log": "\n".join(str(m.message) for m in res.log_messages or [])[-LOG_CHARS:]}


class UPEnginePlanner(SubtaskPlanner):
    """An installed unified-planning OneshotPlanner ``engine`` (with ``params``) as a sub-task
    planner named ``up:<engine>``; see the module docstring."""

    def __init__(self, engine: str, params: Mapping[str, Any] | None = None):
        if engine == "llmflax":
            raise ConfigError("planner: 'up:llmflax' would run the whole loop as its own sub-task planner; "
                              "choose another engine")
        installed = installed_oneshot_planners()
        if engine not in installed:
            offered = [n for n in installed if n != "llmflax"]
            raise ConfigError(f"planner: no unified-planning OneshotPlanner named {engine!r} is installed; "
                              f"installed: {', '.join(UP_PREFIX + n for n in offered) or 'none'}")
        if params is not None and not isinstance(params, Mapping):
            raise ConfigError(f"planner: the params of up:{engine} must be a dict, got {params!r}")
        self.engine = engine
        self.params = dict(params or {})
        self.name = UP_PREFIX + engine

    def solve(self, task: Task, time_limit: float, stop: threading.Event | None = None) -> PlanOutcome:
        """Plan for ``task`` within ``time_limit`` seconds; a set ``stop`` ends the call at once
        (it then counts as timed out)."""
        start = time.monotonic()
        if time_limit < MIN_CALL_SECONDS:
            return PlanOutcome(Status.TIMEOUT, None, 0.0, None, "not started: no time left")
        domain, problem = domain_pddl(task), problem_pddl(task)
        with tempfile.TemporaryDirectory(prefix="llmflax-up-") as tmp:
            REAPER.add_dir(tmp)
            try:
                run = run_forked(lambda: _solve_with_up(self.engine, self.params, domain, problem, tmp), tmp,
                                 start + time_limit, stop)
            finally:
                REAPER.drop_dir(tmp)
        return self._outcome(run, time.monotonic() - start)

    def _outcome(self, run: ChildRun, seconds: float) -> PlanOutcome:
        if run.result is None:
            if run.timed_out or run.stopped:
                return PlanOutcome(Status.TIMEOUT, None, seconds, None, run.log)
            text = run.log + "\n" + child_failure(run, self.name)
            return PlanOutcome(Status.ERROR, None, seconds, run.exit_code, text)
        r = run.result
        text = "\n".join(x for x in (r["log"], run.log) if x)
        extra = fd_costs(text)  # an engine that runs Fast Downward prints its operators and phase times
        status = UP_STATUS.get(r["status"], Status.ERROR)
        plan = tuple(tuple(step) for step in r["plan"]) if r["plan"] is not None else None
        if status == Status.SOLVED and plan is None:
            status, text = Status.ERROR, text + f"\n{self.name}: status {r['status']} without a plan"
        elif status == Status.ERROR:
            text += f"\n{self.name}: status {r['status']}"
        return PlanOutcome(status, plan if status == Status.SOLVED else None, seconds, run.exit_code, text, **extra)


__all__ = ["ChildRun", "UPEnginePlanner", "UP_PREFIX", "child_failure", "installed_oneshot_planners", "run_forked"]

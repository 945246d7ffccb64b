"""Run the Fast Downward bundled with ``up-fast-downward`` on a task or on PDDL text.

Each call gets its own temporary directory (removed afterwards), runs the driver in a new
process group with a wall-clock limit, kills the whole group on timeout or interruption, and
maps FD's exit code to a :class:`~up_llmflax.results.Status`.  FD's log is kept on the outcome
for diagnostics.
"""

from __future__ import annotations

import atexit
import importlib.resources
import logging
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from ..errors import PlannerError
from ..results import Status
from ..task.model import Task
from ..task.to_pddl import domain_pddl, problem_pddl
from .base import MIN_CALL_SECONDS, PlanOutcome, SubtaskPlanner

log = logging.getLogger(__name__)

_LIVE_GROUPS: set[int] = set()
_LIVE_LOCK = threading.Lock()


def _driver_path() -> Path:
    try:
        path = Path(str(importlib.resources.files("up_fast_downward").joinpath("downward/fast-downward.py")))
    except ModuleNotFoundError as exc:  # pragma: no cover - dependency is mandatory
        raise PlannerError("up-fast-downward is not installed (pip install up-fast-downward)") from exc
    if not path.is_file():
        raise PlannerError(f"Fast Downward driver not found at {path}")
    return path


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


@atexit.register
def _kill_leftovers() -> None:  # pragma: no cover - only at interpreter exit
    with _LIVE_LOCK:
        for pgid in list(_LIVE_GROUPS):
            _kill_group(pgid)


class FastDownward(SubtaskPlanner):
    """A configured Fast Downward: an alias (default ``lama-first``) or a search string."""

    name = "fast-downward"

    def __init__(self, alias: str | None = "lama-first", search: str | None = None,
                 translate_options: tuple[str, ...] = (), python: str | None = None):
        if alias and search:
            raise PlannerError("give either a Fast Downward alias or a search configuration, not both")
        self.alias = alias
        self.search = search
        self.translate_options = tuple(translate_options)
        self.python = python or sys.executable
        self.driver = _driver_path()

    def command(self, domain: str, problem: str, plan: str) -> list[str]:
        cmd = [self.python, str(self.driver), "--plan-file", plan]
        if self.alias:
            cmd += ["--alias", self.alias]
        cmd += [domain, problem]
        if self.translate_options:
            cmd += ["--translate-options", *self.translate_options]
        if self.search:
            cmd += ["--search-options", "--search", self.search]
        return cmd

    def solve(self, task: Task, time_limit: float) -> PlanOutcome:
        return self.plan(domain_pddl(task), problem_pddl(task), time_limit)

    def plan(self, domain_text: str, problem_text: str, time_limit: float) -> PlanOutcome:
        """Plan on the given PDDL text within ``time_limit`` wall-clock seconds."""
        start = time.monotonic()
        if time_limit < MIN_CALL_SECONDS:
            return PlanOutcome(Status.TIMEOUT, None, 0.0, None, "not started: no time left")
        with tempfile.TemporaryDirectory(prefix="llmflax-fd-") as tmp:
            d, p, plan = (os.path.join(tmp, n) for n in ("domain.pddl", "problem.pddl", "sas_plan"))
            Path(d).write_text(domain_text)
            Path(p).write_text(problem_text)
            log_path = os.path.join(tmp, "fd.log")
            with open(log_path, "wb") as log_file:
                try:
                    proc = subprocess.Popen(self.command(d, p, plan), cwd=tmp, stdout=log_file,
                                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                            process_group=0)  # own group, same session: a
                    # benchmark runner that kills our session (see up_llmflax.bench.runner) reaches it too
                except OSError as exc:
                    raise PlannerError(f"cannot start Fast Downward ({self.driver}): {exc}") from exc
                with _LIVE_LOCK:
                    _LIVE_GROUPS.add(proc.pid)
                timed_out = False
                try:
                    proc.wait(timeout=max(0.0, time_limit - (time.monotonic() - start)))
                except subprocess.TimeoutExpired:
                    timed_out = True
                finally:
                    # the driver starts translate and search as children: kill the whole group
                    _kill_group(proc.pid)
                    proc.wait()
                    with _LIVE_LOCK:
                        _LIVE_GROUPS.discard(proc.pid)
            text = Path(log_path).read_text(errors="replace")
            seconds = time.monotonic() - start
            code = None if timed_out else proc.returncode
            steps = _read_plan(tmp, plan)
            return _outcome(code, timed_out, steps, seconds, text)


def _read_plan(tmp: str, plan: str) -> tuple[tuple[str, ...], ...] | None:
    """The plan file, or the last numbered one an anytime configuration wrote."""
    candidates = [plan] if os.path.exists(plan) else []
    numbered = sorted((f for f in os.listdir(tmp) if f.startswith("sas_plan.")),
                      key=lambda f: int(f.rsplit(".", 1)[1]) if f.rsplit(".", 1)[1].isdigit() else -1)
    if numbered:
        candidates = [os.path.join(tmp, numbered[-1])]
    if not candidates:
        return None
    return parse_plan(Path(candidates[0]).read_text())


def parse_plan(text: str) -> tuple[tuple[str, ...], ...]:
    """Parse FD's plan format ``(action arg ...)`` per line, ``;`` comments ignored."""
    steps = []
    for line in text.splitlines():
        line = line.split(";", 1)[0].strip()
        if line.startswith("(") and line.endswith(")"):
            steps.append(tuple(line[1:-1].lower().split()))
    return tuple(steps)


def _outcome(code, timed_out, steps, seconds, text) -> PlanOutcome:
    if timed_out:
        return PlanOutcome(Status.TIMEOUT, None, seconds, None, text)
    # exit codes: https://www.fast-downward.org/ExitCodes
    if code in (0, 1, 2, 3) and steps is not None:
        return PlanOutcome(Status.SOLVED, steps, seconds, code, text)
    status = {10: Status.UNSOLVABLE_PROVEN, 11: Status.UNSOLVABLE_PROVEN, 12: Status.UNSOLVABLE_INCOMPLETE,
              21: Status.TIMEOUT, 23: Status.TIMEOUT, 20: Status.MEMOUT, 22: Status.MEMOUT, 24: Status.MEMOUT}.get(code)
    if status is None:
        log.debug("Fast Downward failed with exit code %s:\n%s", code, text[-2000:])
        status = Status.ERROR
    return PlanOutcome(status, None, seconds, code, text)

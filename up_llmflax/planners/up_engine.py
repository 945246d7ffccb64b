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

The child-process runner is :func:`.child.run_forked`, shared with :mod:`.mimir`.
"""

from __future__ import annotations

import logging
import subprocess
import tempfile
import threading
import time
from collections.abc import Mapping
from typing import Any

from unified_planning.engines.mixins.oneshot_planner import OneshotPlannerMixin
from unified_planning.environment import get_environment
from unified_planning.io import PDDLReader
from unified_planning.shortcuts import OneshotPlanner

from ..errors import ConfigError, PlannerError
from ..results import Status
from ..task.model import Task
from ..task.to_pddl import domain_pddl, problem_pddl
from . import UP_PREFIX
from .base import MIN_CALL_SECONDS, PlanOutcome, SubtaskPlanner
from .child import LOG_CHARS, ChildRun, child_failure, run_forked
from .fast_downward import costs as fd_costs
from .reaper import watched_dir

log = logging.getLogger(__name__)


#: unified-planning's result statuses (by name) in our vocabulary
UP_STATUS = {"SOLVED_SATISFICING": Status.SOLVED, "SOLVED_OPTIMALLY": Status.SOLVED,
             "UNSOLVABLE_PROVEN": Status.UNSOLVABLE_PROVEN,
             "UNSOLVABLE_INCOMPLETELY": Status.UNSOLVABLE_INCOMPLETE,
             "TIMEOUT": Status.TIMEOUT, "MEMOUT": Status.MEMOUT}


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

    stoppable = True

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
        with watched_dir("llmflax-up-") as tmp:
            run = run_forked(lambda: _solve_with_up(self.engine, self.params, domain, problem, tmp), tmp,
                             start + time_limit, stop)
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

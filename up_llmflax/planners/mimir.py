"""Mimir's lifted greedy best-first search with the FF heuristic as a sub-task planner (``planner="mimir"``).

Mimir (PyPI ``pymimir``, GPL-3, the optional extra ``mimir``) plans on the PDDL directly: its
successor generator is lifted, so no ground task is built before the search.  Its FF heuristic
does ground the *delete relaxation* (the actions reachable in it) when it is built, and reports how
many (``Num actions: N``); that count is the outcome's ``ground_operators`` (Fast Downward's
translator counts the same operators, give or take a few it simplifies away).  On small sub-tasks
that grounding takes milliseconds; on a full 15x15 MazeNamo task (367 objects, 540 000 relaxed
actions) it took over three minutes, longer than Fast Downward's translator.
``translate_seconds`` holds Mimir's parse and that grounding, ``search_seconds`` the search.

Each call runs in a forked child (:func:`~.child.run_forked`): Mimir's C++ search cannot be
interrupted from Python, and its grounder prints every reachable atom on C++'s standard output.
The child's search gets the call's limit as its own ``max_time_seconds``; the child is killed
:data:`KILL_GRACE` seconds after the limit if it has not finished (a parse or grounding runs
under no limit of Mimir's).  Mimir's verdicts: ``solved``; ``unsolvable`` (the initial state is a
dead end for FF, or a static goal is false: unsolvable even in the delete relaxation) and
``exhausted`` (every reachable state expanded) are proofs; ``failed`` is no plan without proof;
``out_of_time`` and ``out_of_memory`` are what they say.
"""

from __future__ import annotations

import os
import re
import threading
import time
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..results import Status
from ..task.model import Task
from ..task.to_pddl import domain_pddl, problem_pddl
from .base import MIN_CALL_SECONDS, PlanOutcome, SubtaskPlanner
from .child import ChildRun, child_failure, run_forked
from .fast_downward import parse_plan
from .reaper import watched_dir

#: the searches offered (pymimir's functions of the same names)
SEARCHES = {"gbfs-lazy": "gbfs_lazy", "gbfs-eager": "gbfs_eager"}
#: seconds past the limit after which a child that has not answered is killed
KILL_GRACE = 0.2
#: seconds of the limit the child keeps back from Mimir's search to write its answer
ANSWER_SECONDS = 0.03

#: Mimir's search statuses in our vocabulary
MIMIR_STATUS = {"solved": Status.SOLVED, "unsolvable": Status.UNSOLVABLE_PROVEN, "exhausted": Status.UNSOLVABLE_PROVEN,
                "failed": Status.UNSOLVABLE_INCOMPLETE, "out_of_time": Status.TIMEOUT,
                "out_of_memory": Status.MEMOUT}

_NUM_ACTIONS = re.compile(r"^Num actions: (\d+)", re.M)
_ATOM_LINE = re.compile(r"^\(.*\)$")


def _load_pymimir():
    try:
        import pymimir  # the optional extra "mimir" (GPL-3)
    except ImportError as exc:
        raise ConfigError("planner='mimir' needs the optional extra: pip install 'up-llmflax[mimir]' "
                          "(PyPI pymimir, GPL-3)") from exc
    return pymimir


def _search(pymimir, search: str, domain_file: str, problem_file: str, deadline: float) -> dict[str, Any]:
    """In the child: parse, ground the delete relaxation for FF, search until ``deadline``."""
    t0 = time.monotonic()
    domain = pymimir.Domain(domain_file)
    problem = pymimir.Problem(domain, problem_file)
    heuristic = pymimir.FFHeuristic(problem)
    t1 = time.monotonic()
    left = deadline - t1 - ANSWER_SECONDS
    if left <= 0.001:  # Mimir reads a limit of 0 or less as none
        return {"status": "out_of_time", "plan": None, "cost": None, "preprocess_seconds": t1 - t0,
                "search_seconds": 0.0}
    result = getattr(pymimir, SEARCHES[search])(problem, problem.get_initial_state(), heuristic,
                                                max_time_seconds=left)
    t2 = time.monotonic()
    plan = [str(a) for a in result.solution] if result.status == "solved" and result.solution is not None else None
    return {"status": result.status, "plan": plan, "cost": result.solution_cost, "preprocess_seconds": t1 - t0,
            "search_seconds": t2 - t1}


def _quiet(text: str) -> str:
    """The child's log without the atoms Mimir's grounder lists one per line."""
    lines = text.splitlines()
    kept = [ln for ln in lines if not _ATOM_LINE.match(ln)]
    if len(kept) < len(lines):
        kept.append(f"[{len(lines) - len(kept)} lines of reachable atoms printed by Mimir's grounder left out]")
    return "\n".join(kept)


class MimirPlanner(SubtaskPlanner):
    """Mimir's lifted GBFS with FF (``search``: ``gbfs-lazy``, the default, or ``gbfs-eager``)."""

    name = "mimir"
    stoppable = True

    def __init__(self, search: str = "gbfs-lazy"):
        if search not in SEARCHES:
            raise ConfigError(f"mimir search: {search!r} is not one of {', '.join(SEARCHES)}")
        self.search = search
        self._pymimir = _load_pymimir()  # imported here, so a forked child does not pay for it

    def solve(self, task: Task, time_limit: float, stop: threading.Event | None = None) -> PlanOutcome:
        """Plan for ``task`` within ``time_limit`` seconds (answering at most :data:`KILL_GRACE`
        later); a set ``stop`` ends the call at once (it then counts as timed out)."""
        start = time.monotonic()
        if time_limit < MIN_CALL_SECONDS:
            return PlanOutcome(Status.TIMEOUT, None, 0.0, None, "not started: no time left")
        deadline = start + time_limit
        with watched_dir("llmflax-mimir-") as tmp:
            d, p = os.path.join(tmp, "domain.pddl"), os.path.join(tmp, "problem.pddl")
            Path(d).write_text(domain_pddl(task))
            Path(p).write_text(problem_pddl(task))
            run = run_forked(lambda: _search(self._pymimir, self.search, d, p, deadline), tmp,
                             deadline + KILL_GRACE, stop)
        return self._outcome(run, time.monotonic() - start)

    def _outcome(self, run: ChildRun, seconds: float) -> PlanOutcome:
        text = _quiet(run.log)
        ops = _NUM_ACTIONS.search(text)
        costs: dict[str, Any] = {"ground_operators": int(ops.group(1)) if ops else None}
        r = run.result
        if r is None:
            if run.timed_out or run.stopped:
                return PlanOutcome(Status.TIMEOUT, None, seconds, None, text, **costs)
            return PlanOutcome(Status.ERROR, None, seconds, run.exit_code,
                               text + "\n" + child_failure(run, "mimir"), **costs)
        costs.update(translate_seconds=r["preprocess_seconds"], search_seconds=r["search_seconds"])
        status = MIMIR_STATUS.get(r["status"], Status.ERROR)
        text += f"\nmimir {self.search}: {r['status']}"
        plan = parse_plan("\n".join(r["plan"])) if r["plan"] is not None else None
        if status == Status.SOLVED and plan is None:
            status = Status.ERROR
        return PlanOutcome(status, plan if status == Status.SOLVED else None, seconds, run.exit_code, text,
                           relaxed_unsolvable=r["status"] == "unsolvable", **costs)


__all__ = ["KILL_GRACE", "MimirPlanner", "SEARCHES"]

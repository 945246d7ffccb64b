"""A companion search raced against the main one on the same grounding (``fd_companion``)."""

from __future__ import annotations

import sys
import time

import psutil
import pytest

from conftest import DATA, MAZE_DOMAIN, fd_processes, fd_temp_dirs, shared_path, up_problem, up_validate
from up_llmflax.errors import ConfigError
from up_llmflax.loop import Budget, Context
from up_llmflax.planner import DEFAULTS, LLMFlaxPlanner
from up_llmflax.planners import PlanOutcome, SubtaskPlanner
from up_llmflax.planners import fast_downward as fd
from up_llmflax.rules import EMPTY_RULES
from up_llmflax.results import Status
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.validate import check_plan

DOORS = (DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")


def _up_valid(plan) -> bool:
    """The plan checked by UP's own validator, on the PDDL files as UP reads them."""
    from unified_planning.io import PDDLReader

    problem = up_problem(*DOORS)
    text = "\n".join(f"({' '.join(step)})" for step in plan)
    return up_validate(problem, PDDLReader().parse_plan_string(problem, text))


def _sh(script: str) -> list[str]:
    return [sys.executable, "-c", script]


def _race(tmp_path, main: str, other: str, seconds: float = 20.0):
    sas = tmp_path / "input"
    sas.write_text("")
    logs = [open(tmp_path / f"log{i}", "wb") for i in (0, 1)]
    try:
        t0 = time.monotonic()
        result = fd._race([(_sh(main), logs[0], None, 0), (_sh(other), logs[1], 256, fd.COMPANION_NICE)], str(tmp_path),
                          time.monotonic() + seconds, str(sas))
        return (*result, time.monotonic() - t0)
    finally:
        for f in logs:
            f.close()


def _no_python_children():
    """The race's own children still alive (not the watchdog, which is a Python too)."""
    return [p for p in psutil.Process().children(recursive=True) if p.is_running()
            and p.status() != psutil.STATUS_ZOMBIE and "time.sleep" in " ".join(p.cmdline())]


@pytest.mark.parametrize("main, other, expected", [
    # the companion settles first (a proof, a plan): the main search is killed at once
    ("import time; time.sleep(30)", "raise SystemExit(11)", (1, 11, False)),
    ("import time; time.sleep(30)", "raise SystemExit(0)", (1, 0, False)),
    # the main search settles first
    ("raise SystemExit(0)", "import time; time.sleep(30)", (0, 0, False)),
    # the companion gives up (out of memory, incomplete): the main search goes on alone and counts
    ("import time; time.sleep(0.5); raise SystemExit(0)", "raise SystemExit(22)", (0, 0, False)),
    ("import time; time.sleep(0.3); raise SystemExit(11)", "raise SystemExit(12)", (0, 11, False)),
    # the main search gives up: the companion may still settle it
    ("raise SystemExit(12)", "import time; time.sleep(0.3); raise SystemExit(0)", (1, 0, False)),
    # neither settles it: the main search's code counts
    ("import time; time.sleep(0.3); raise SystemExit(12)", "raise SystemExit(22)", (0, 12, False)),
])
def test_the_first_search_to_settle_the_task_wins(tmp_path, main, other, expected):
    winner, code, timed_out, seconds = _race(tmp_path, main, other)
    assert (winner, code, timed_out) == expected
    assert seconds < 10  # nobody waited for the 30-second sleeper
    assert _no_python_children() == []


def test_at_the_deadline_both_are_killed(tmp_path):
    winner, code, timed_out, seconds = _race(tmp_path, "import time; time.sleep(30)",
                                             "import time; time.sleep(30)", seconds=0.5)
    assert (winner, code, timed_out) == (0, None, True)
    assert 0.4 < seconds < 5
    assert _no_python_children() == []


@pytest.mark.parametrize("grounder", fd.GROUNDERS)
def test_a_companion_that_settles_what_the_main_search_cannot(grounder):
    # a cost bound of 1 keeps the main search at the initial state: it ends at once, "unsolvable
    # within the bound" (exit code 13, which settles nothing; the planner refuses such a search as
    # fd_search, so it is set here by hand); the companion's plan is the call's, validated by UP
    task = task_from_pddl(*DOORS)

    def bounded(**companion):
        planner = fd.FastDownward(alias=None, search="astar(blind())", grounder=grounder, **companion)
        planner.search_args = ["--search", "eager_greedy([ff()],bound=1)"]
        return planner.solve(task, 20)

    alone = bounded()
    assert alone.status == Status.ERROR and alone.exit_code == 13
    out = bounded(companion="astar(blind())")
    assert out.status == Status.SOLVED, out.log[-800:]
    assert check_plan(task, out.plan).valid and _up_valid(out.plan)
    assert f"{fd.COMPANION_LINE} (astar(blind())): settled the task first" in out.log
    assert out.ground_operators is not None and out.search_seconds is not None
    assert fd_processes() == [] and fd_temp_dirs() == []


def test_a_companion_proves_unsolvability_and_a_failing_companion_changes_nothing():
    task = task_from_pddl(DATA / "unsolvable" / "domain.pddl", DATA / "unsolvable" / "problem.pddl")
    out = fd.FastDownward(grounder="direct", companion=fd.COMPANION_SEARCH).solve(task, 20)
    assert out.status == Status.UNSOLVABLE_PROVEN
    # a companion that cannot even start in its memory limit: the main search's plan stands
    doors = task_from_pddl(*DOORS)
    out = fd.FastDownward(grounder="direct", companion="astar(blind())", companion_memory=64).solve(doors, 20)
    assert out.status == Status.SOLVED and check_plan(doors, out.plan).valid
    assert fd_processes() == [] and fd_temp_dirs() == []


def test_a_timed_out_race_leaves_no_process_and_no_folder():
    task = task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "dev_12x12_expert", "problem_7.pddl"))
    t0 = time.monotonic()
    out = fd.FastDownward(grounder="direct", alias="lama-first-typed", companion=fd.COMPANION_SEARCH).solve(task, 1.5)
    assert time.monotonic() - t0 < 6
    assert out.status in (Status.TIMEOUT, Status.SOLVED)
    if out.status == Status.SOLVED:
        assert check_plan(task, out.plan).valid
    assert fd_processes() == [] and fd_temp_dirs() == []


def test_the_planner_races_a_companion_when_given_one():
    assert DEFAULTS["fd_companion"] is None and LLMFlaxPlanner().subtask_planner.companion is None
    planner = LLMFlaxPlanner(fd_companion=fd.COMPANION_SEARCH, fd_companion_memory=512)
    assert (planner.subtask_planner.companion, planner.subtask_planner.companion_memory) == (fd.COMPANION_SEARCH, 512)
    task = task_from_pddl(*DOORS)
    res = planner.solve_task(task, timeout=20)
    assert res.status == Status.SOLVED and check_plan(task, res.plan).valid


@pytest.mark.parametrize("params, message", [
    ({"fd_companion": "astar(blnd())"}, "fd_companion: Fast Downward refuses 'astar\\(blnd\\(\\)\\)'"),
    ({"fd_companion": 3}, "fd_companion: expected a Fast Downward search configuration or none, got 3"),
    ({"fd_companion": "  "}, "fd_companion: expected"),
    ({"fd_companion_memory": 10}, "fd_companion_memory: expected whole MiB of at least 64, got 10"),
    ({"fd_companion_memory": 1.5e3}, "fd_companion_memory: expected whole MiB"),
])
def test_a_bad_companion_is_refused_by_name(params, message):
    with pytest.raises(ConfigError, match=message):
        LLMFlaxPlanner(**params)


# ---------------------------------------------------------------- the loop's choice of searches


class RacingPlanner(SubtaskPlanner):
    """Answers each call from a script of (settled_by, status, search seconds); records what ran."""

    name = "racing"
    races = True

    def __init__(self, script):
        self.script, self.asked = list(script), []

    def solve(self, task, time_limit, searches=fd.RACE):
        self.asked.append((len(task.objects), searches))
        by, status, searched = self.script.pop(0)
        return PlanOutcome(status, None, 0.1, None, "", ground_operators=100, translate_seconds=0.01,
                           search_seconds=searched, settled_by=by)


class PlainPlanner(SubtaskPlanner):
    name = "plain"

    def solve(self, task, time_limit):  # takes no ``searches``: the loop must not pass one
        return PlanOutcome(Status.UNSOLVABLE_PROVEN, None, 0.1, 11, "")


def _context(planner):
    task = task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    return Context(task=task, given_scores={}, rules=EMPTY_RULES, planner=planner, budget=Budget(),
                   start=time.monotonic(), timeout=60.0), task


PROOF, PLAN, OUT = Status.UNSOLVABLE_PROVEN, Status.SOLVED, Status.TIMEOUT


def test_the_loop_races_on_pruned_sets_and_plans_the_full_task_with_the_main_search():
    planner = RacingPlanner([("companion", PROOF, 0.3), ("main", OUT, 1.0), ("main", PLAN, 0.5), ("main", PLAN, 0.2)])
    ctx, task = _context(planner)
    pruned = task.restrict(frozenset(sorted(task.objects)[:3]) | task.protected_objects)
    for t in (pruned, pruned, pruned, task):
        ctx.plan_on("step1", t, ctx.deadline)
    assert [s for _, s in planner.asked] == ["race", "race", "race", "main"]
    assert planner.asked[-1][0] == len(task.objects)
    # the trace says when the companion's result is the call's
    assert "settled by the companion search" in ctx.attempts[0].detail
    assert not any("companion" in a.detail for a in ctx.attempts[1:])


def test_a_planner_without_a_companion_is_called_as_before():
    ctx, task = _context(PlainPlanner())
    assert ctx.searches(full=False) is None
    assert ctx.plan_on("step1", task, ctx.deadline).status == Status.UNSOLVABLE_PROVEN


def test_in_a_race_the_companion_runs_nicer(tmp_path):
    # the companion settles the race only if it finds itself COMPANION_NICE steps nicer than the main search
    import os

    base = os.getpriority(os.PRIO_PROCESS, 0)
    want = min(19, base + fd.COMPANION_NICE)
    winner, code, timed_out, _ = _race(
        tmp_path, "import time; time.sleep(2); raise SystemExit(0)",
        f"import os, time; time.sleep(0.2); raise SystemExit(0 if os.getpriority(os.PRIO_PROCESS, 0) == {want} else 70)")
    assert (winner, code, timed_out) == (1, 0, False)


def test_a_call_may_run_either_search_alone_and_names_a_bad_choice():
    task = task_from_pddl(*DOORS)
    planner = fd.FastDownward(grounder="direct", companion="astar(blind())")
    alone = planner.solve(task, 20, searches=fd.COMPANION)
    assert alone.status == Status.SOLVED and alone.settled_by == fd.COMPANION and check_plan(task, alone.plan).valid
    assert f"{fd.COMPANION_LINE} (astar(blind())): alone" in alone.log
    main = planner.solve(task, 20, searches=fd.MAIN)
    assert main.status == Status.SOLVED and main.settled_by is None and fd.COMPANION_LINE not in main.log
    with pytest.raises(ValueError, match="searches: expected one of race, main, companion, lead, got 'both'"):
        planner.solve(task, 20, searches="both")
    assert fd_processes() == [] and fd_temp_dirs() == []

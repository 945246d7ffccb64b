"""``parallel=2``: plain Fast Downward on the full task beside the loop; the first answer wins and
the other is stopped, with nothing left behind."""

from __future__ import annotations

import time

import pytest
from unified_planning.engines import PlanGenerationResultStatus as UPStatus
from unified_planning.shortcuts import OneshotPlanner

import up_llmflax  # noqa: F401  (registers the engine)
from conftest import DATA, MAZE_DOMAIN, fd_processes, fd_temp_dirs, shared_path, up_problem, up_validate
from up_llmflax.errors import ConfigError
from up_llmflax.planner import LLMFlaxPlanner
from up_llmflax.planners import PLANNERS, PlanOutcome, SubtaskPlanner
from up_llmflax.results import Status
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.validate import check_plan


class NeverPlanner(SubtaskPlanner):
    """A sub-task planner that never finds anything: each call takes a while and times out."""

    name = "never"
    calls = 0

    def solve(self, task, time_limit):
        NeverPlanner.calls += 1
        time.sleep(min(time_limit, 0.3))
        return PlanOutcome(Status.TIMEOUT, None, min(time_limit, 0.3), None, "")


@pytest.fixture
def never():
    PLANNERS.register("test-never", NeverPlanner)
    NeverPlanner.calls = 0
    yield "test-never"
    PLANNERS.unregister("test-never")


@pytest.mark.parametrize("value", [0, 3, True, "2", 1.5])
def test_parallel_takes_one_or_two(value):
    with pytest.raises(ConfigError, match="parallel"):
        LLMFlaxPlanner(parallel=value)


def test_the_run_beside_a_loop_that_cannot_win_gives_the_plan(never):
    task = task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    res = LLMFlaxPlanner(parallel=2, planner=never, full_first_seconds=0).solve_task(task, timeout=10)
    assert res.status == Status.SOLVED and res.stage == "parallel", res.trace()
    assert check_plan(task, res.plan).valid
    beside = [a for a in res.attempts if a.stage == "parallel"]
    assert len(beside) == 1 and beside[0].status == Status.SOLVED and beside[0].objects == len(task.objects)
    assert beside[0].translate_seconds is not None  # its costs are in the trace like any attempt's
    # the loop never planned on the full task itself: that is the run beside it
    assert not [a for a in res.attempts if a.stage != "parallel" and a.kept == frozenset(task.objects)]
    assert res.seconds < 5, res.trace()  # the loop stopped once the run beside it had answered
    assert fd_processes() == [] and fd_temp_dirs() == []


def test_the_run_beside_proves_unsolvability(never):
    task = task_from_pddl(DATA / "unsolvable" / "domain.pddl", DATA / "unsolvable" / "problem.pddl")
    res = LLMFlaxPlanner(parallel=2, planner=never, rules="none").solve_task(task, timeout=10)
    assert res.status == Status.UNSOLVABLE_PROVEN and res.plan is None, res.trace()
    assert res.attempts[-1].stage == "parallel" and res.attempts[-1].status == Status.UNSOLVABLE_PROVEN
    assert fd_processes() == [] and fd_temp_dirs() == []


def test_neither_in_time_is_a_timeout_within_the_limit(never):
    task = task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "dev_15x15_hard", "problem_0.pddl"))
    t0 = time.monotonic()
    res = LLMFlaxPlanner(parallel=2, planner=never).solve_task(task, timeout=3)
    elapsed = time.monotonic() - t0
    # plain FD needs over a minute for this problem (measured), and the loop's planner finds nothing
    assert res.status == Status.TIMEOUT and res.plan is None, res.trace()
    assert elapsed < 3.5, elapsed
    assert res.attempts[-1].stage == "parallel" and res.attempts[-1].status == Status.TIMEOUT
    assert fd_processes() == [] and fd_temp_dirs() == []


@pytest.mark.slow
def test_a_loop_that_wins_stops_the_run_beside_it():
    # plain FD takes over 30 s on this 15x15 problem (measured); the loop solves it in a few seconds
    problem = shared_path("benchmarks", "mazenamo", "dev_15x15_medium", "problem_0.pddl")
    task = task_from_pddl(MAZE_DOMAIN, problem)
    t0 = time.monotonic()
    res = LLMFlaxPlanner(parallel=2).solve_task(task, timeout=40)
    elapsed = time.monotonic() - t0
    assert res.status == Status.SOLVED and res.stage not in ("parallel", None), res.trace()
    assert check_plan(task, res.plan).valid
    beside = res.attempts[-1]
    assert beside.stage == "parallel" and beside.status == Status.TIMEOUT and "stopped" in beside.detail, res.trace()
    assert beside.seconds <= elapsed and elapsed < 30, res.trace()
    assert fd_processes() == [] and fd_temp_dirs() == []


def test_engine_and_metrics_with_parallel():
    p = up_problem(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    with OneshotPlanner(name="llmflax", params={"parallel": 2}) as planner:
        res = planner.solve(p, timeout=20)
    assert res.status == UPStatus.SOLVED_SATISFICING and up_validate(p, res.plan)
    assert fd_processes() == [] and fd_temp_dirs() == []

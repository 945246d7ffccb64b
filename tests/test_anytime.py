"""``AnytimePlanner(name="llmflax")``: the loop's first plan as soon as it is there, then strictly
better ones, each valid on the full problem (checked by UP), the last one final; closing the
stream early stops the search and leaves nothing behind."""

from __future__ import annotations

import time

import pytest
from conftest import fd_processes, fd_temp_dirs, shared_path, up_problem, up_validate
from unified_planning.engines import PlanGenerationResultStatus as UPStatus
from unified_planning.shortcuts import AnytimePlanner, MinimizeSequentialPlanLength

import up_llmflax  # noqa: F401
from up_llmflax.anytime import quality
from up_llmflax.task.from_up import task_from_up
from up_llmflax.task.validate import check_plan

DOMAIN = ("benchmarks", "mazenamo", "domain.pddl")
# a training problem (never reported) whose first plan from the loop (24 steps) is not the shortest
LONG_FIRST = ("benchmarks", "mazenamo", "train_10x10", "problem_300.pddl")


@pytest.mark.slow
def test_plans_come_in_increasing_quality_and_the_last_is_final():
    problem = up_problem(shared_path(*DOMAIN), shared_path(*LONG_FIRST))
    problem.add_quality_metric(MinimizeSequentialPlanLength())  # UP asks for one with a guarantee
    t0 = time.monotonic()
    seen = []
    with AnytimePlanner(name="llmflax", anytime_guarantee="INCREASING_QUALITY") as planner:
        for result in planner.get_solutions(problem, timeout=20):
            seen.append((time.monotonic() - t0, result))
    assert len(seen) >= 3, [(round(t, 1), r.status.name) for t, r in seen]
    *intermediate, (t_final, final) = seen
    assert all(r.status == UPStatus.INTERMEDIATE for _, r in intermediate)
    assert final.status == UPStatus.SOLVED_SATISFICING
    assert intermediate[0][0] < 10, "the first plan waits for nothing"
    assert t_final <= 20 + 1.0
    lengths = [len(r.plan.actions) for _, r in intermediate]
    assert all(b < a for a, b in zip(lengths, lengths[1:])), lengths  # strictly better each time
    assert len(final.plan.actions) == lengths[-1] and lengths[-1] < lengths[0]
    for _, r in seen:
        assert up_validate(problem, r.plan)
    assert final.metrics["stage"] == "anytime" and "anytime" in final.metrics["result"]


def test_quality_is_cost_under_action_costs_else_length(data):
    from up_llmflax.task.from_pddl import task_from_pddl

    roads = task_from_pddl(data / "features" / "costs_domain.pddl", data / "features" / "costs_problem.pddl")
    long_cheap = (("drive", "t1", "a", "b"), ("drive", "t1", "b", "c"), ("drive", "t1", "c", "d"))
    short_dear = (("drive", "t1", "a", "d"),)
    costs = [check_plan(roads, p).cost for p in (long_cheap, short_dear)]
    assert [quality(roads, p, c) for p, c in zip((long_cheap, short_dear), costs)] == [3.0, 10.0]
    doors = task_from_up(up_problem(data / "doors" / "domain.pddl", data / "doors" / "problem.pddl"))[0]
    assert quality(doors, long_cheap, None) == 3.0


@pytest.mark.slow
def test_closing_the_stream_early_stops_fast_downward_and_cleans_up(private_tempdir):
    problem = up_problem(shared_path(*DOMAIN), shared_path(*LONG_FIRST))
    with AnytimePlanner(name="llmflax") as planner:
        stream = planner.get_solutions(problem, timeout=60)
        first = next(stream)
        assert first.status == UPStatus.INTERMEDIATE and first.plan is not None
        time.sleep(1.0)  # the improvement search is running now
        t0 = time.monotonic()
        stream.close()
        assert time.monotonic() - t0 < 5
    assert fd_processes() == [] and fd_temp_dirs() == []


def test_an_unsolvable_problem_gives_one_final_answer(data):
    problem = up_problem(data / "unsolvable" / "domain.pddl", data / "unsolvable" / "problem.pddl")
    with AnytimePlanner(name="llmflax") as planner:
        results = list(planner.get_solutions(problem, timeout=20))
    assert [r.status for r in results] == [UPStatus.UNSOLVABLE_PROVEN]

"""End to end on the public benchmarks with real Fast Downward (slow; CI runs them)."""

from __future__ import annotations

import pytest
from unified_planning.engines import PlanGenerationResultStatus as Status
from unified_planning.shortcuts import OneshotPlanner

import up_llmflax  # noqa: F401
from up_llmflax.results import PlanningResult
from conftest import MAZE_DOMAIN, REPO, shared_path, up_problem, up_validate

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("config", ["pure", "ploi", "flax"])
def test_mazenamo_8x8_training_problems(config, maze8_problems):
    for path in maze8_problems:
        p = up_problem(MAZE_DOMAIN, path)
        with OneshotPlanner(name="llmflax", params={"config": config, "rules": "manual"}) as planner:
            res = planner.solve(p, timeout=20)
        assert res.status == Status.SOLVED_SATISFICING, (path, [m.message for m in res.log_messages])
        assert up_validate(p, res.plan)


@pytest.mark.parametrize("difficulty", ["easy", "medium", "hard"])
def test_mazenamo_dev_10x10_with_the_default_engine(difficulty):
    """OneshotPlanner(name="llmflax") with its defaults solves 10x10 dev problems with valid plans.

    Correctness, not speed: 60 s here (hard problem 9 took 18-26 s alone and ran out of 30 s once
    under the suite's load); times at the paper's 10 s are measured by tools/bench_engine."""
    folder = shared_path("benchmarks", "mazenamo", f"dev_10x10_{difficulty}")
    for i in range(0, 10, 3):
        p = up_problem(MAZE_DOMAIN, folder / f"problem_{i}.pddl")
        with OneshotPlanner(name="llmflax") as planner:
            res = planner.solve(p, timeout=60)
        assert res.status == Status.SOLVED_SATISFICING, (i, [m.message for m in res.log_messages])
        assert up_validate(p, res.plan)


@pytest.mark.parametrize("domain,problem", [("difficultlogistics", "dev/problem_1.pddl"),
                                            ("sokomindplus", "dev_20x20/problem_0.pddl")])
def test_other_domains_with_their_manual_rules(domain, problem):
    """Both take plain FD over a minute; with no scorer (uniform) the loop alone gets them in
    seconds (measured: 5 s and 2 s), on a pruned set: Step 1's relaxed-goal diagnosis, the rules or Grow
    (which of them ends it first is the machine's speed)."""
    d = REPO / "domains" / domain / "domain.pddl"
    p = up_problem(d, shared_path("benchmarks", domain, problem))
    with OneshotPlanner(name="llmflax", params={"rules": "manual", "scorer": "uniform"}) as planner:
        res = planner.solve(p, timeout=40)
    assert res.status == Status.SOLVED_SATISFICING, [m.message for m in res.log_messages]
    result = PlanningResult.from_up_metrics(res.metrics)
    solved = [a for a in result.attempts if a.status == "solved"]
    assert result.stage in ("step1", "step2", "step3", "fallback") and solved, result.trace()
    assert solved[-1].objects < result.total_objects, result.trace()  # a pruned set, not the full task
    assert up_validate(p, res.plan)

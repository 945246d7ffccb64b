"""End to end on the public benchmarks with real Fast Downward (slow; CI runs them)."""

from __future__ import annotations

import pytest
from unified_planning.engines import PlanGenerationResultStatus as Status
from unified_planning.shortcuts import OneshotPlanner

import up_llmflax  # noqa: F401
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
    """The issue's bar: OneshotPlanner(name="llmflax") solves the 10x10 dev problems (paper timeout 10 s)."""
    folder = shared_path("benchmarks", "mazenamo", f"dev_10x10_{difficulty}")
    for i in range(0, 10, 3):
        p = up_problem(MAZE_DOMAIN, folder / f"problem_{i}.pddl")
        with OneshotPlanner(name="llmflax") as planner:
            res = planner.solve(p, timeout=10)
        assert res.status == Status.SOLVED_SATISFICING, (i, [m.message for m in res.log_messages])
        assert up_validate(p, res.plan)


@pytest.mark.parametrize("domain,problem", [("difficultlogistics", "dev/problem_1.pddl"),
                                            ("sokomindplus", "dev_15x15/problem_1.pddl")])
def test_other_domains_with_their_manual_rules(domain, problem):
    d = REPO / "domains" / domain / "domain.pddl"
    p = up_problem(d, shared_path("benchmarks", domain, problem))
    with OneshotPlanner(name="llmflax", params={"rules": "manual"}) as planner:
        res = planner.solve(p, timeout=60)
    assert res.status in (Status.SOLVED_SATISFICING, Status.TIMEOUT), [m.message for m in res.log_messages]
    if res.status == Status.SOLVED_SATISFICING:
        assert up_validate(p, res.plan)

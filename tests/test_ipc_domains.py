"""The seven classic IPC domains of ../shared/benchmarks/ipc, which we never tuned for: every task
reads, both readers agree, and the smallest tasks solve through the CLI and the engine with
plans that unified-planning's validator accepts."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import REPO, shared_path, up_problem, up_validate
from unified_planning.engines import PlanGenerationResultStatus as UPStatus
from unified_planning.shortcuts import OneshotPlanner

import up_llmflax  # noqa: F401
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.from_up import task_from_up
from up_llmflax.task.validate import check_plan

DOMAINS = ["blocks", "elevators", "freecell", "gripper", "logistics", "miconic", "transport"]


def ipc(domain):
    d = shared_path("benchmarks", "ipc", domain)
    return d / "domain.pddl", sorted(d.glob("task*.pddl"))


@pytest.mark.parametrize("domain", DOMAINS)
def test_every_task_reads_and_both_readers_agree(domain):
    dom, tasks = ipc(domain)
    assert tasks
    for problem in tasks:
        task = task_from_pddl(dom, problem)
        assert task.objects and task.goal, problem
    ours = task_from_pddl(dom, tasks[0])
    theirs, _ = task_from_up(up_problem(dom, tasks[0]))
    assert ours.content_key() == theirs.content_key()


@pytest.mark.slow
@pytest.mark.parametrize("domain", DOMAINS)
def test_smallest_tasks_solve_through_the_cli_and_the_engine(domain, tmp_path):
    dom, tasks = ipc(domain)
    for problem in tasks[:2]:
        plan_file = tmp_path / f"{problem.stem}.plan"
        out = subprocess.run([sys.executable, "-m", "up_llmflax.cli", "solve", str(dom), str(problem), "--timeout", "60",
                              "-o", str(plan_file)], capture_output=True, text=True, cwd=REPO)
        assert out.returncode == 0, out.stderr
        steps = [tuple(line[1:-1].split()) for line in plan_file.read_text().splitlines() if line.startswith("(")]
        assert check_plan(task_from_pddl(dom, problem), steps).valid
        up = up_problem(dom, problem)
        with OneshotPlanner(name="llmflax") as planner:
            result = planner.solve(up, timeout=60)
        assert result.status == UPStatus.SOLVED_SATISFICING, result.log_messages
        assert up_validate(up, result.plan)

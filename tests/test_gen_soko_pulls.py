"""SokomindPlus problems built backwards from their goal (``--pulls``): solvable by construction,
with the plan that shows it, kept even where plain FD does not finish."""

from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

import pytest
from conftest import REPO, up_problem, up_validate

from up_llmflax.errors import ProblemGenerationError
from up_llmflax.generators import sokomindplus as sk
from up_llmflax.generators.generate import generate_family
from up_llmflax.generators.sokomindplus import SokomindPlusFamily
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.validate import check_plan

SOKO_DOMAIN = REPO / "domains" / "sokomindplus" / "domain.pddl"


class FixedOutcome:
    """Stands in for FastDownward: every call ends with ``status`` after ``seconds``, no plan."""

    def __init__(self, status: str, seconds: float = 40.0):
        self.status, self.seconds, self.calls = status, seconds, 0

    def plan(self, domain_text, problem_text, time_limit):
        self.calls += 1
        return SimpleNamespace(status=self.status, plan=None, seconds=self.seconds)


def built(size: int, seeds, pulls: int = 20) -> list[sk.SokoGrid]:
    grids = []
    for seed in seeds:
        try:
            grids.append(sk.reverse_soko(size, seed, pulls))
        except sk.CandidateRejected:
            pass
    return grids


def check(grid: sk.SokoGrid, tmp_path):
    path = tmp_path / "problem.pddl"
    path.write_text(sk.soko_to_pddl(grid))
    return path, check_plan(task_from_pddl(SOKO_DOMAIN, path), grid.plan)


@pytest.mark.parametrize("size", [6, 9, 12, 18])
def test_the_built_plan_solves_the_grid_and_the_grid_keeps_the_shipped_form(size, tmp_path):
    grids = built(size, range(12))
    assert len(grids) >= 3, "most draws can pull their goal boxes off the goal cells"
    for g in grids:
        path, result = check(g, tmp_path)
        assert result.valid, result.message
        drawn = sk.random_soko(size, 0)  # the form: walls and boxes as a draw of the same size
        assert g.size == drawn.size and sk.soko_from_pddl(path.read_text()) == g
        cells = set(g.boxes) | {g.robot} | set(g.walls)
        assert len(set(g.boxes)) == len(g.boxes) and g.robot not in g.boxes and not set(g.walls) & set(g.boxes)
        assert all(cell not in cells for _, cell in g.goals), "goal cells are empty at the start"
        assert any(s[0].startswith("pushboxwhen") for s in g.plan)


def test_it_is_the_draw_with_the_goal_boxes_moved_and_a_pure_function_of_its_arguments():
    [g] = built(12, [3], pulls=10) or pytest.skip("seed 3 rejected")
    drawn = sk.random_soko(12, 3)
    assert g.walls == drawn.walls and g.goals == drawn.goals and len(g.boxes) == len(drawn.boxes)
    again = sk.reverse_soko(12, 3, 10)
    assert again == g and again.plan == g.plan


def test_the_other_boxes_are_pulled_so_the_plan_pushes_them_back(tmp_path):
    moved = 0
    for g in built(12, range(12), pulls=15):
        goal_boxes = {f"b{k}" for k, _ in g.goals}
        moved += any(s[0].startswith("pushbox") and s[2] not in goal_boxes for s in g.plan)
        assert check(g, tmp_path)[1].valid
    assert moved >= 3


def test_the_plan_is_valid_for_ups_own_validator(tmp_path):
    from unified_planning.io import PDDLReader

    out = tmp_path / "gen"
    res = generate_family(SokomindPlusFamily(9, pulls=12), out, 2, seed=5, difficulty="beyond",
                          planner=FixedOutcome("timeout"))
    assert not res.bound_hit and [p["difficulty"] for p in res.kept] == ["beyond", "beyond"]
    index = json.loads((out / "index.json").read_text())
    assert index["parameters"]["pulls"] == 12
    for entry in index["problems"]:
        problem = up_problem(SOKO_DOMAIN, out / entry["file"])
        plan_file = out / entry["file"].replace(".pddl", ".plan")
        plan = PDDLReader().parse_plan(problem, str(plan_file))
        assert len(plan.actions) == entry["known_plan_length"] > 0
        assert up_validate(problem, plan)


def test_beyond_without_a_known_plan_writes_no_plan_file_and_a_contradiction_is_refused(tmp_path):
    res = generate_family(SokomindPlusFamily(9), tmp_path / "a", 1, seed=5, difficulty="beyond",
                          planner=FixedOutcome("timeout"), validate=lambda *a: "")
    assert res.kept and "known_plan_length" not in res.kept[0]
    assert not list((tmp_path / "a").glob("*.plan"))
    # FD proving unsolvable a problem whose plan validates is a bug somewhere: refused, loudly
    res = generate_family(SokomindPlusFamily(9, pulls=12), tmp_path / "b", 1, seed=5, difficulty="beyond",
                          planner=FixedOutcome("unsolvable_proven", 0.5), max_attempts=3)
    assert res.kept == [] and res.rejected["fd unsolvable despite a known plan"] >= 1


def test_a_known_plan_that_does_not_validate_is_refused(tmp_path):
    class Broken(SokomindPlusFamily):
        def known_plan(self, grid):
            return grid.plan[1:]  # the first push's robot is elsewhere

    res = generate_family(Broken(9, pulls=12), tmp_path, 1, seed=5, difficulty="beyond",
                          planner=FixedOutcome("timeout"), max_attempts=3)
    assert res.kept == [] and res.rejected["invalid known plan"] >= 1


@pytest.mark.slow
def test_cli_with_real_fd_writes_the_plan_beside_fds_problem(tmp_path):
    out = tmp_path / "gen"
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "gen_problems"), "--family", "sokomindplus",
                           "--size", "7", "--pulls", "8", "--count", "1", "-o", str(out), "--fd-time-limit", "20",
                           "--min-plan-length", "3"], check=False, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    [entry] = json.loads((out / "index.json").read_text())["problems"]
    task = task_from_pddl(SOKO_DOMAIN, out / "problem_0.pddl")
    steps = [tuple(line.strip("()\n").split()) for line in (out / "problem_0.plan").read_text().splitlines()]
    assert len(steps) == entry["known_plan_length"] and check_plan(task, steps).valid
    assert entry["plan_length"] >= 3  # FD's plan, as for any problem FD solves


@pytest.mark.parametrize("args,message", [
    (["--family", "mazenamo", "--size", "8", "--pulls", "5"], "--pulls does not apply"),
    (["--family", "sokomindplus", "--size", "8", "--pulls", "-1"], "pulls must be an integer of at least 0"),
])
def test_cli_bad_pulls_exit_1(tmp_path, args, message):
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "gen_problems"), "-o", str(tmp_path), *args],
                          check=False, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and message in proc.stderr, proc.stderr


def test_bad_pulls_name_the_parameter():
    with pytest.raises(ProblemGenerationError, match="pulls"):
        SokomindPlusFamily(8, pulls=2.5)

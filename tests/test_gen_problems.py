"""tools/gen_problems and up_llmflax.generators (MazeNamo): form, determinism, filtering, CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from types import SimpleNamespace

import pytest

from conftest import MAZE_DOMAIN, REPO, shared_path
from up_llmflax.errors import ProblemGenerationError
from up_llmflax.generators import mazenamo as mz
from up_llmflax.generators.common import DIFFICULTIES, classify, derive_seed
from up_llmflax.generators.generate import generate_family


def generate(out_dir, size, count, seed=0, *, walls=0.2, heavy=0.1, light=0.15, **kw):
    """MazeNamo problems: the shared loop with a MazeNamoFamily."""
    return generate_family(mz.MazeNamoFamily(size, walls, heavy, light), out_dir, count, seed, **kw)
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.validate import check_plan

SHIPPED = [("dev_10x10_easy", "problem_0.pddl"), ("dev_12x12_hard", "problem_0.pddl"),
           ("train_8x8", "problem_3.pddl")]


class FakePlanner:
    """Stands in for FastDownward: a fixed time and a plan of ``length`` dummy steps."""

    def __init__(self, seconds=0.1, length=12, status="solved"):
        self.seconds, self.length, self.status, self.calls = seconds, length, status, 0

    def plan(self, domain_text, problem_text, time_limit):
        self.calls += 1
        steps = tuple(("turnleftwhenup", "r") for _ in range(self.length)) if self.status == "solved" else None
        return SimpleNamespace(status=self.status, plan=steps, seconds=self.seconds)


def no_check(domain_file, text, plan):
    return ""


# ------------------------------------------------------------------ form of the PDDL

@pytest.mark.parametrize("folder,name", SHIPPED)
def test_writer_reproduces_shipped_problems_byte_for_byte(folder, name):
    text = shared_path("benchmarks", "mazenamo", folder, name).read_text()
    assert mz.grid_to_pddl(mz.grid_from_pddl(text)) == text


def _fact_predicates(task):
    return {f[0] for f in task.init if not f[0].startswith("diris")}


def test_generated_problem_parses_with_the_shipped_predicates(tmp_path):
    shipped = task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "dev_10x10_easy", "problem_0.pddl"))
    path = tmp_path / "p.pddl"
    path.write_text(mz.grid_to_pddl(mz.random_grid(10, 3)))
    task = task_from_pddl(MAZE_DOMAIN, path)
    assert _fact_predicates(task) == _fact_predicates(shipped)
    assert len([f for f in task.init if f[0].startswith("diris")]) == 1
    assert set(task.objects.values()) == {"robot", "pos", "obstacle"}
    assert sum(1 for t in task.objects.values() if t == "pos") == 100
    assert [lit.fact[0] for lit in task.goal] == ["rat"]


# ------------------------------------------------------------------ determinism

def test_same_seed_same_text_different_seed_different_text():
    a = mz.grid_to_pddl(mz.random_grid(10, 42))
    assert a == mz.grid_to_pddl(mz.random_grid(10, 42))
    assert a != mz.grid_to_pddl(mz.random_grid(10, 43))
    assert derive_seed(0, 5) == derive_seed(0, 5)
    assert len({derive_seed(0, k) for k in range(50)} | {derive_seed(1, 0)}) == 51


def test_problem_n_does_not_depend_on_count(tmp_path):
    generate(tmp_path / "a", 8, 2, seed=7, planner=FakePlanner(), validate=no_check)
    generate(tmp_path / "b", 8, 4, seed=7, planner=FakePlanner(), validate=no_check)
    for n in range(2):
        assert (tmp_path / "a" / f"problem_{n}.pddl").read_bytes() == (tmp_path / "b" / f"problem_{n}.pddl").read_bytes()
    assert (tmp_path / "a" / "problem_0.pddl").read_bytes() != (tmp_path / "a" / "problem_1.pddl").read_bytes()
    c = generate(tmp_path / "c", 8, 2, seed=8, planner=FakePlanner(), validate=no_check)
    assert (tmp_path / "c" / "problem_0.pddl").read_bytes() != (tmp_path / "a" / "problem_0.pddl").read_bytes()
    assert c.attempts >= 2


def test_proportions_roughly_respected():
    counts, cells = Counter(), 0
    for seed in range(40):
        g = mz.random_grid(20, seed)
        inner = mz.interior(20)
        ring = set(range(400)) - set(inner)
        assert all(g.cells[i] == mz.WALL for i in ring)
        assert g.robot != g.goal and g.cells[g.robot] is None and g.cells[g.goal] is None
        assert g.robot in inner and g.goal in inner
        counts.update(g.cells[i] for i in inner if i not in (g.robot, g.goal))
        cells += len(inner) - 2
    assert abs(counts[mz.WALL] / cells - 0.20) < 0.02
    assert abs(counts[mz.HEAVY] / cells - 0.10) < 0.02
    assert abs(counts[mz.LIGHT] / cells - 0.15) < 0.02
    g = mz.random_grid(12, 0, walls=0.0, heavy=0.0, light=1.0)
    assert Counter(g.cells[i] for i in mz.interior(12))[mz.LIGHT] == 100 - 2


def test_bad_parameters_are_refused(tmp_path):
    with pytest.raises(ProblemGenerationError):
        mz.random_grid(10, 0, walls=0.6, heavy=0.3, light=0.3)
    with pytest.raises(ProblemGenerationError):
        mz.random_grid(3, 0)
    with pytest.raises(ProblemGenerationError):
        generate(tmp_path, 8, 1, difficulty="impossible", planner=FakePlanner())


def test_goal_walled_off_is_detected_without_planning(tmp_path):
    empty = [None if i in mz.interior(8) else mz.WALL for i in range(64)]
    g = mz.Grid(8, tuple(empty), robot=9, goal=36, direction="Up")
    assert mz.goal_reachable(g)
    boxed = list(empty)
    for j in (28, 44, 35, 37):  # the goal's four neighbours
        boxed[j] = mz.WALL
    assert not mz.goal_reachable(mz.Grid(8, tuple(boxed), 9, 36, "Up"))
    boxed[28] = mz.HEAVY  # a box may be pushed away: not walled off
    assert mz.goal_reachable(mz.Grid(8, tuple(boxed), 9, 36, "Up"))
    planner = FakePlanner()
    res = generate(tmp_path, 8, 1, walls=1.0, heavy=0.0, light=0.0, max_attempts=5,
                      planner=planner, validate=no_check)
    assert res.rejected["goal walled off"] >= 1  # walls everywhere: only adjacent goals are reachable
    assert planner.calls + res.rejected["goal walled off"] == res.attempts


# ------------------------------------------------------------------ difficulty

def test_classify_is_a_pure_function_of_the_time():
    t = (1.5, 4.0, 10.0)
    assert [classify(s, t) for s in (0.2, 1.49, 1.5, 3.9, 4.0, 9.99, 10.0, 120)] == \
        ["easy", "easy", "medium", "medium", "hard", "hard", "expert", "expert"]
    with pytest.raises(ProblemGenerationError):
        classify(1.0, (4.0, 1.5, 10.0))


def test_default_thresholds_scale_with_size():
    assert mz.default_thresholds(10) == (1.5, 4.0, 10.0)
    t8, t12, t15 = mz.default_thresholds(8), mz.default_thresholds(12), mz.default_thresholds(15)
    assert t8 < (1.5, 4.0, 10.0) < t12 < t15
    assert mz.default_thresholds(5) == (0.75, 2.0, 5.0)  # floor at half the 10x10 values


@pytest.mark.parametrize("seconds,label", [(0.5, "easy"), (2.0, "medium"), (5.0, "hard"), (20.0, "expert")])
def test_injected_timings_label_the_problems(tmp_path, seconds, label):
    res = generate(tmp_path, 10, 2, seed=1, planner=FakePlanner(seconds=seconds), validate=no_check)
    assert [p["difficulty"] for p in res.kept] == [label, label]
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["complete"] and [p["difficulty"] for p in index["problems"]] == [label, label]
    assert index["solved_by_difficulty"][label] == 2


def test_difficulty_bound_gives_up_with_a_clear_message(tmp_path, caplog):
    planner = FakePlanner(seconds=0.2)  # always "easy" on 10x10
    with caplog.at_level("WARNING", logger="up_llmflax.generators.generate"):
        res = generate(tmp_path, 10, 3, seed=0, difficulty="hard", max_attempts=6,
                          planner=planner, validate=no_check)
    assert res.bound_hit and res.kept == [] and res.attempts == 6
    assert "gave up after 6 attempts" in res.message and "kept 0 of 3 hard problems" in res.message
    assert "--max-attempts" in res.message and "easy" in res.message
    assert res.message in caplog.text
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["complete"] is False and index["problems"] == [] and index["attempts"] == 6


class SlowPlanner(FakePlanner):
    """A FakePlanner whose every call takes ``wall`` seconds of the clock."""

    def __init__(self, wall, **kw):
        super().__init__(**kw)
        self.wall = wall

    def plan(self, domain_text, problem_text, time_limit):
        import time

        time.sleep(self.wall)
        return super().plan(domain_text, problem_text, time_limit)


def test_a_time_budget_stops_drawing_candidates_and_says_so(tmp_path, caplog):
    planner = SlowPlanner(0.3, seconds=0.2)  # every candidate "easy": none is kept for "hard"
    with caplog.at_level("WARNING", logger="up_llmflax.generators.generate"):
        res = generate(tmp_path, 10, 3, seed=0, difficulty="hard", max_attempts=1000, max_seconds=1.0,
                       planner=planner, validate=no_check)
    assert res.bound_hit and res.kept == [] and 1 <= res.attempts < 1000
    assert "gave up after 1s (--max-seconds)" in res.message and "Raise --max-seconds" in res.message
    assert f"from {res.attempts} candidates" in res.message and res.message in caplog.text
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["complete"] is False and index["parameters"]["max_seconds"] == 1.0
    with pytest.raises(ProblemGenerationError, match="max_seconds must be a positive number"):
        generate(tmp_path, 10, 1, max_seconds=0, planner=planner, validate=no_check)


def test_short_plans_unsolved_and_invalid_plans_are_rejected(tmp_path):
    res = generate(tmp_path / "a", 8, 1, max_attempts=3, planner=FakePlanner(length=3), validate=no_check)
    assert res.bound_hit and res.rejected["plan too short"] + res.rejected["goal walled off"] == 3
    res = generate(tmp_path / "b", 8, 1, max_attempts=2, planner=FakePlanner(status="unsolvable"))
    assert res.rejected["fd unsolvable"] + res.rejected["goal walled off"] == 2
    res = generate(tmp_path / "c", 8, 1, max_attempts=1, planner=FakePlanner(length=12))
    assert res.rejected["invalid plan"] + res.rejected["goal walled off"] == 1  # the real check_plan


# ------------------------------------------------------------------ real Fast Downward

def test_small_generated_problem_is_solved_by_fd_and_validates(tmp_path):
    res = generate(tmp_path, 8, 1, seed=0, min_plan_length=5, fd_time_limit=30)
    assert not res.bound_hit
    entry = res.kept[0]
    path = tmp_path / entry["file"]
    from up_llmflax.planners.fast_downward import FastDownward

    out = FastDownward().plan(MAZE_DOMAIN.read_text(), path.read_text(), 30)
    assert out.status == "solved"
    assert check_plan(task_from_pddl(MAZE_DOMAIN, path), out.plan).valid
    assert entry["plan_length"] >= 5 and entry["difficulty"] in DIFFICULTIES


def test_cli_writes_problems_and_index(tmp_path):
    out = tmp_path / "gen"
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "gen_problems"), "--size", "8",
                           "--count", "1", "--seed", "0", "-o", str(out), "--fd-time-limit", "30"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("wrote 1 problems to ")
    assert "problem_0 <- candidate" in proc.stderr  # progress goes to the log
    index = json.loads((out / "index.json").read_text())
    assert index["seed"] == 0 and index["parameters"]["size"] == 8
    assert index["parameters"]["walls"] == 0.2 and index["complete"]
    [p] = index["problems"]
    assert p["file"] == "problem_0.pddl" and p["plan_length"] >= 10 and p["objects"]["pos"] == 64
    assert p["seed"] == derive_seed(0, p["candidate"])
    expected = mz.grid_to_pddl(mz.random_grid(8, p["seed"]))
    assert (out / "problem_0.pddl").read_text() == expected


def test_cli_bad_input_exits_1(tmp_path):
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "gen_problems"), "--size", "8",
                           "-o", str(tmp_path), "--walls", "0.9", "--heavy", "0.5"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "at most 1" in proc.stderr


def test_beyond_keeps_what_fd_does_not_finish_and_nothing_else(tmp_path):
    res = generate(tmp_path / "a", 10, 2, seed=3, difficulty="beyond", planner=FakePlanner(status="timeout"),
                   validate=no_check)
    assert [p["difficulty"] for p in res.kept] == ["beyond", "beyond"] and not res.bound_hit
    assert all(p["fd_seconds"] is None and p["plan_length"] is None for p in res.kept)
    index = json.loads((tmp_path / "a" / "index.json").read_text())
    assert index["complete"] and index["parameters"]["difficulty"] == "beyond"
    assert [p["sha256"] for p in index["problems"]] == [p["sha256"] for p in res.kept]
    # solved (any class) and proven unsolvable candidates are refused, and say why
    res = generate(tmp_path / "b", 10, 1, seed=3, difficulty="beyond", max_attempts=4,
                   planner=FakePlanner(seconds=0.5), validate=no_check)
    assert res.bound_hit and res.kept == [] and res.rejected["difficulty easy"] >= 1
    res = generate(tmp_path / "c", 10, 1, seed=3, difficulty="beyond", max_attempts=3,
                   planner=FakePlanner(status="unsolvable_proven"), validate=no_check)
    assert res.kept == [] and res.rejected["fd unsolvable_proven"] >= 1


def test_loop_hard_keeps_only_what_the_loop_does_not_solve_in_step1_and_checks_it_before_fd(tmp_path):
    stages = iter(["step1", "pure", "fallback", "step1", None, "step3"])
    seen = []

    def loop_check(domain_file, text, timeout):
        seen.append((text, timeout))
        return next(stages), 0.25

    planner = FakePlanner()
    res = generate(tmp_path, 10, 3, seed=4, loop_hard=7.5, loop_check=loop_check, planner=planner, validate=no_check)
    assert not res.bound_hit and res.attempts == 6 and len(seen) == 6
    assert planner.calls == 3  # FD only on the three the loop found hard
    assert all(t == 7.5 for _, t in seen)
    assert res.rejected == Counter({"loop solves in step1": 2, "loop solves in pure": 1})
    assert [p["loop_stage"] for p in res.kept] == ["fallback", None, "step3"]
    assert [p["candidate"] for p in res.kept] == [2, 4, 5]
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["parameters"]["loop_hard"] == 7.5
    assert [(p["loop_stage"], p["loop_seconds"]) for p in index["problems"]] == \
        [("fallback", 0.25), (None, 0.25), ("step3", 0.25)]
    assert (tmp_path / "problem_1.pddl").read_text() == seen[4][0]
    for bad in (0, -1, True, "10"):
        with pytest.raises(ProblemGenerationError, match="loop_hard must be a positive timeout"):
            generate(tmp_path, 10, 1, loop_hard=bad, planner=planner, validate=no_check)


@pytest.mark.slow
def test_loop_hard_runs_the_default_planner_and_names_its_stage(tmp_path):
    # 8x8 problems are all solved by Step 1 (or plain FD first): none is kept, and the rejections say so
    res = generate(tmp_path, 8, 1, seed=2, loop_hard=20.0, max_attempts=3, planner=FakePlanner(), validate=no_check)
    assert res.bound_hit and res.kept == [] and res.attempts == 3
    assert set(res.rejected) <= {"loop solves in step1", "loop solves in pure"} and sum(res.rejected.values()) == 3

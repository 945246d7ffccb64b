"""The training-free "relaxed" scorer: rankings on tiny tasks whose right answer is known, the
edge cases (no goal, unreachable goal, no actions, cut-short exploration), determinism, speed,
and one MazeNamo dev problem planned end to end with it."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import time
from dataclasses import replace

import pytest

import scorers
from conftest import DATA, MAZE_DOMAIN, REPO, shared_path
from up_llmflax.errors import ScorerError
from scorers.structural import RelaxedScorer
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task import Literal


def maze3():
    return task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")


def doors():
    return task_from_pddl(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")


def corridor_task(tmp_path):
    """A MazeNamo corridor c0..c6 (robot at c0 facing right, goal c6) with a light box on c3,
    the only way through; a dead-end branch d1..d4 hangs below c1 with a light box at its end."""
    cells = [f"c{i}" for i in range(7)] + [f"d{i}" for i in range(1, 5)]
    facts = ["(rAt r c0)", "(handempty)", "(dirIsRight r)"]
    for box, cell in (("block", "c3"), ("far", "d4")):
        facts += [f"(oAt {box} {cell})", f"(isLight {box})", f"(isMoveable {box})", f"(onGround {box})",
                  f"(clear {box})"]
    facts += [f"(posEmpty {c})" for c in cells if c not in ("c3", "d4")]
    for i in range(6):
        facts += [f"(rightTo c{i + 1} c{i})", f"(leftTo c{i} c{i + 1})"]
    chain = ["c1", "d1", "d2", "d3", "d4"]
    for above, below in zip(chain, chain[1:]):
        facts += [f"(downTo {below} {above})", f"(upTo {above} {below})"]
    text = (f"(define (problem corridor) (:domain mazenamo)\n(:objects r - robot {' '.join(cells)} - pos "
            f"block far - obstacle)\n(:init {' '.join(facts)})\n(:goal (rAt r c6)))\n")
    path = tmp_path / "corridor.pddl"
    path.write_text(text)
    return task_from_pddl(MAZE_DOMAIN, path)


def check_range(task, scores):
    assert set(scores) == set(task.objects)
    assert all(isinstance(v, float) and 0.0 <= v <= 1.0 for v in scores.values())


def test_registered_with_the_other_scorers_and_refuses_unknown_options():
    s = scorers.get_scorer("relaxed", gamma=0.8)
    assert isinstance(s, RelaxedScorer) and s.name == "relaxed" and isinstance(s, scorers.Scorer)
    with pytest.raises(ScorerError, match="seed"):
        scorers.get_scorer("relaxed", seed=3)
    assert "relaxed" in scorers.SCORERS
    with pytest.raises(ScorerError, match="gamma"):
        RelaxedScorer(gamma=1.5)
    with pytest.raises(ScorerError, match="max_seconds"):
        RelaxedScorer(max_seconds=0)


def test_the_planner_builds_it_by_name():
    from up_llmflax.planner import LLMFlaxPlanner

    assert LLMFlaxPlanner(scorer="relaxed").scorer_for(maze3()).name == "relaxed"


def test_maze3_goal_objects_first_then_the_blocking_box_then_the_rest():
    t = maze3()
    s = RelaxedScorer().score(t).values
    check_range(t, s)
    assert s["r"] == s["p0"] == 1.0 == max(s.values())
    # o1 blocks p3, the only way up; o2 (heavy, on p4) is off the path
    assert s["o1"] >= 0.81 and s["p3"] >= 0.81 and s["p6"] >= 0.81
    assert s["o1"] > s["o2"]
    assert s["p8"] < s["p3"] and s["p5"] < s["p3"]


def test_a_box_on_the_only_path_beats_a_box_far_away(tmp_path):
    t = corridor_task(tmp_path)
    s = RelaxedScorer().score(t).values
    check_range(t, s)
    assert s["r"] == s["c6"] == 1.0
    assert s["block"] >= 0.81 and all(s[f"c{i}"] >= 0.81 for i in range(7))
    assert s["block"] > s["d1"] > s["d2"] > s["d3"] > s["d4"]
    assert s["far"] < s["d3"] < 0.81
    # the threshold schedule takes the core first, the far end of the branch last
    kept = {o for o, v in s.items() if v >= 0.81}
    assert kept == {"r", "block"} | {f"c{i}" for i in range(7)}


def test_negative_preconditions_equality_constants_and_negative_goals():
    """doors: the red key opens a-b (a negative precondition / goal); blue is broken, c and d
    lead nowhere, the master key is a constant far away."""
    t = doors()
    scorer = RelaxedScorer()
    out = scorer.score(t)
    s = out.values
    check_range(t, s)
    assert s["a"] == s["b"] == 1.0
    assert s["red"] >= 0.81 and s["h"] >= 0.81
    assert s["red"] > s["blue"] and s["red"] > s["master"]
    assert min(s["h"], s["red"]) > max(s["c"], s["d"], s["blue"], s["master"])
    assert out.info["goal_reached"] is True


def test_scores_are_smooth_not_binary_and_rank_goal_objects_highest_on_all_three_domains():
    for dom, prob in [("mazenamo", "dev_15x15_medium/problem_0.pddl"), ("difficultlogistics", "dev/problem_1.pddl"),
                      ("sokomindplus", "dev_15x15/problem_0.pddl")]:
        t = task_from_pddl(shared_path("benchmarks", dom, "domain.pddl"), shared_path("benchmarks", dom, prob))
        scorer = RelaxedScorer()
        out = scorer.score(t)
        s = out.values
        check_range(t, s)
        assert out.info["goal_reached"], (dom, out.info)
        top = max(v for o, v in s.items() if o not in t.goal_objects)
        assert all(s[o] == 1.0 > top for o in t.goal_objects), dom
        assert len({round(v, 9) for v in s.values()}) >= 20, dom
        # Step 1's schedule (0.81, then x0.9) grows the set over several rounds, not all at once
        sizes = [sum(v >= 0.81 * 0.9 ** k for v in s.values()) for k in range(6)]
        assert len(t.goal_objects) < sizes[0] < sizes[1] < sizes[2], (dom, sizes)
        assert sizes[0] < len(t.objects) / 2, (dom, sizes)


def test_deterministic_and_cached():
    t = maze3()
    a, b = RelaxedScorer().score(t).values, RelaxedScorer().score(t).values
    assert a == b and list(a) == list(b)
    s = RelaxedScorer()
    first = s.score(t)
    with pytest.raises(TypeError):
        first.values["r"] = -1.0  # callers cannot spoil the cache
    again = s.score(t)
    assert again.cached and again.values["r"] == 1.0


def test_the_same_scores_whatever_the_hash_seed():
    """Set iteration order changes with PYTHONHASHSEED; the scores must not."""
    code = ("import json, sys; sys.path.insert(0, {repo!r}); from up_llmflax.task.from_pddl import task_from_pddl; "
            "from scorers.structural import RelaxedScorer; "
            "t = task_from_pddl({d!r}, {p!r}); print(json.dumps(dict(RelaxedScorer().score(t).values), sort_keys=True))")
    outs = []
    for seed in ("1", "2"):
        env = {**os.environ, "PYTHONHASHSEED": seed}
        cmd = code.format(repo=str(REPO), d=str(DATA / "doors" / "domain.pddl"), p=str(DATA / "doors" / "problem.pddl"))
        out = subprocess.run([sys.executable, "-c", cmd], env=env, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        outs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    assert outs[0] == outs[1] == RelaxedScorer().score(doors()).values


def test_no_goal_gives_every_object_the_same_score():
    t = replace(maze3(), goal=(), _memo={})
    s = RelaxedScorer().score(t).values
    check_range(t, s)
    assert len(set(s.values())) == 1


def test_an_unreachable_goal_still_scores_every_object():
    # upTo is static and (upTo p0 p8) is false: no plan, relaxed or not
    t = replace(maze3(), goal=(Literal(True, ("upto", "p0", "p8")),), _memo={})
    scorer = RelaxedScorer()
    out = scorer.score(t)
    s = out.values
    check_range(t, s)
    assert out.info["goal_reached"] is False
    assert s["p0"] == s["p8"] == 1.0 == max(s.values())
    assert len(set(s.values())) > 2


def test_a_task_without_actions_or_facts():
    t = replace(maze3(), actions=(), init=frozenset(), _memo={})
    s = RelaxedScorer().score(t).values
    check_range(t, s)
    assert s["r"] == s["p0"] == 1.0 > max(v for o, v in s.items() if o not in ("r", "p0"))


def test_a_cut_short_exploration_warns_and_still_scores_everything(caplog):
    t = task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "dev_15x15_hard", "problem_0.pddl"))
    scorer = RelaxedScorer(max_seconds=1e-9)
    with caplog.at_level(logging.WARNING, logger="scorers.structural"):
        out = scorer.score(t)
        s = out.values
    check_range(t, s)
    assert out.info["complete"] is False and "stopped after" in caplog.text
    assert all(s[o] == 1.0 for o in t.goal_objects)


def test_scoring_a_15x15_maze_is_fast():
    t = task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "dev_15x15_medium", "problem_0.pddl"))
    times = []
    for _ in range(3):
        scorer = RelaxedScorer()  # a fresh scorer: no cached result
        t0 = time.perf_counter()
        scorer.score(t)
        times.append(time.perf_counter() - t0)
    assert len(t.objects) > 350 and sorted(times)[1] < 1.0, times


def test_flax_with_the_relaxed_scorer_solves_a_mazenamo_dev_problem():
    """About a second (Step 1 solves it); 30 s is for correctness on a busy machine, not speed."""
    from up_llmflax.planner import LLMFlaxPlanner
    from up_llmflax.task.validate import check_plan

    t = task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "dev_10x10_medium", "problem_0.pddl"))
    res = LLMFlaxPlanner(config="flax", scorer="relaxed", rules="manual").solve_task(t, timeout=30)
    assert res.status == "solved" and res.plan, res.trace()
    assert check_plan(t, res.plan).valid
    assert res.attempts[0].stage == "scoring" and "relaxed_plan" in res.attempts[0].detail  # accounting in the trace
    assert res.attempts[1].stage == "step1" and res.attempts[1].objects < len(t.objects)

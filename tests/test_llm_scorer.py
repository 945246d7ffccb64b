"""Stage 3: the zero-shot LLM scorer against a fake Ollama server on loopback — both prompt
designs, answer validation, the smooth rank-to-score map, caching, failure, and `config="full"`."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import DATA, MAZE_DOMAIN, shared_path
from up_llmflax.bench.standin_llm import Fault
from up_llmflax.llm import make_backend
from scorers import get_scorer
from scorers.llm import rank_scores
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.planner import LLMFlaxPlanner
from up_llmflax.task.validate import check_plan


@pytest.fixture
def maze3():
    return task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")


def scorer(url, **kw):
    return get_scorer("llm", backend=make_backend("ollama", model="gemma3:12b", url=url, backoff=0.01), **kw)


def test_paper_mode_validates_the_answer(llm_server, maze3):
    answer = {"r": 1, "p0": 0.9, "o1": 1.7, "ghost": 0.5, "p3": "high", "p6": -2}
    fake = llm_server("ollama", [json.dumps(answer)])
    s = scorer(fake.url, mode="paper", fact_cap=10)
    out = s.score(maze3)
    scores, info = out.values, out.info
    assert set(scores) == set(maze3.objects) and all(0.0 <= v <= 1.0 for v in scores.values())
    assert scores["o1"] == 1.0 and scores["p6"] == 0.0 and scores["p0"] == 0.9 and scores["p1"] == 0.1
    assert info["unknown"] == 2 and info["clipped"] == 2 and info["missing"] == len(maze3.objects) - 4
    assert info["facts_shown"] == 10 and info["facts_total"] == len(maze3.init)
    assert "first 10 facts" in fake.requests[0]["messages"][0]["content"]


def test_ranked_mode_gives_a_smooth_distribution(llm_server, maze3):
    fake = llm_server("ollama", [json.dumps({"ranking": ["o1", "p3", "zzz", "p6"]})])
    s = scorer(fake.url)
    out = s.score(maze3)
    scores, info = out.values, out.info
    assert scores["r"] == scores["p0"] == 0.95  # goal objects at the top
    assert 0.95 == scores["o1"] > scores["p3"] > scores["p6"] >= 0.55
    assert all(0.0 < v <= 1.0 for v in scores.values()) and info["unknown"] == 1 and info["scored"] == 3
    assert len(set(scores.values())) >= 4  # not a binary top-K
    assert info["facts_shown"] == info["facts_total"] == len(maze3.init)
    enum = fake.requests[0]["format"]["properties"]["ranking"]["items"]["enum"]
    assert set(enum) == set(maze3.objects)


def test_one_call_per_problem_and_train_is_a_no_op(llm_server, maze3):
    fake = llm_server("ollama", [json.dumps({"ranking": ["o1"]})])
    s = scorer(fake.url)
    first = s.score(maze3)
    again = s.score(maze3)
    assert again.values == first.values and len(fake.requests) == 1 and again.cached and not first.cached
    assert s.train() is None


@pytest.mark.parametrize("script", [[Fault(500, body='{"error": "boom"}')] * 3, ["I rank o1 first."],
                                    [Fault(delay=2.0, body="{}")]])
def test_any_failure_gives_everyone_half(llm_server, maze3, script):
    fake = llm_server("ollama", script)
    s = scorer(fake.url)
    out = s.score(maze3, time_limit=0.5)
    fake.settle()
    scores = out.values
    assert set(scores.values()) == {0.5} and set(scores) == set(maze3.objects) and out.error
    assert out.info["seconds"] < 1.5


MAZE3 = task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")


@settings(max_examples=50, deadline=None)
@given(st.data())
def test_rank_scores_property(data):
    maze3 = MAZE3
    ranked = data.draw(st.lists(st.sampled_from(sorted(maze3.objects)), unique=True, max_size=8))
    scores = rank_scores(maze3, ranked)
    assert set(scores) == set(maze3.objects) and all(0.0 < v <= 1.0 for v in scores.values())
    ranked_only = [scores[o] for o in ranked if o not in maze3.goal_objects]
    assert ranked_only == sorted(ranked_only, reverse=True)
    unranked = [v for o, v in scores.items() if o not in ranked and o not in maze3.goal_objects]
    assert all(v <= 0.5 for v in unranked)


def test_ranked_prompt_fits_every_fact_of_a_15x15_problem_where_the_paper_shows_80(llm_server):
    task = task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "dev_15x15_hard", "problem_0.pddl"))
    fake = llm_server("ollama", [json.dumps({"ranking": []}), json.dumps({})])
    ranked, paper = scorer(fake.url), scorer(fake.url, mode="paper")
    r, p = ranked.score(task).info, paper.score(task).info
    assert len(task.objects) > 240
    assert r["facts_shown"] == r["facts_total"] == len(task.init)
    assert r["prompt_chars"] <= 24000
    assert p["facts_shown"] == 80


def test_full_config_uses_llm_scorer_recovery_and_rules(llm_server):
    """Config full on a 10x10 MazeNamo problem: the LLM ranks all objects but ten (``top_k`` lets it),
    and from an initial threshold below every ranked score Step 1's first set is all of them: predicted
    to take seconds, it cannot finish in Step 1's 0.6 s (2 % of T), so recovery asks the LLM which
    excluded objects block the plan and replans with them; the rules are the LLM-written artifact."""
    task = task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "dev_10x10_medium", "problem_0.pddl"))
    left_out = sorted(o for o in task.objects if o not in task.goal_objects)[-10:]

    def answer(body):
        prompt = body["messages"][0]["content"]
        if "Rank the" in prompt:
            return json.dumps({"ranking": sorted(o for o in task.objects if o not in task.goal_objects
                                                 and o not in left_out)})
        assert "EXCLUDED CANDIDATES" in prompt
        return json.dumps({"objects": body["format"]["properties"]["objects"]["items"]["enum"][:3]})

    fake = llm_server("ollama", default=answer)
    # full_instead_share stays off (the default): with it, a first set of all objects but ten is
    # planned as the full task instead, and recovery, which this test is about, never runs
    planner = LLMFlaxPlanner(config="full", llm={"backend": "ollama", "url": fake.url, "model": "gemma3:12b"},
                             scorer_options={"top_k": 400}, initial_threshold=0.52, step1_fraction=0.02)
    res = planner.solve_task(task, timeout=30)
    trace = res.trace()
    assert res.plan is not None and check_plan(task, res.plan).valid, trace
    # the rules: the LLM-written artifact that config full picks for MazeNamo
    assert res.rules.endswith("paper-gemma3-12b.json"), res.rules
    # the llm scorer ran: a scoring attempt that waited for the model
    scoring = res.attempts[0]
    assert res.scorer == "llm" and scoring.stage == "scoring" and scoring.status == "scored", trace
    assert "mode=ranked" in scoring.detail and f"scored={len(task.objects) - len(task.goal_objects) - 10}" \
        in scoring.detail and scoring.llm_seconds > 0, trace
    # Step 1 did not finish its set, so recovery asked the model and replanned with its answer
    step1 = [a for a in res.attempts if a.stage == "step1"]
    assert step1 and step1[-1].status in ("skipped", "timeout") and step1[-1].objects == len(task.objects) - 10, trace
    recovery = [a for a in res.attempts if a.stage == "recovery"]
    assert [a.status for a in recovery[:1]] == ["advised"] and "3 object(s) proposed" in recovery[0].detail, trace
    assert len(recovery) == 2 and recovery[1].objects == len(task.objects) - 10 + 3, trace  # the replan
    # the replan takes seconds: where it ends in time the plan is its own, where it does not Step 2
    # goes on with the artifact's relaxation rules (which of the two happens is the machine's speed)
    if recovery[1].status == "solved":
        assert res.stage == "recovery", trace
    else:
        assert any(a.stage == "step2" and "relaxed away" in a.detail for a in res.attempts), trace
    assert [b["messages"][0]["content"].startswith("A planner will keep") for b in fake.requests] == [True, False]


def test_llm_scorer_needs_a_backend():
    from up_llmflax.errors import ScorerError

    with pytest.raises(ScorerError, match="needs an LLM"):
        get_scorer("llm")
    with pytest.raises(ScorerError, match="mode must be one of"):
        get_scorer("llm", backend=object(), mode="vibes")


def test_scoring_shows_in_the_trace_with_its_latency(llm_server, maze3):
    fake = llm_server("ollama", [json.dumps({"ranking": ["p6", "p3", "o1"]})])
    # maze3 is tiny: without full_first_seconds=0 the cheap full-task try solves it before any step needs
    # scores, and scoring is lazy
    planner = LLMFlaxPlanner(rules="manual", scorer="llm", full_first_seconds=0,
                             llm={"backend": "ollama", "url": fake.url, "model": "gemma3:12b"})
    res = planner.solve_task(maze3, timeout=20)
    first = res.attempts[0]
    assert first.stage == "scoring" and first.status == "scored" and "mode=ranked" in first.detail
    assert "scoring_seconds" in res.to_up_metrics() and res.plan is not None

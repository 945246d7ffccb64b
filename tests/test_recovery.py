"""Stage 2 recovery: the budget policy (gate, replan cap, Step 2 guarantee) with a scripted
planner on a fake clock and a fake model whose latency moves that clock; then the wiring end to
end through the planner with a fake Ollama server on loopback and real Fast Downward."""

from __future__ import annotations

import json

import pytest

from conftest import DATA, MAZE_DOMAIN, REPO, FakeClock, FirstCallTimesOut
from up_llmflax.bench.standin_llm import Fault
from up_llmflax.errors import LLMTimeout
from up_llmflax.llm import LLMReply
from up_llmflax.planners import fast_downward as fd
from up_llmflax.errors import ConfigError
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.loop import Budget, configuration, run_loop
from up_llmflax.planners import PlanOutcome
from up_llmflax.results import Status
from up_llmflax.planner import LLMFlaxPlanner
from up_llmflax.recovery import Recovery, RecoveryPolicy
from up_llmflax.rules import load_rules
from up_llmflax.task.validate import check_plan

RULES = load_rules(REPO / "domains" / "mazenamo" / "rules" / "manual.json")
NEEDED = {"r", "o1", "p6", "p3", "p0"}  # the objects of tests/data/maze3/plan.txt


#: maze3 is tiny, so our loop would plan on the full task first; these tests look at Steps 1-2
STEPS = Budget(full_first_seconds=0)
#: the budget designs are the paper's, measured on its loop: Step 1's calls get all of T/6
PAPER = "paper"


def known_plan():
    return fd.parse_plan((DATA / "maze3" / "plan.txt").read_text())


class ByObjects:
    """A scripted Fast Downward: times out on sets without o1 (as FD does on a pruned task it
    cannot finish), finds the known plan when every needed object is there."""

    name = "scripted"

    def __init__(self, clock, everything):
        self.clock, self.everything = clock, everything
        self.calls: list[tuple[frozenset, float, float]] = []

    def solve(self, task, time_limit):
        objs = set(task.objects) - task.constants
        self.calls.append((frozenset(objs), self.clock.now, time_limit))
        if NEEDED <= objs and objs != self.everything:
            self.clock.now += 0.5
            return PlanOutcome(Status.SOLVED, known_plan(), 0.5, 0, "")
        self.clock.now += time_limit
        return PlanOutcome(Status.TIMEOUT, None, time_limit, None, "")


class FakeModel:
    """A model whose latency advances the fake clock; a call longer than its timeout times out."""

    name, model, timeout = "fake", "fake", 60.0

    def __init__(self, clock, latency, answer):
        self.clock, self.latency, self.answer = clock, latency, answer
        self.timeouts: list[float | None] = []

    def chat_json(self, messages, *, schema=None, timeout=None, max_tokens=None):
        self.timeouts.append(timeout)
        self.prompt = messages[0].content
        if timeout is not None and self.latency > timeout:
            self.clock.now += timeout
            raise LLMTimeout(f"no answer within {timeout:.1f}s", backend="fake")
        self.clock.now += self.latency
        return self.answer, None, LLMReply(json.dumps(self.answer), "fake", "fake", self.latency)


@pytest.fixture
def maze3():
    return task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")


def scores_for(task):
    s = dict.fromkeys(task.objects, 0.1)
    s.update(p6=0.9, p3=0.9)  # Step 1's first set: goal objects + p6, p3 -- without the box o1
    return s


def run(maze3, timeout, model, design="gated", **policy):
    clock = model.clock
    planner = ByObjects(clock, frozenset(maze3.objects))
    rec = Recovery(lambda: model, RecoveryPolicy(design=design, **policy))
    steps = configuration(PAPER, Budget(), rec)
    res = run_loop(maze3, config=PAPER, scores=scores_for(maze3), rules=RULES, planner=planner, timeout=timeout,
                   steps=steps, clock=clock)
    return res, planner


def step2_limits(res, planner):
    """Time limits Fast Downward got in Step 2 (one per call)."""
    stages = [a.stage for a in res.attempts if a.kept is not None]  # the attempts that called the planner
    assert len(stages) == len(planner.calls)
    return [limit for (objs, start, limit), stage in zip(planner.calls, stages) if stage == "step2"]


def test_gate_skips_the_call_when_the_budget_is_tight(maze3):
    model = FakeModel(FakeClock(), 1.0, {"objects": ["o1"]})
    res, _ = run(maze3, 30.0, model)  # Step 1 ends at 5 s; 10 s before the Step 2 deadline < 11 s
    rec = [a for a in res.attempts if a.stage == "recovery"]
    assert rec[0].status == "skipped" and "< t_llm + t_replan_min + t_step2_min = 11.0s" in rec[0].detail
    assert model.timeouts == []


def test_helpful_answer_gives_a_validated_plan_from_the_recovery_replan(maze3):
    model = FakeModel(FakeClock(), 2.0, {"objects": ["o1", "ghost", "p0"]})  # ghost: unknown; p0: already kept
    res, planner = run(maze3, 40.0, model)
    assert res.status == Status.SOLVED and res.stage == "recovery"
    assert check_plan(maze3, res.plan).valid
    advised = next(a for a in res.attempts if a.stage == "recovery" and a.status == "advised")
    assert "1 object(s) proposed, 2 unknown or not excluded dropped" in advised.detail and "o1" in advised.detail
    assert model.timeouts == [5.0]  # the call's hard timeout is the reserved latency
    replan = planner.calls[-1]
    assert "o1" in replan[0] and replan[2] <= 0.15 * 40.0 + 1e-9  # capped at 15 % of T
    assert "EXCLUDED CANDIDATES" in model.prompt and "o1" in model.prompt and "GOAL: rat r p0" in model.prompt


def test_unhelpful_answer_falls_through_to_step2_unchanged(maze3):
    model = FakeModel(FakeClock(), 1.0, {"objects": ["o2"]})
    res, planner = run(maze3, 40.0, model)
    stages = [a.stage for a in res.attempts]
    assert "recovery" in stages and "step2" in stages
    first_step2 = stages.index("step2")
    # Step 2 relaxes the full task (the light box o1 relaxed away), as without recovery
    assert res.attempts[first_step2].objects == len(maze3.objects) - 1


@pytest.mark.parametrize("answer,status", [({"objects": []}, "no-advice"), ({"reply": "no idea"}, "llm-failed"),
                                           (["o1x"], "no-advice")])
def test_garbage_or_empty_answers_are_recorded_and_skipped(maze3, answer, status):
    model = FakeModel(FakeClock(), 1.0, answer)
    res, _ = run(maze3, 40.0, model)
    rec = [a for a in res.attempts if a.stage == "recovery"]
    assert rec[0].status == status


def test_slow_model_never_starves_step2_under_the_gated_policy(maze3):
    model = FakeModel(FakeClock(), 12.0, {"objects": ["o2"]})  # far slower than the 5 s reserved for it
    res, planner = run(maze3, 40.0, model)
    rec = next(a for a in res.attempts if a.stage == "recovery")
    assert rec.status == "llm-failed" and "no answer within 5.0s" in rec.detail
    limits = step2_limits(res, planner)
    assert limits and limits[0] >= 5.0 - 1e-9


# Step 1 times out at T/6 = 6.7 s; the Step 2 deadline is T/2 = 20 s.  shared: the answer comes at
# 19.5 s, too late to replan, so Step 2 gets the 0.5 s left; capped: the answer comes at 10.7 s, the
# replan takes its 15 % of T (6 s), so Step 2 gets 3.3 s
@pytest.mark.parametrize("design,latency", [("shared", 12.8), ("capped", 4.0)])
def test_the_papers_unsafe_designs_do_starve_step2(maze3, design, latency):
    model = FakeModel(FakeClock(), latency, {"objects": ["o2"]})
    res, planner = run(maze3, 40.0, model, design=design)
    limits = step2_limits(res, planner)
    assert limits, res.trace()  # Step 2 ran ...
    assert limits[0] < 5.0, res.trace()  # ... with less than the gated policy guarantees
    gated, gated_planner = run(maze3, 40.0, FakeModel(FakeClock(), latency, {"objects": ["o2"]}))
    assert step2_limits(gated, gated_planner)[0] >= 5.0 - 1e-9  # the same model under the gate


def test_step2_keeps_its_minimum_even_past_its_deadline(maze3):
    # the replan ends right at deadline - t_step2_min; a late clock still leaves Step 2 its 5 s
    model = FakeModel(FakeClock(), 4.9, {"objects": ["o2"]})
    res, planner = run(maze3, 40.0, model)
    assert step2_limits(res, planner)[0] >= 5.0 - 1e-9


def test_no_recovery_when_step1_did_not_time_out(maze3):
    clock = FakeClock()
    model = FakeModel(clock, 1.0, {"objects": ["o1"]})
    s = {o: 0.9 if o in NEEDED else 0.1 for o in maze3.objects}
    planner = ByObjects(clock, frozenset())  # every set with the needed objects solves at once
    res = run_loop(maze3, config=PAPER, scores=s, rules=RULES, planner=planner, timeout=40.0, clock=clock,
                   steps=configuration(PAPER, Budget(), Recovery(lambda: model)))
    assert res.stage == "step1" and model.timeouts == []


def test_policy_and_parameters_are_checked():
    with pytest.raises(ConfigError, match="unknown design"):
        RecoveryPolicy(design="hopeful")
    with pytest.raises(ConfigError, match="recovery: expected True, False or one of"):
        LLMFlaxPlanner(recovery="maybe")
    with pytest.raises(ConfigError, match="needs config 'flax', 'full' or 'paper'"):
        LLMFlaxPlanner(config="ploi", recovery=True)
    with pytest.raises(ConfigError, match="llm: expected a dict"):
        LLMFlaxPlanner(llm="ollama")
    assert LLMFlaxPlanner(config="full").recovery_policy.design == "gated"
    assert LLMFlaxPlanner().recovery_policy is None


# ----------------------------------------------------------------------------- end to end over HTTP
def planner_with(fake_url, **params):
    p = LLMFlaxPlanner(config="flax", rules="manual", scorer="uniform", recovery=True, full_first_seconds=0,
                       llm={"backend": "ollama", "model": "gemma3:12b", "url": fake_url, "backoff": 0.01}, **params)
    p.subtask_planner = FirstCallTimesOut()
    return p


def test_recovery_over_http_with_real_fast_downward(llm_server, maze3):
    fake = llm_server("ollama", [json.dumps({"objects": ["o1", "p3", "p6"]})])
    res = planner_with(fake.url).solve_task(maze3, timeout=40)
    assert res.status == Status.SOLVED and res.stage == "recovery" and check_plan(maze3, res.plan).valid
    body = fake.requests[0]
    assert body["format"]["properties"]["objects"]["items"]["enum"]  # names constrained to the candidates


@pytest.mark.parametrize("fault,status", [(Fault(delay=3.0, body="{}"), "llm-failed"),
                                          (Fault(200, body="<html>oops</html>", content_type="text/html"), "llm-failed"),
                                          ("I think the box.", "llm-failed")])
def test_slow_or_broken_server_over_http_falls_through_and_still_solves(llm_server, maze3, fault, status):
    fake = llm_server("ollama", [fault])
    res = planner_with(fake.url, recovery_t_llm=1.0).solve_task(maze3, timeout=40)
    fake.settle()
    rec = next(a for a in res.attempts if a.stage == "recovery")
    assert rec.status == status and rec.seconds < 2.5
    assert res.status == Status.SOLVED and res.stage != "recovery" and check_plan(maze3, res.plan).valid


def test_server_down_falls_through(maze3):
    from test_llm_backends import closed_port_url

    res = planner_with(closed_port_url()).solve_task(maze3, timeout=40)
    rec = next(a for a in res.attempts if a.stage == "recovery")
    assert rec.status == "llm-failed" and "cannot connect" in rec.detail
    assert res.status == Status.SOLVED


def test_bad_llm_backend_is_a_config_error():
    with pytest.raises(ConfigError, match="llm.backend: unknown backend 'gpt'"):
        LLMFlaxPlanner(llm={"backend": "gpt"})


# ----------------------------------------------------------------------------- diagnosis (no model)
def run_diagnosis(maze3, timeout, **policy):
    from up_llmflax.recovery import DiagnosisRecovery

    clock = FakeClock()
    planner = ByObjects(clock, frozenset(maze3.objects))
    rec = DiagnosisRecovery(None, RecoveryPolicy(design="diagnosis", **policy))
    res = run_loop(maze3, config=PAPER, scores=scores_for(maze3), rules=RULES, planner=planner, timeout=timeout,
                   steps=configuration(PAPER, Budget(), rec), clock=clock)
    return res, planner


def test_diagnosis_adds_what_a_relaxed_plan_of_the_full_task_needs_and_replans(maze3):
    res, planner = run_diagnosis(maze3, 40.0)
    assert res.status == Status.SOLVED and res.stage == "recovery", res.trace()
    assert check_plan(maze3, res.plan).valid
    advised = [a for a in res.attempts if a.stage == "recovery" and a.status == Status.ADVISED]
    assert len(advised) == 1 and "o1" in advised[0].detail and advised[0].llm_seconds == 0, res.trace()
    replan = [a for a in res.attempts if a.stage == "recovery" and a.kept is not None]
    assert len(replan) == 1 and NEEDED <= replan[0].kept < frozenset(maze3.objects)
    # the box Step 1 lacked was found by the relaxation, not by a model: without it the set's own
    # relaxation cannot reach the goal (the robot has to push it out of its way)
    assert advised[0].detail.endswith("the set's relaxation cannot reach the goal without them: o1")


def test_diagnosis_keeps_step2_its_guaranteed_time(maze3):
    # T = 12 s: Step 1 times out at T/6 = 2 s, Step 2's deadline is 6 s: 4 s < t_replan_min + t_step2_min
    res, planner = run_diagnosis(maze3, 12.0)
    rec = [a for a in res.attempts if a.stage == "recovery"]
    assert [a.status for a in rec] == [Status.SKIPPED] and "t_replan_min + t_step2_min" in rec[0].detail
    assert step2_limits(res, planner)[0] >= 5.0 - 1e-9


def test_diagnosis_needs_no_llm_through_the_planner():
    planner = LLMFlaxPlanner(recovery="diagnosis", rules="manual")  # no llm given, no server asked
    task = task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    res = planner.solve_task(task, timeout=20)
    assert res.plan is not None and check_plan(task, res.plan).valid

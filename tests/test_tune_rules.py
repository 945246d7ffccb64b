"""Rule tuning by ablation (rulegen.tune, tools/tune_rules): the pure decision rule on made-up
measurements, the driver with a scripted planner on a fake clock, and one real CLI run."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from conftest import FakeClock, DATA, MAZE_DOMAIN, REPO
from up_llmflax.errors import RuleGenError
from rulegen.tune import (BASELINE, Run, TuneError, Variant, apply_decisions, decide, interleaved,
                          resolve_rules, sample_problems, tune, variants)
from up_llmflax.planners import fast_downward as fd
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.results import Attempt, PlanningResult, Status
from up_llmflax.rules import load_rules, save_artifact

PAPER_GEMMA = REPO / "domains" / "mazenamo" / "rules" / "paper-gemma3-12b.json"
MAZE3 = DATA / "maze3" / "problem.pddl"


@pytest.fixture(scope="module")
def rules():
    return load_rules(PAPER_GEMMA)


def runs_for(table: dict[str, list[tuple[bool, float, int | None]]]) -> list[Run]:
    """``{variant: [(solved, seconds, step3 objects), ...per problem]}`` -> runs."""
    out = []
    for v, cells in table.items():
        for i, (ok, secs, step3) in enumerate(cells):
            out.append(Run(v, f"p{i}", ok, secs, Status.SOLVED if ok else Status.TIMEOUT, "step3",
                           {"step3": step3} if step3 is not None else {}))
    return out


def by_rule(decisions):
    return {d.variant: d for d in decisions}


def test_variants_remove_one_rule_each(rules):
    vl = variants(rules)
    assert [v.name for v in vl][:3] == [BASELINE, "relaxation[0].rule0", "complementary.upon"]
    assert len(vl) == 1 + 1 + 7
    upto = next(v for v in vl if v.name == "complementary.upto")
    assert [r.predicate for r in upto.rules.complementary] == ["upon", "oat", "rat", "downto", "leftto", "rightto"]
    assert upto.rules.relaxation == rules.relaxation
    assert interleaved(["a", "b", "c"], 1) == ["b", "c", "a"] and interleaved(["a", "b", "c"], 3) == ["a", "b", "c"]


def test_objects_per_stage_takes_the_last_attempt():
    res = PlanningResult(Status.SOLVED, None, "step3", (Attempt("step1", 12, Status.UNSOLVABLE_INCOMPLETE, 0.1),
                                                       Attempt("step1", 40, Status.TIMEOUT, 1.0),
                                                       Attempt("step3", 47, Status.SOLVED, 0.2)), 1.3, 236)
    assert res.last_objects() == {"step1": 40, "step3": 47}


def test_time_only_rule_dropped_sr_rule_kept_ties_kept(rules):
    vl = variants(rules)
    base = [(True, 10.0, 60), (True, 8.0, 50), (False, 30.0, None)]
    table = {v.name: base for v in vl}
    table["complementary.upto"] = [(True, 6.0, 60), (True, 5.0, 50), (False, 30.0, None)]    # only costs time
    table["complementary.oat"] = [(True, 9.0, 60), (False, 30.0, None), (False, 30.0, None)]  # SR drops
    table["complementary.rat"] = [(True, 10.2, 60), (True, 7.9, 50), (False, 30.0, None)]    # tie (within 5 %)
    table["complementary.upon"] = [(True, 10.1, 40), (True, 8.0, 30), (False, 30.0, None)]   # same time, fewer objects
    table["complementary.leftto"] = [(True, 14.0, 60), (True, 12.0, 50), (True, 20.0, 70)]   # slower, but solves more
    d = by_rule(decide(runs_for(table), vl, min_gain=0.05))
    assert d["complementary.upto"].action == "drop" and d["complementary.upto"].gain == pytest.approx(1 - 11 / 18)
    assert "at least 5%" in d["complementary.upto"].reason
    assert d["complementary.oat"].action == "keep" and "success rate" in d["complementary.oat"].reason
    assert d["complementary.rat"].action == "keep" and d["complementary.rat"].reason.startswith("tie")
    assert d["complementary.upon"].action == "drop" and "fewer objects kept in Step 3" in d["complementary.upon"].reason
    assert d["complementary.leftto"].action == "keep" and "slower" in d["complementary.leftto"].reason
    assert d["complementary.downto"].action == "keep"  # identical numbers: a tie
    tuned = apply_decisions(rules, decide(runs_for(table), vl))
    assert [r.predicate for r in tuned.complementary] == ["oat", "rat", "downto", "leftto", "rightto"]


def test_last_relaxation_rule_of_a_level_is_kept_and_said_so(rules):
    vl = variants(rules)
    table = {v.name: [(True, 10.0, 50)] for v in vl}
    table["relaxation[0].rule0"] = [(True, 2.0, 50)]
    d = by_rule(decide(runs_for(table), vl))["relaxation[0].rule0"]
    assert d.action == "keep" and "last relaxation rule of level 0" in d.reason and d.gain == pytest.approx(0.8)


def test_of_two_rules_in_a_level_the_better_candidate_goes(rules):
    r0 = rules.relaxation[0][0]
    from dataclasses import replace

    two = replace(rules, relaxation=((r0, replace(r0, name="rule1", add_effects=())),))
    vl = variants(two)
    table = {v.name: [(True, 10.0, 50)] for v in vl}
    table["relaxation[0].rule0"] = [(True, 8.0, 50)]
    table["relaxation[0].rule1"] = [(True, 5.0, 50)]
    d = by_rule(decide(runs_for(table), vl))
    assert d["relaxation[0].rule1"].action == "drop"
    assert d["relaxation[0].rule0"].action == "keep" and "last relaxation rule" in d["relaxation[0].rule0"].reason


def test_no_common_solved_problem_and_noise_floor_keep(rules):
    vl = variants(rules)
    table = {v.name: [(False, 30.0, None), (True, 0.20, 9)] for v in vl}
    table[BASELINE] = [(False, 30.0, None), (False, 30.0, None)]
    d = by_rule(decide(runs_for(table), vl))
    assert all(x.action == "keep" and "no evidence" in x.reason for x in d.values())
    table = {v.name: [(True, 0.20, 9)] for v in vl}
    table["complementary.upto"] = [(True, 0.15, 9)]  # 25 % faster, but 0.05 s: noise on a tiny problem
    assert by_rule(decide(runs_for(table), vl, min_seconds=0.1))["complementary.upto"].action == "keep"
    assert by_rule(decide(runs_for(table), vl, min_seconds=0.0))["complementary.upto"].action == "drop"
    with pytest.raises(RuleGenError):
        decide([r for r in runs_for(table) if r.variant != BASELINE], vl)


class ScriptedFlax:
    """Stands in for LLMFlaxPlanner: cost and success depend on which rules it was given."""

    def __init__(self, rules, clock, plan):
        self.rules, self.clock, self.plan = rules, clock, plan

    def solve_task(self, task, timeout=None):
        preds = {r.predicate for r in self.rules.complementary}
        if "oat" not in preds:  # the rule that matters: without it the problem is not solved
            self.clock.now += timeout
            return PlanningResult(Status.TIMEOUT, None, None, (Attempt("step3", 5, Status.TIMEOUT, timeout),), timeout,
                                  20)
        secs = 1.0 + 2.0 * ("upto" in preds)  # upto only costs time
        self.clock.now += secs
        return PlanningResult(Status.SOLVED, self.plan, "step3",
                              (Attempt("step1", 3, Status.UNSOLVABLE_INCOMPLETE, 0.1),
                               Attempt("step3", 12, Status.SOLVED, secs)), secs, 20)


def test_tune_end_to_end_with_a_scripted_planner(rules, tmp_path):
    task = task_from_pddl(MAZE_DOMAIN, MAZE3)
    plan = fd.parse_plan((DATA / "maze3" / "plan.txt").read_text())
    clock = FakeClock()
    out = tune(rules, [("a.pddl", task), ("b.pddl", task)], timeout=5.0, scorer="uniform", min_gain=0.05,
               source="shipped:paper-gemma3-12b", make_planner=lambda rs: ScriptedFlax(rs, clock, plan),
               confirm=True, clock=clock)
    d = by_rule(out.decisions)
    assert d["complementary.upto"].action == "drop"
    assert d["complementary.oat"].action == "keep" and d["complementary.oat"].solved_without == 0
    assert all(x.action == "keep" for k, x in d.items() if k != "complementary.upto")
    assert [r.predicate for r in out.tuned.complementary] == ["upon", "oat", "rat", "downto", "leftto", "rightto"]
    assert len(out.runs) == 9 * 2 and out.tuning["confirmation"]["tuned"]["solved"] == 2
    # the artifact loads, passes validate_rules, and carries the evidence
    path = tmp_path / "tuned.json"
    save_artifact(out.tuned, path)
    back = load_rules(path)
    prov = back.provenance
    assert prov["method"] == "tuned" and prov["author"] == "llmflax rules tune"
    assert prov["source"] == "shipped:paper-gemma3-12b" and "complementary.upto" in prov["notes"]
    t = prov["tuning"]
    assert t["problems"] == ["a.pddl", "b.pddl"] and t["timeout"] == 5.0 and t["scorer"] == "uniform"
    assert t["variants"][BASELINE]["median_seconds"] == 3.0 and t["variants"]["complementary.upto"]["median_seconds"] == 1.0
    assert t["variants"]["complementary.oat"]["success_rate"] == 0.0
    assert {x["variant"]: x["action"] for x in t["decisions"]}["complementary.upto"] == "drop"
    assert len(t["runs"]) == 18 and prov["original_provenance"]["method"] == "transcribed"
    check = subprocess.run([sys.executable, str(REPO / "tools" / "validate_rules"), "--domain", str(MAZE_DOMAIN),
                            str(path)], capture_output=True, text=True, cwd=REPO)
    assert check.returncode == 0, check.stdout + check.stderr
    assert "| complementary.upto | **drop**" in out.report and "| a | b |" in out.report


def test_inputs_are_checked(tmp_path):
    rs, source = resolve_rules("paper-gemma3-12b", MAZE_DOMAIN)
    assert source == "shipped:paper-gemma3-12b" and len(rs.complementary) == 7
    with pytest.raises(TuneError, match="shipped tags"):
        resolve_rules("no-such-tag", MAZE_DOMAIN)
    assert sample_problems([str(DATA / "maze3")], MAZE_DOMAIN) == [MAZE3]
    with pytest.raises(TuneError):
        sample_problems([str(tmp_path / "missing")], MAZE_DOMAIN)
    assert issubclass(TuneError, RuleGenError) and Variant(BASELINE, rs).kind == BASELINE


def test_cli_on_a_tiny_problem(tmp_path):
    out, report = tmp_path / "tuned.json", tmp_path / "report.md"
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "tune_rules"), "paper-gemma3-12b", "--domain",
                           str(MAZE_DOMAIN), str(DATA / "maze3"), "--timeout", "5", "--config-scorer", "uniform",
                           "-o", str(out), "--report", str(report)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    tuned = load_rules(out)
    t = tuned.provenance["tuning"]
    # 1 relaxation + 7 complementary rules, and the four directions as one group
    assert t["variants"][BASELINE]["solved"] == 1 and len(t["decisions"]) == 9 and len(t["runs"]) == 10
    assert t["groups"] == [["upto", "downto", "leftto", "rightto"]]
    assert tuned.relaxation  # the only relaxation rule is never dropped
    assert "## Decisions" in report.read_text() and "wrote" in proc.stdout
    data = json.loads(out.read_text())
    assert data["provenance"]["method"] == "tuned"
    bad = subprocess.run([sys.executable, str(REPO / "tools" / "tune_rules"), "nope", "--domain", str(MAZE_DOMAIN),
                          str(MAZE3)], capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert bad.returncode == 1 and "nope" in bad.stderr


def test_mirror_rules_are_ablated_as_a_group(rules):
    from rulegen.tune import structure_groups

    groups = structure_groups(rules, MAZE_DOMAIN)
    assert groups == [["upto", "downto", "leftto", "rightto"]]  # static pos x pos relations
    vl = variants(rules, groups)
    group = vl[-1]
    assert group.name == "group.upto+downto+leftto+rightto" and group.kind == "group"
    assert [r.predicate for r in group.rules.complementary] == ["upon", "oat", "rat"]
    base = [(True, 10.0, 70), (True, 8.0, 60)]
    table = {v.name: base for v in vl}  # each direction alone: a tie (its mirror stands in for it)
    table[group.name] = [(True, 10.0, 33), (True, 8.0, 30)]  # together: same time, far fewer objects
    d = by_rule(decide(runs_for(table), vl, min_gain=0.05))
    assert d[group.name].action == "drop" and d["complementary.upto"].action == "keep"
    tuned = apply_decisions(rules, list(d.values()))
    assert [r.predicate for r in tuned.complementary] == ["upon", "oat", "rat"]

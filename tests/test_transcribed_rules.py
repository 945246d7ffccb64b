"""The paper's reported model outputs, transcribed as artifacts: honest labels, they load, they plan."""

from __future__ import annotations

import pytest

from conftest import MAZE_DOMAIN, REPO, up_problem, up_validate
from up_llmflax.rules import load_rules
from up_llmflax.shipped import artifacts_for
from up_llmflax.task import predicates_fingerprint

RULES = REPO / "domains" / "mazenamo" / "rules"
TAGS = ["paper-gemma3-12b", "paper-gemma3-12b-3comp", "paper-qwen2.5-14b", "paper-llama3.1-8b", "paper-mistral-7b"]


def manual():
    return load_rules(RULES / "manual.json")


@pytest.mark.parametrize("tag", TAGS)
def test_transcriptions_are_labelled_as_such(tag):
    rules = load_rules(RULES / f"{tag}.json")
    prov = rules.provenance
    assert prov["method"] == "transcribed" and "as reported in the LLM-Flax paper" in prov["author"]
    assert "not a run of the model" in prov["notes"] and "Reconstructed" in prov["notes"]


def test_gemma_matches_the_papers_description():
    g = load_rules(RULES / "paper-gemma3-12b.json")
    assert [r.content_key() for r in g.relaxation[0]] == [manual().relaxation[0][0].content_key()]
    assert {r.predicate for r in g.complementary} == {"upon", "oat", "rat", "upto", "downto", "leftto", "rightto"}
    oat = next(r for r in g.complementary if r.predicate == "oat")
    assert oat == manual().complementary[0]


def test_gemma_three_rule_variant_and_the_papers_contradiction_are_said():
    seven = load_rules(RULES / "paper-gemma3-12b.json")
    three = load_rules(RULES / "paper-gemma3-12b-3comp.json")
    assert {r.predicate for r in three.complementary} == {"upon", "oat", "rat"}
    assert [r.content_key() for r in three.relaxation[0]] == [r.content_key() for r in seven.relaxation[0]]
    for rules in (seven, three):
        assert "contradicts itself" in rules.provenance["notes"] and "3 complementary" in rules.provenance["notes"]


def test_qwen_adds_clear_and_keeps_three_spatial_rules():
    q = load_rules(RULES / "paper-qwen2.5-14b.json")
    assert dict(q.relaxation[0][0].precond) == {"islight": (0,), "clear": (0,)}
    assert {r.predicate for r in q.complementary} == {"rat", "oat", "upon"}


def test_mistral_reconstruction_removes_heavy_boxes_too():
    """The paper prints no Mistral rule; it says in one sentence that its rules "remove heavy
    obstacles as well as light ones".  The artifact is our reconstruction of that sentence, and
    says so; this pins the reconstruction, not a rule of the paper."""
    m = load_rules(RULES / "paper-mistral-7b.json")
    assert "Reconstructed: rule0 is the manual light-box rule and rule1 removes heavy boxes" in m.provenance["notes"]
    assert {p for r in m.relaxation[0] for p, _ in r.precond} == {"islight", "isheavy"}


@pytest.mark.parametrize("tag", TAGS)
def test_transcribed_rules_plan_through_the_engine(tag):
    from unified_planning.shortcuts import OneshotPlanner

    import up_llmflax  # noqa: F401

    problem = up_problem(MAZE_DOMAIN, REPO / "domains" / "mazenamo" / "problems" / "10x10_easy_problem_0.pddl")
    with OneshotPlanner(name="llmflax", params={"rules": tag}) as planner:
        result = planner.solve(problem, timeout=20)
    assert result.plan is not None and up_validate(problem, result.plan)


def test_manual_stays_the_default_choice():
    arts = artifacts_for(manual().fingerprint)
    assert arts[0].tag == "manual" and set(TAGS) <= {a.tag for a in arts}
    assert manual().fingerprint == predicates_fingerprint(manual().predicates.items())

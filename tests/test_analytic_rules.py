"""Rule synthesis from action schemas (``gen_rules --backend analytic``) and the rule critic."""

from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import DATA, MAZE_DOMAIN, REPO, up_problem, up_validate
from rulegen.analytic import critique, static_predicates, synthesize
from up_llmflax.from_pddl import domain_task
from up_llmflax.rules import ComplementaryRule, RelaxationRule, RuleSet, load_rules

TINY = """(define (domain crates)
  (:requirements :strips :typing :negative-preconditions)
  (:types cell crate)
  (:predicates (at ?c - crate ?x - cell) (free ?x - cell) (light ?c - crate) (adj ?x - cell ?y - cell)
               (robot-at ?x - cell) (locked ?x - cell) (switch ?x - cell ?y - cell))
  (:action move :parameters (?x - cell ?y - cell)
    :precondition (and (robot-at ?x) (adj ?x ?y) (free ?y) (not (locked ?y)))
    :effect (and (robot-at ?y) (not (robot-at ?x))))
  (:action lift :parameters (?c - crate ?x - cell ?y - cell)
    :precondition (and (robot-at ?x) (adj ?x ?y) (at ?c ?y) (light ?c))
    :effect (and (not (at ?c ?y)) (free ?y)))
  (:action unlock :parameters (?x - cell ?y - cell)
    :precondition (and (robot-at ?x) (switch ?x ?y))
    :effect (not (locked ?y))))
"""


@pytest.fixture
def tiny(tmp_path):
    p = tmp_path / "crates.pddl"
    p.write_text(TINY)
    return p


def test_tiny_domain_gives_the_known_rules(tiny):
    rules, why = synthesize(tiny)
    assert static_predicates(domain_task(tiny)) == {"adj", "light", "switch"}
    level0 = {r.content_key() for r in rules.relaxation[0]}
    lift = RelaxationRule("x", (("light", (0,)),), (("at", (0, 1)),), (0,), (("light", (0,)), ("at", (0, 1))),
                          (("free", (1,)),))
    unlock = RelaxationRule("x", (("locked", (0,)),), (), (), (("locked", (0,)),), ())
    assert level0 == {lift.content_key(), unlock.content_key()} and len(rules.relaxation) == 1
    comp = {r.predicate: r.pairs for r in rules.complementary}
    # no static adj; the switch that clears a lock comes along with it
    assert comp == {"at": (((0,), (1,)), ((1,), (0,))), "locked": (((0,), (0,)),),
                    "switch": (((0,), (1,)), ((1,), (0,)))}
    assert any("blocker" in w for w in why) and rules.provenance["method"] == "analytic"


def test_mazenamo_recovers_the_hand_written_levels():
    rules, _ = synthesize(MAZE_DOMAIN)
    manual = load_rules(REPO / "domains" / "mazenamo" / "rules" / "manual.json")
    light = next(r for r in rules.relaxation[0] if dict(r.pre_compute) == {"oat": (0, 1)})
    # the manual rule plus the implied ismoveable (every light box is moveable)
    assert dict(light.precond) == {"islight": (0,), "ismoveable": (0,)}
    assert light.add_effects == manual.relaxation[0][0].add_effects and light.delete_objects == (0,)
    assert [dict(r.precond) for r in rules.relaxation[1]] == [dict(manual.relaxation[1][0].precond)]
    preds = {r.predicate for r in rules.complementary}
    assert "oat" in preds and not preds & {"upto", "downto", "leftto", "rightto"}


def test_difficultlogistics_recovers_the_hand_written_complementary_set():
    d = REPO / "domains" / "difficultlogistics"
    rules, _ = synthesize(d / "domain.pddl")
    manual = load_rules(d / "rules" / "manual.json")
    assert set(rules.complementary) == set(manual.complementary)
    # one level, as the hand-written one: unlock every location, take the packages away
    assert len(rules.relaxation) == 1
    assert {tuple(dict(r.precond)) for r in rules.relaxation[0]} == {("obj",), ("locked",)}


def test_sokomindplus_recovers_the_hand_written_rule_exactly():
    d = REPO / "domains" / "sokomindplus"
    rules, _ = synthesize(d / "domain.pddl")
    manual = load_rules(d / "rules" / "manual.json")
    assert [r.content_key() for r in rules.relaxation[0]] == [manual.relaxation[0][0].content_key()]
    assert manual.complementary[0] in rules.complementary


def test_critic_flags_unsafe_costly_and_pointless_rules(tiny):
    bad = RuleSet(relaxation=((
        RelaxationRule("asserts_static", (("light", (0,)),), (), (), (), (("adj", (0, 0)),)),
        RelaxationRule("nothing", (("light", (0,)),), (), (), (), ()),
        RelaxationRule("no_place", (("light", (0,)),), (), (0,), (), ()),
    ),), complementary=(ComplementaryRule("adj", (((0,), (1,)), ((1,), (0,)))),
                        ComplementaryRule("at", (((0,), (0,)), ((1,), (1,))))))
    notes = "\n".join(critique(bad, tiny))
    assert "asserts_static: unsafe: asserts adj" in notes and "nothing: pointless" in notes
    assert "no_place: unsafe: removes objects without finding their place" in notes
    assert "complementary.adj: costly" in notes and "complementary.at: pointless" in notes
    assert critique(load_rules(REPO / "domains" / "mazenamo" / "rules" / "manual.json"), MAZE_DOMAIN) == []


def test_gen_rules_analytic_and_validate_explain(tmp_path):
    out = tmp_path / "a.json"
    run = subprocess.run([sys.executable, str(REPO / "tools" / "gen_rules"), str(MAZE_DOMAIN), "--backend", "analytic",
                          "-o", str(out), "-q"], capture_output=True, text=True, cwd=REPO)
    assert run.returncode == 0, run.stderr
    assert "why: pickupfromgroundwhenup: takes" in run.stdout and "relaxation level 0 rule0" in run.stdout
    check = subprocess.run([sys.executable, "-m", "up_llmflax.cli", "validate-rules", "--domain", str(MAZE_DOMAIN),
                            "--explain", str(out)], capture_output=True, text=True, cwd=REPO)
    assert check.returncode == 0 and "finds nothing unsafe or pointless" in check.stdout
    dl = REPO / "domains" / "difficultlogistics"
    check = subprocess.run([sys.executable, "-m", "up_llmflax.cli", "validate-rules", "--domain", str(dl / "domain.pddl"),
                            "--explain", str(dl / "rules" / "manual.json")], capture_output=True, text=True, cwd=REPO)
    assert check.returncode == 0  # findings are notes, not failures
    assert "note relaxation[0].rule1: unsafe: removes objects without finding their place" in check.stdout


def test_shipped_analytic_artifacts_are_current_and_plan():
    from unified_planning.shortcuts import OneshotPlanner

    import up_llmflax  # noqa: F401

    for d in ("mazenamo", "difficultlogistics", "sokomindplus"):
        base = REPO / "domains" / d
        shipped = load_rules(base / "rules" / "analytic.json")
        fresh, _ = synthesize(base / "domain.pddl")
        assert shipped.relaxation == fresh.relaxation and shipped.complementary == fresh.complementary, d
    problem = up_problem(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    with OneshotPlanner(name="llmflax", params={"rules": "analytic"}) as planner:
        result = planner.solve(problem, timeout=20)
    assert result.plan is not None and up_validate(problem, result.plan)

"""Rule synthesis from action schemas (``gen_rules --backend analytic``) and the rule critic."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import pytest
from conftest import DATA, MAZE_DOMAIN, REPO, shared_path, up_problem, up_validate

from rulegen.analytic import critique, static_predicates, synthesize
from up_llmflax.task.from_pddl import domain_task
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


STACKS = """(define (domain stacks)
  (:requirements :strips :typing)
  (:types box place)
  (:predicates (at ?b - box ?p - place) (on ?b - box ?c - box) (on-floor ?b - box) (top ?b - box)
               (floor-free ?p - place) (held ?b - box) (hand-free) (movable ?b - box))
  (:action take-from-floor :parameters (?b - box ?p - place)
    :precondition (and (movable ?b) (at ?b ?p) (on-floor ?b) (top ?b) (hand-free))
    :effect (and (not (at ?b ?p)) (not (on-floor ?b)) (floor-free ?p) (held ?b) (not (hand-free))))
  (:action take-from-box :parameters (?b - box ?c - box ?p - place)
    :precondition (and (movable ?b) (at ?b ?p) (at ?c ?p) (on ?b ?c) (top ?b) (hand-free))
    :effect (and (not (at ?b ?p)) (not (on ?b ?c)) (top ?c) (held ?b) (not (hand-free))))
  (:action put-on-floor :parameters (?b - box ?p - place)
    :precondition (and (held ?b) (floor-free ?p))
    :effect (and (not (held ?b)) (hand-free) (at ?b ?p) (on-floor ?b) (top ?b) (not (floor-free ?p)))))
"""

# a on c on the floor of p1, b on a; only a matters (goal: a at p2)
STACKS_PROBLEM = """(define (problem tower) (:domain stacks)
  (:objects a b c - box p1 p2 - place)
  (:init (movable a) (movable b) (movable c) (hand-free) (floor-free p2)
         (at a p1) (at b p1) (at c p1) (on-floor c) (on a c) (on b a) (top b))
  (:goal (at a p2)))
"""


def test_support_rule_for_an_object_standing_on_a_removed_one(tmp_path):
    from up_llmflax.planners.fast_downward import FastDownward
    from up_llmflax.results import Status
    from up_llmflax.task.from_pddl import task_from_pddl
    from up_llmflax.task.to_pddl import domain_pddl, problem_pddl
    from up_llmflax.rules.apply import apply_relaxation

    dom, prob = tmp_path / "stacks.pddl", tmp_path / "tower.pddl"
    dom.write_text(STACKS)
    prob.write_text(STACKS_PROBLEM)
    rules, why = synthesize(dom)
    assert len(rules.relaxation) == 1
    level = rules.relaxation[0]
    # take-from-floor is take-from-box without the box below, given on-floor: a box on a removed
    # movable box is on the floor; it comes first, before anything is retracted
    support = RelaxationRule("rule0", (("movable", (1,)), ("on", (0, 1))), (), (), (), (("on-floor", (0,)),))
    at_rule = RelaxationRule("rule1", (("movable", (0,)),), (("at", (0, 1)),), (0,),
                             (("on-floor", (0,)), ("top", (0,)), ("at", (0, 1))), (("floor-free", (1,)),))
    on_rule = RelaxationRule("rule2", (("movable", (0,)),), (("on", (0, 1)),), (0,),
                             (("movable", (0,)), ("top", (0,)), ("on", (0, 1))), (("top", (1,)),))
    assert [r.content_key() for r in level] == [r.content_key() for r in (support, at_rule, on_rule)]
    assert any("take-from-floor is take-from-box without" in w for w in why)
    assert critique(rules, dom) == []

    task = task_from_pddl(dom, prob)
    relaxed = apply_relaxation(task, level)
    assert relaxed.removed == {"b", "c"}
    # a lost both the box on it (b) and the box under it (c): it is now clear and on the floor
    assert {("top", "a"), ("on-floor", "a")} <= relaxed.task.init
    fd = FastDownward()
    assert fd.plan(domain_pddl(relaxed.task), problem_pddl(relaxed.task), 20).status == Status.SOLVED
    # without the support rule, or with the at rule hiding b from the on rule, a is stuck
    hiding = dataclasses.replace(at_rule, delete_effects=at_rule.delete_effects + (("movable", (0,)),))
    for broken in (level[1:], (support, hiding, on_rule)):
        broken_task = apply_relaxation(task, broken).task
        assert fd.plan(domain_pddl(broken_task), problem_pddl(broken_task), 20).status == Status.UNSOLVABLE_PROVEN


def test_mazenamo_recovers_the_hand_written_levels():
    rules, _ = synthesize(MAZE_DOMAIN)
    manual = load_rules(REPO / "domains" / "mazenamo" / "rules" / "manual.json")
    light = next(r for r in rules.relaxation[0] if dict(r.pre_compute) == {"oat": (0, 1)})
    # the manual rule plus the implied ismoveable (every light box is moveable)
    assert dict(light.precond) == {"islight": (0,), "ismoveable": (0,)}
    assert light.add_effects == manual.relaxation[0][0].add_effects and light.delete_objects == (0,)
    removals = [r for r in rules.relaxation[1] if r.delete_objects]
    assert [dict(r.precond) for r in removals] == [dict(manual.relaxation[1][0].precond)]
    # pick-up from the ground is pick-up from an obstacle without the one below, given onground
    for level in rules.relaxation:
        support = level[0]
        assert dict(support.precond)["upon"] == (0, 1) and support.add_effects == (("onground", (0,)),)
    preds = {r.predicate for r in rules.complementary}
    assert "oat" in preds and not preds & {"upto", "downto", "leftto", "rightto"}


def test_difficultlogistics_recovers_the_hand_written_complementary_set():
    d = REPO / "domains" / "difficultlogistics"
    rules, _ = synthesize(d / "domain.pddl")
    manual = load_rules(d / "rules" / "manual.json")
    assert set(rules.complementary) == set(manual.complementary)
    # one level, as the hand-written one: unlock every location, take the packages away, and put a
    # package standing on a removed one on the ground (the support rule, first)
    assert len(rules.relaxation) == 1
    assert {tuple(dict(r.precond)) for r in rules.relaxation[0]} == {("obj",), ("locked",), ("obj", "on")}
    support = rules.relaxation[0][0]
    assert dict(support.precond) == {"obj": (1,), "on": (0, 1)} and support.add_effects == (("on-ground", (0,)),)
    assert not support.delete_objects and not support.delete_effects
    # only the last rule that selects on obj retracts it, so every removal rule sees every package
    removals = [r for r in rules.relaxation[0] if r.delete_objects]
    assert [any(p == "obj" for p, _ in r.delete_effects) for r in removals] == [False, False, True]


def test_difficultlogistics_relaxed_dev_task_is_solvable():
    from up_llmflax.planners.fast_downward import FastDownward
    from up_llmflax.results import Status
    from up_llmflax.task.from_pddl import task_from_pddl
    from up_llmflax.task.to_pddl import domain_pddl, problem_pddl
    from up_llmflax.rules.apply import apply_relaxation

    d = REPO / "domains" / "difficultlogistics"
    rules, _ = synthesize(d / "domain.pddl")
    task = task_from_pddl(d / "domain.pddl", shared_path("benchmarks", "difficultlogistics", "dev", "problem_1.pddl"))
    relaxed = apply_relaxation(task, rules.relaxation[0])
    kept = relaxed.task.objects.keys()
    # no kept package is left without a place: each is on the ground, on a kept one, or in a vehicle
    for obj in kept:
        if ("obj", obj) in relaxed.task.init:
            facts = relaxed.task.init
            assert (("on-ground", obj) in facts or any(f[0] == "on" and f[1] == obj for f in facts)
                    or any(f[0] == "in" and f[1] == obj for f in facts)), obj
    out = FastDownward().plan(domain_pddl(relaxed.task), problem_pddl(relaxed.task), 30)
    assert out.status == Status.SOLVED, out.log_tail()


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
    check = subprocess.run([sys.executable, "-m", "up_llmflax.cli", "rules", "validate", "--domain", str(MAZE_DOMAIN),
                            "--explain", str(out)], capture_output=True, text=True, cwd=REPO)
    assert check.returncode == 0 and "finds nothing unsafe or pointless" in check.stdout
    dl = REPO / "domains" / "difficultlogistics"
    check = subprocess.run([sys.executable, "-m", "up_llmflax.cli", "rules", "validate", "--domain", str(dl / "domain.pddl"),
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

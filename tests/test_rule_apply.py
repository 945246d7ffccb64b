"""Rule application on hand-made tiny tasks: one test per semantic corner of DESIGN.md."""

from __future__ import annotations

from hypothesis import given, settings, strategies as st

from up_llmflax.rules.apply import apply_relaxation, complementary_expand
from up_llmflax.rules.artifact import parse_complementary_set, parse_relaxation_set
from up_llmflax.task import Literal, Task

LIGHT_RULE = {"rule0": {"pre_compute": {"oat": [0, 1]}, "precond": {"islight": [0]}, "delete_objects": [0],
                        "delete_effects": {"islight": [0], "ismoveable": [0], "oat": [0, 1]},
                        "add_effects": {"posempty": [1]}}}
OAT = {"oat": {"cond": [[0], [1]], "cmpl": [[1], [0]]}}


def make_task(init, goal=(("rat", "r", "p2"),), objects=None) -> Task:
    init = frozenset(init)
    objs = objects or sorted({a for f in init for a in f[1:]} | {a for g in goal for a in g[1:]})
    types = {o: ("pos" if o.startswith("p") else "robot" if o.startswith("r") else "obstacle") for o in objs}
    return Task("maze", "tiny", {"pos": "object", "robot": "object", "obstacle": "object"},
                {"oat": ("obstacle", "pos"), "rat": ("robot", "pos"), "islight": ("obstacle",),
                 "isheavy": ("obstacle",), "ismoveable": ("obstacle",), "posempty": ("pos",),
                 "upto": ("pos", "pos"), "locked": ("pos",)},
                (), types, frozenset(), init, tuple(Literal(True, g) for g in goal))


BASE = [("rat", "r", "p0"), ("upto", "p1", "p0"), ("upto", "p2", "p1"),
        ("oat", "o1", "p1"), ("islight", "o1"), ("ismoveable", "o1"),
        ("oat", "o2", "p3"), ("isheavy", "o2"), ("ismoveable", "o2")]


def relax(task, rules):
    return apply_relaxation(task, parse_relaxation_set(rules))


def test_light_obstacle_removed_and_its_cell_marked_empty():
    r = relax(make_task(BASE), LIGHT_RULE)
    assert r.removed == {"o1"}
    assert "o1" not in r.task.objects and "o2" in r.task.objects
    assert ("posempty", "p1") in r.task.init
    assert not any("o1" in f[1:] for f in r.task.init)
    assert ("oat", "o2", "p3") in r.task.init  # heavy obstacle untouched
    assert r.fired == {"rule0": 1}


def test_goal_objects_are_never_deleted_nor_their_literals_retracted():
    t = make_task(BASE, goal=(("oat", "o1", "p2"),))
    r = relax(t, LIGHT_RULE)
    assert r.removed == set() and ("oat", "o1", "p1") in r.task.init and ("islight", "o1") in r.task.init
    # the rest of the binding still fires (DESIGN.md): its add effects are applied
    assert ("posempty", "p1") in r.task.init
    ground = {"rule0": {"precond": {"islight": [0]}, "delete_objects": [0], "delete_effects": {},
                        "add_effects": {"isheavy": [0]}}}
    r3 = relax(t, ground)  # o1 is a goal object: kept, and the add effect applies to it
    assert r3.removed == set() and ("isheavy", "o1") in r3.task.init
    unlock = {"rule0": {"precond": {"locked": [0]}, "delete_objects": [], "delete_effects": {"locked": [0]},
                        "add_effects": {}}}
    t2 = make_task(BASE + [("locked", "p2"), ("locked", "p3")])  # p2 is a goal object
    r2 = relax(t2, unlock)
    assert ("locked", "p2") in r2.task.init and ("locked", "p3") not in r2.task.init


def test_pre_compute_miss_does_not_fire():
    # o3 is light but stands nowhere (held): no oat fact, so nothing happens to it
    t = make_task(BASE + [("islight", "o3"), ("ismoveable", "o3")])
    r = relax(t, LIGHT_RULE)
    assert r.removed == {"o1"} and "o3" in r.task.objects and ("islight", "o3") in r.task.init


def test_precondition_is_a_conjunction():
    rule = {"rule0": {**LIGHT_RULE["rule0"], "precond": {"islight": [0], "ismoveable": [0]}}}
    t = make_task([f for f in BASE if f != ("ismoveable", "o1")])
    assert relax(t, rule).removed == set()
    assert relax(make_task(BASE), rule).removed == {"o1"}


def test_precondition_join_shares_variables_between_literals():
    rule = {"rule0": {"precond": {"oat": [0, 1], "upto": [2, 1]}, "delete_objects": [0],
                      "delete_effects": {}, "add_effects": {"posempty": [1]}}}
    r = relax(make_task(BASE), rule)  # o1 at p1 has a cell above (p2); o2 at p3 has none
    assert r.removed == {"o1"} and ("posempty", "p1") in r.task.init and ("posempty", "p3") not in r.task.init


def test_facts_of_removed_objects_are_dropped_even_when_added():
    rule = {"rule0": {"precond": {"islight": [0]}, "delete_objects": [0], "delete_effects": {},
                      "add_effects": {"ismoveable": [0]}}}
    r = relax(make_task(BASE), rule)
    assert not any("o1" in f[1:] for f in r.task.init)


def test_rules_apply_in_order_each_on_the_previous_state():
    rules = {"rule0": {"precond": {"islight": [0]}, "delete_objects": [], "delete_effects": {},
                       "add_effects": {"isheavy": [0]}},
             "rule1": {"precond": {"isheavy": [0]}, "pre_compute": {"oat": [0, 1]}, "delete_objects": [0],
                       "delete_effects": {}, "add_effects": {"posempty": [1]}}}
    r = relax(make_task(BASE), rules)
    assert r.removed == {"o1", "o2"} and {("posempty", "p1"), ("posempty", "p3")} <= r.task.init


def test_complementary_binary_rule_brings_both_directions():
    t = make_task(BASE)
    rules = parse_complementary_set(OAT)
    assert complementary_expand(t, {"p1"}, rules) == {"p1", "o1"}
    assert complementary_expand(t, {"o2"}, rules) == {"o2", "p3"}
    assert complementary_expand(t, {"p0"}, rules) == {"p0"}


def test_complementary_unary_always_include():
    t = make_task(BASE + [("locked", "p3")])
    rules = parse_complementary_set({"locked": {"cond": [[0]], "cmpl": [[0]]}})
    assert complementary_expand(t, {"p0"}, rules) == {"p0", "p3"}


def test_complementary_one_pair_adds_when_condition_objects_are_left_out():
    t = make_task(BASE)
    rules = parse_complementary_set({"oat": {"cond": [[0]], "cmpl": [[1]]}})
    # o1 is in the set -> its cell is not added; o2 is left out -> its cell p3 is added
    assert complementary_expand(t, {"o1"}, rules) == {"o1", "p3"}


def test_complementary_is_one_pass_without_fixpoint():
    t = make_task(BASE + [("upto", "p3", "p1")])
    rules = parse_complementary_set({**OAT, "upto": {"cond": [[0], [1]], "cmpl": [[1], [0]]}})
    # from {o2}: pass adds p3 (oat); p3's neighbour p1 is NOT added in the same pass
    assert complementary_expand(t, {"o2"}, rules) == {"o2", "p3"}
    assert complementary_expand(t, {"o2", "p3"}, rules) == {"o2", "p3", "p1"}


@settings(max_examples=100, deadline=None)
@given(st.sets(st.sampled_from(["r", "p0", "p1", "p2", "p3", "o1", "o2"])))
def test_complementary_expansion_only_grows_and_is_monotone_for_binary_rules(subset):
    t = make_task(BASE)
    rules = parse_complementary_set(OAT)
    out = complementary_expand(t, subset, rules)
    assert set(subset) <= out
    assert out <= complementary_expand(t, set(subset) | {"p1"}, rules)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from(["o1", "o2", "o3", "o4"]), unique=True))
def test_relaxation_never_keeps_facts_of_removed_objects(lights):
    extra = [f for i, o in enumerate(lights) for f in (("islight", o), ("oat", o, f"p{i + 4}"))]
    r = relax(make_task(BASE + extra), LIGHT_RULE)
    assert all(r.removed.isdisjoint(f[1:]) for f in r.task.init)
    assert r.removed <= set(lights) | {"o1"}
    assert r.task.goal == make_task(BASE).goal

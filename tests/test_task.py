"""Task model: both converters agree, sub-tasks keep the right facts, written PDDL round-trips."""

from __future__ import annotations

import string

from hypothesis import given, settings, strategies as st

from conftest import DATA, MAZE_DOMAIN, shared_path, up_problem
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.from_up import task_from_up
from up_llmflax.task.to_pddl import domain_pddl, problem_pddl
from up_llmflax.task import NameTable, canonical_name, predicates_fingerprint


def test_up_and_pddl_converters_agree_on_all_three_domains():
    for dom, prob in [("mazenamo", "train_8x8/problem_0.pddl"), ("difficultlogistics", "dev/problem_0.pddl"),
                      ("sokomindplus", "dev_15x15/problem_0.pddl")]:
        d, p = shared_path("benchmarks", dom, "domain.pddl"), shared_path("benchmarks", dom, prob)
        a = task_from_pddl(d, p)
        b, _ = task_from_up(up_problem(d, p))
        assert a.init == b.init and a.goal == b.goal
        assert dict(a.objects) == dict(b.objects)
        assert dict(a.predicates) == dict(b.predicates)
        assert a.predicates_fingerprint() == b.predicates_fingerprint()
        assert {s.name for s in a.actions} == {s.name for s in b.actions}


def test_doors_fixture_types_constants_negative_and_equality():
    t = task_from_pddl(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")
    assert t.types == {"place": "object", "room": "place", "hall": "place", "key": "object"}
    assert t.constants == {"master"} and t.objects["master"] == "key"
    assert t.is_subtype("room", "place") and not t.is_subtype("key", "place")
    assert t.strips  # negative preconditions and equality are STRIPS to every analysis
    assert any(not lit.positive and lit.fact[0] != "=" for a in t.actions for lit in a.preconditions)
    move = next(a for a in t.actions if a.name == "move")
    assert (False, ("=", "?from", "?to")) in move.preconditions
    u, _ = task_from_up(up_problem(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl"))
    assert u.constants == t.constants and u.init == t.init and dict(u.types) == dict(t.types)


def test_restrict_keeps_protected_objects_and_only_facts_among_kept():
    t = task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    sub = t.restrict({"p6", "p3"})
    assert set(sub.objects) == {"p6", "p3", "r", "p0"}  # r and p0 are goal objects
    assert all(set(f[1:]) <= set(sub.objects) for f in sub.init)
    assert ("upto", "p3", "p6") in sub.init and ("oat", "o1", "p3") not in sub.init
    assert sub.goal == t.goal
    assert sub.actions is t.actions


def test_written_pddl_parses_back_to_the_same_task(tmp_path):
    for d, p in [(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl"),
                 (DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")]:
        t = task_from_pddl(d, p)
        (tmp_path / "d.pddl").write_text(domain_pddl(t))
        (tmp_path / "p.pddl").write_text(problem_pddl(t))
        back = task_from_pddl(tmp_path / "d.pddl", tmp_path / "p.pddl")
        assert back.init == t.init and back.goal == t.goal and dict(back.objects) == dict(t.objects)
        assert back.constants == t.constants
        assert [(a.name, a.parameters, set(a.preconditions), set(a.add_effects), set(a.del_effects))
                for a in back.actions] == [(a.name, a.parameters, set(a.preconditions), set(a.add_effects),
                                            set(a.del_effects)) for a in t.actions]


def test_sub_task_of_a_15x15_problem_is_written_without_up():
    p = shared_path("benchmarks", "mazenamo", "dev_15x15_hard", "problem_0.pddl")
    t = task_from_pddl(MAZE_DOMAIN, p)
    assert len(t.objects) == 367 and len(t.init) == 1304
    text = problem_pddl(t.restrict(list(t.objects)[:40]))
    assert text.startswith("(define (problem") and "(:goal (and (rat r" in text


def test_fingerprint_ignores_case_and_order_but_not_arity():
    a = predicates_fingerprint([("oAt", 2), ("posEmpty", 1)])
    assert a == predicates_fingerprint([("posempty", 1), ("oat", 2)])
    assert a != predicates_fingerprint([("oat", 3), ("posempty", 1)])


@settings(max_examples=200, deadline=None)
@given(st.lists(st.text(alphabet=string.printable, min_size=0, max_size=12), min_size=1, max_size=30))
def test_name_table_gives_unique_valid_pddl_names(raw_names):
    table = NameTable(reserved={"object"})
    names = [table.add(i, raw) for i, raw in enumerate(raw_names)]
    assert len(set(names)) == len(names)
    for n in names:
        assert n[0].isalpha() and n == n.lower()
        assert all(c.isalnum() or c in "_-" for c in n)
        assert n != "object"
    assert all(table.from_pddl[n] == i for i, n in enumerate(names))


def test_canonical_name_is_idempotent():
    for raw in ["oAt", "Robot 1", "9lives", "and", "x-y_z"]:
        assert canonical_name(canonical_name(raw)) == canonical_name(raw)

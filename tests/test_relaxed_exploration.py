"""The lazy relaxed exploration (``task/relaxed.py``) and the ground-action estimate
(``task/grounding.py``) against references by full grounding: h_add of every fact by a
Bellman-Ford fixpoint, and the estimate between the relaxed-reachable ground actions and the
bindings that satisfy the static preconditions. Random tasks of a small domain that has what both
special-case: a predicate shared by objects of different types, a static unary precondition, a
schema constant, a parameter repeated in one literal."""

from __future__ import annotations

import itertools
import tempfile
from pathlib import Path

from hypothesis import given, settings, strategies as st

from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.grounding import estimate_ground_actions
from up_llmflax.task.relaxed import RelaxedExploration

DOMAIN = """(define (domain mix)
 (:requirements :strips :typing)
 (:types truck package - thing place)
 (:constants depot - place)
 (:predicates (at ?x - thing ?p - place) (in ?k - package ?t - truck) (road ?a ?b - place)
              (big ?t - truck) (done ?k - package) (loop ?p - place))
 (:action drive :parameters (?t - truck ?a ?b - place)
  :precondition (and (at ?t ?a) (road ?a ?b)) :effect (and (not (at ?t ?a)) (at ?t ?b)))
 (:action load :parameters (?k - package ?t - truck ?p - place)
  :precondition (and (at ?t ?p) (at ?k ?p)) :effect (and (not (at ?k ?p)) (in ?k ?t)))
 (:action unload :parameters (?k - package ?t - truck ?p - place)
  :precondition (and (at ?t ?p) (in ?k ?t)) :effect (and (not (in ?k ?t)) (at ?k ?p)))
 (:action deliver :parameters (?k - package ?t - truck)
  :precondition (and (in ?k ?t) (at ?t depot) (big ?t)) :effect (done ?k))
 (:action spin :parameters (?t - truck ?p - place)
  :precondition (and (at ?t ?p) (road ?p ?p)) :effect (loop ?p)))
"""

# name, parameters (name, type), preconditions, adds, deletes: the domain above, by hand
ACTIONS = [
    ("drive", [("t", "truck"), ("a", "place"), ("b", "place")], [("at", "t", "a"), ("road", "a", "b")],
     [("at", "t", "b")], [("at", "t", "a")]),
    ("load", [("k", "package"), ("t", "truck"), ("p", "place")], [("at", "t", "p"), ("at", "k", "p")],
     [("in", "k", "t")], [("at", "k", "p")]),
    ("unload", [("k", "package"), ("t", "truck"), ("p", "place")], [("at", "t", "p"), ("in", "k", "t")],
     [("at", "k", "p")], [("in", "k", "t")]),
    ("deliver", [("k", "package"), ("t", "truck")], [("in", "k", "t"), ("at", "t", "=depot"), ("big", "t")],
     [("done", "k")], []),
    ("spin", [("t", "truck"), ("p", "place")], [("at", "t", "p"), ("road", "p", "p")], [("loop", "p")], []),
]


STATIC = ("road", "big")


def ground_actions(objects: dict[str, str]) -> list[tuple[list[tuple], list[tuple], float]]:
    """Every typed ground action of the domain: (preconditions, adds, cost); an action costs the
    number of atoms it changes, as the exploration's default."""
    by_type = {t: sorted(o for o, ot in objects.items() if ot == t) for t in ("truck", "package", "place")}
    ground = []
    for _, params, pre, add, dele in ACTIONS:
        for combo in itertools.product(*(by_type[t] for _, t in params)):
            b = dict(zip((p for p, _ in params), combo))

            def atom(lit):
                return (lit[0],) + tuple(a[1:] if a.startswith("=") else b[a] for a in lit[1:])
            ground.append(([atom(x) for x in pre], [atom(x) for x in add], float(max(1, len(add) + len(dele)))))
    return ground


def reference_h_add(objects: dict[str, str], init: set[tuple]) -> dict[tuple, float]:
    """h_add of every reachable fact: relax every ground action to a fixpoint."""
    ground = ground_actions(objects)
    cost = {f: 0.0 for f in init}
    changed = True
    while changed:
        changed = False
        for pre, add, c in ground:
            if all(p in cost for p in pre):
                total = c + sum(cost[p] for p in pre)
                for f in add:
                    if total < cost.get(f, float("inf")):
                        cost[f] = total
                        changed = True
    return cost


@st.composite
def tasks(draw, places: int = 4, trucks: int = 3, packages: int = 5):
    """Random ``mix`` tasks with up to this many places (besides the depot), trucks and packages."""
    places = ["depot"] + [f"p{i}" for i in range(draw(st.integers(1, places)))]
    trucks = [f"t{i}" for i in range(draw(st.integers(1, trucks)))]
    packages = [f"k{i}" for i in range(draw(st.integers(1, packages)))]
    init = {("road", a, b) for a in places for b in places if draw(st.booleans())}
    init |= {("big", t) for t in trucks if draw(st.booleans())}
    for t in trucks:
        init.add(("at", t, draw(st.sampled_from(places))))
    for k in packages:
        where = draw(st.sampled_from(places + trucks))
        init.add(("in", k, where) if where in trucks else ("at", k, where))
    objects = {**dict.fromkeys(places[1:], "place"), **dict.fromkeys(trucks, "truck"),
               **dict.fromkeys(packages, "package")}
    return objects, init


def parsed(objects: dict[str, str], init: set[tuple]):
    objs = " ".join(f"{o} - {t}" for o, t in sorted(objects.items()))
    facts = " ".join("(" + " ".join(f) + ")" for f in sorted(init))
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "domain.pddl").write_text(DOMAIN)
        (Path(tmp) / "problem.pddl").write_text(
            f"(define (problem r) (:domain mix) (:objects {objs}) (:init {facts}) (:goal (and)))\n")
        return task_from_pddl(Path(tmp) / "domain.pddl", Path(tmp) / "problem.pddl")


@settings(max_examples=150, deadline=None)
@given(tasks())
def test_h_add_of_every_fact_equals_full_grounding(case):
    objects, init = case
    task = parsed(objects, init)
    expected = reference_h_add(dict(task.objects), init)
    every = {(p, *args) for p, types in task.predicates.items()
             for args in itertools.product(*([o for o, t in task.objects.items() if task.is_subtype(t, ty)]
                                             for ty in types))}
    ex = RelaxedExploration(task, max_seconds=30.0)
    ex.run(every)  # every fact a goal: each reachable one is popped with its final cost
    assert ex.complete
    got = {f: c for f, c in ex.cost.items() if f[0] not in STATIC}
    assert got == {f: c for f, c in expected.items() if f[0] not in STATIC}


@settings(max_examples=100, deadline=None)
@given(tasks(), st.randoms(use_true_random=False))
def test_the_ground_action_estimate_lies_between_reachable_and_statically_possible(case, rnd):
    objects, init = case
    task = parsed(objects, init)
    assert estimate_ground_actions(task, sorted(task.objects)) == estimate_ground_actions(task)
    for keep in (None, rnd.sample(sorted(objects), rnd.randint(0, len(objects)))):
        sub = task if keep is None else task.restrict(keep)
        ground = ground_actions(dict(sub.objects))
        reached = reference_h_add(dict(sub.objects), set(sub.init))
        reachable = sum(all(p in reached for p in pre) for pre, _, _ in ground)
        possible = sum(all(p in sub.init for p in pre if p[0] in STATIC) for pre, _, _ in ground)
        estimate = estimate_ground_actions(task, keep)
        assert reachable <= estimate <= possible
        assert estimate_ground_actions(task, keep, cap=3) == min(3, estimate)

"""Our own grounding written as Fast Downward's input (``fd_grounder="direct"``): the grounder
against a brute-force reference on random tasks, the SAS+ text against FD's translator's on
benchmark tasks, plans checked by UP's validator, unsolvable tasks, the time limit, and the
fallback to the translator for what the grounding does not take."""

from __future__ import annotations

import itertools
import os
import random
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

import up_llmflax  # noqa: F401  (registers the engine with UP)
from conftest import DATA, MAZE_DOMAIN, fd_processes, fd_temp_dirs, shared_path, up_problem, up_validate
from test_relaxed_exploration import ACTIONS, STATIC, ground_actions, parsed, reference_h_add, tasks
from up_llmflax.errors import ConfigError
from up_llmflax.planners.cost import DIRECT_PRIORS
from up_llmflax.planners.fast_downward import FastDownward
from up_llmflax.planners.mutexes import choose_groups, ground_groups, lifted_groups
from up_llmflax.planners import sas as sas_module
from up_llmflax.planners.sas import sas_task
from up_llmflax.results import Status
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task import instantiate as instantiate_module
from up_llmflax.task.generated import compile_source, define
from up_llmflax.task.instantiate import GroundingTimeout, instantiate
from up_llmflax.task.to_pddl import domain_pddl, problem_pddl
from up_llmflax.task.validate import check_plan

SOKO_DOMAIN = shared_path("benchmarks", "sokomindplus", "domain.pddl")


@pytest.fixture(scope="module")
def direct():
    return FastDownward(grounder="direct")


# ------------------------------------------------------------------ the grounder
def _reachable_ground_actions(objects: dict[str, str], reached) -> set[tuple[str, tuple[str, ...]]]:
    """(schema, arguments) of every typed ground action whose preconditions are all reached."""
    by_type = {t: sorted(o for o, ot in objects.items() if ot == t) for t in ("truck", "package", "place")}
    names = [(name, combo) for name, params, *_ in ACTIONS
             for combo in itertools.product(*(by_type[t] for _, t in params))]
    return {n for n, (pre, _, _) in zip(names, ground_actions(objects), strict=True) if all(p in reached for p in pre)}


@settings(max_examples=120, deadline=None)
@given(tasks(), st.randoms(use_true_random=False))
def test_the_grounding_is_every_relaxed_reachable_ground_action(case, rnd):
    objects, init = case
    task = parsed(objects, init)
    for keep in (None, rnd.sample(sorted(objects), rnd.randint(0, len(objects)))):
        sub = task if keep is None else task.restrict(keep)
        reached = reference_h_add(dict(sub.objects), set(sub.init))
        for after in (0, 10**9):  # every join generated; every join interpreted
            default, instantiate_module._GENERATE_AFTER = instantiate_module._GENERATE_AFTER, after
            try:
                g = instantiate(sub)
            finally:
                instantiate_module._GENERATE_AFTER = default
            got = [(sub.actions[si].name, args) for si, args in g.actions]
            assert len(got) == len(set(got))  # each ground action once
            assert set(got) == _reachable_ground_actions(dict(sub.objects), reached)
            assert g.reached == {f for f in reached if f[0] not in STATIC}


@pytest.mark.parametrize("domain,problem", [
    (MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "train_8x8", "problem_0.pddl")),
    (SOKO_DOMAIN, shared_path("benchmarks", "sokomindplus", "train", "problem_0.pddl")),
    (shared_path("benchmarks", "ipc", "freecell", "domain.pddl"), shared_path("benchmarks", "ipc", "freecell", "task01.pddl")),
    (shared_path("benchmarks", "ipc", "elevators", "domain.pddl"), shared_path("benchmarks", "ipc", "elevators", "task01.pddl")),
], ids=["mazenamo", "sokomindplus", "freecell", "elevators"])
def test_the_generated_joins_find_what_the_interpreted_ones_find(domain, problem, monkeypatch):
    """The join plans run in the interpreter until the grounding has found enough actions, then as
    generated code (unless a plan nests too deep for Python).  Every way finds the same ground
    actions, each once."""
    task = task_from_pddl(domain, problem)
    monkeypatch.setattr(instantiate_module, "_GENERATE_AFTER", 0)  # every join generated at its first fact
    generated = instantiate(task)
    monkeypatch.setattr(instantiate_module, "_MAX_LOOPS", -1)  # every plan interpreted
    interpreted = instantiate(task)
    monkeypatch.setattr(instantiate_module, "_MAX_LOOPS", 18)
    monkeypatch.setattr(instantiate_module, "_GENERATE_AFTER", len(generated.actions) // 3)  # part interpreted
    mixed = instantiate(task)
    assert sorted(mixed.actions) == sorted(generated.actions)
    assert len(generated.actions) == len(set(generated.actions)) > 0
    assert sorted(generated.actions) == sorted(interpreted.actions)
    assert generated.reached == interpreted.reached


def test_generated_code_holds_no_text_of_the_task(monkeypatch):
    """The joins and the SAS+ fact makers are generated Python; a predicate or a constant (the
    domain here names ``depot``) is a name in the code's namespace, never a literal of its source,
    so no name in a task can become code."""
    sources = []

    def spy(source, namespace, name):
        sources.append(source)
        return define(source, namespace, name)

    monkeypatch.setattr(instantiate_module, "define", spy)
    monkeypatch.setattr(sas_module, "define", spy)
    monkeypatch.setattr(instantiate_module, "_GENERATE_AFTER", 0)
    sas_module._fact_maker.cache_clear()
    task = parsed({"t1": "truck", "p1": "package", "l1": "place", "depot": "place"},
                  {("at", "t1", "l1"), ("at", "p1", "l1"), ("road", "l1", "depot"), ("big", "t1")})
    g = instantiate(task)
    sas_task(task, g, lifted_groups(task, g))  # builds the fact makers
    assert ("deliver", ("p1", "t1")) in {(task.actions[si].name, args) for si, args in g.actions}
    assert len(sources) > len(task.actions)  # the joins, then a maker per schema
    for source in sources:
        assert "'" not in source and '"' not in source and "depot" not in source, source


@pytest.mark.parametrize("domain,problem", [
    (MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "train_10x10", "problem_300.pddl")),
    (shared_path("benchmarks", "ipc", "freecell", "domain.pddl"), shared_path("benchmarks", "ipc", "freecell", "task01.pddl")),
], ids=["mazenamo", "freecell"])
def test_what_a_grounding_child_compiles_is_kept_for_the_forks_after_it(domain, problem, monkeypatch, direct):
    """The grounding runs in a forked child, whose compiled code dies with it: the child returns
    the sources of the joins it generated, and the planner compiles them in its own process.  A
    grounding after it then compiles nothing new (a join's source depends on its plan alone, not
    on the sub-task), and the SAS+ writer's code is built before the first fork."""
    task = task_from_pddl(domain, problem)
    monkeypatch.setattr(instantiate_module, "_GENERATE_AFTER", 0)  # the child's too: it is forked after this
    compile_source.cache_clear()  # what earlier tests compiled in this process
    out = direct.solve(task, 60)
    assert out.status == Status.SOLVED
    assert compile_source.cache_info().currsize > 0  # the child's joins, compiled here
    joins, makers = compile_source.cache_info().misses, sas_module._fact_maker.cache_info().misses
    rnd = random.Random(5)
    for _ in range(3):
        sub = task.restrict(rnd.sample(sorted(task.objects), len(task.objects) // 2))
        sas_task(sub, instantiate(sub))
    assert compile_source.cache_info().misses == joins
    assert sas_module._fact_maker.cache_info().misses == makers


def test_the_grounding_stops_at_its_deadline():
    task = task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "dev_15x15_hard", "problem_0.pddl"))
    with pytest.raises(GroundingTimeout):
        instantiate(task, deadline=time.monotonic() + 0.05)


# ------------------------------------------------------------------ the SAS+ text
def _translator_sas(domain: Path, problem: Path, tmp: Path) -> str:
    task = task_from_pddl(domain, problem)
    (tmp / "d.pddl").write_text(domain_pddl(task))
    (tmp / "p.pddl").write_text(problem_pddl(task))
    out = subprocess.run([sys.executable, "-m", "fast_downward.translate", "d.pddl", "p.pddl",
                          "--sas-file", "fd.sas"], cwd=tmp, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:]
    return (tmp / "fd.sas").read_text()


def _from_state(text: str) -> str:
    return text[text.index("begin_state"):]


def _variables(text: str) -> list[tuple[str, ...]]:
    lines = text.split("\n")
    return [tuple(lines[i + 4:i + 4 + int(lines[i + 3])]) for i, ln in enumerate(lines) if ln == "begin_variable"]


@pytest.mark.parametrize("domain,problem", [
    (MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "train_8x8", "problem_0.pddl")),
    (SOKO_DOMAIN, shared_path("benchmarks", "sokomindplus", "train", "problem_0.pddl")),
], ids=["mazenamo", "sokomindplus"])
def test_the_text_is_the_translators_on_benchmark_tasks(domain, problem, tmp_path):
    """Same variables in the same order, same initial state, goal and operators (conditions and
    effects in the same order): the search then behaves as on the translator's output."""
    task = task_from_pddl(domain, problem)
    g = instantiate(task)
    ours = sas_task(task, g, lifted_groups(task, g)).text
    theirs = _translator_sas(domain, problem, tmp_path)
    assert _variables(ours) == _variables(theirs)
    assert _from_state(ours) == _from_state(theirs)


def test_without_mutex_groups_every_variable_is_binary():
    task = task_from_pddl(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")
    g = instantiate(task)
    sas = sas_task(task, g)
    assert all(len(v) == 2 and v[1].startswith("NegatedAtom") for v in _variables(sas.text))


def test_groups_cover_largest_first_and_leave_no_fact_twice():
    facts = {("a", str(i)) for i in range(6)}
    groups = [[("a", "0"), ("a", "1")], [("a", "1"), ("a", "2"), ("a", "3")], [("a", "4")], [("a", "0"), ("a", "5")]]
    chosen = choose_groups(groups)
    assert chosen[0] == [("a", "1"), ("a", "2"), ("a", "3")]
    flat = [f for g in chosen for f in g]
    assert len(flat) == len(set(flat)) and all(len(g) > 1 for g in chosen) and set(flat) <= facts
    assert ground_groups([[("at", "?X")], [("b", "x")]], {("at", "p"), ("at", "q"), ("c", "x")}) == \
        [[("at", "p"), ("at", "q")]]


DELETER = """(define (domain vanish)
 (:requirements :strips :typing)
 (:types place)
 (:predicates (at ?p - place) (road ?a ?b - place) (seen ?p - place) (armed))
 (:action go :parameters (?a ?b - place) :precondition (and (at ?a) (road ?a ?b))
  :effect (and (not (at ?a)) (at ?b) (seen ?b)))
 (:action arm :parameters () :precondition (and) :effect (armed))
 (:action vanish :parameters (?p - place) :precondition (armed) :effect (and (not (at ?p)) (not (armed)))))
"""
DELETER_PROBLEM = """(define (problem v) (:domain vanish) (:objects a b c - place)
 (:init (at a) (road a b) (road b c)) (:goal (and (seen c))))
"""


def test_a_delete_the_precondition_does_not_require_is_a_conditional_effect(direct, tmp_path):
    (tmp_path / "d.pddl").write_text(DELETER)
    (tmp_path / "p.pddl").write_text(DELETER_PROBLEM)
    task = task_from_pddl(tmp_path / "d.pddl", tmp_path / "p.pddl")
    g = instantiate(task)
    text = sas_task(task, g, lifted_groups(task, g)).text
    at_var = next(i for i, v in enumerate(_variables(text)) if "Atom at(a)" in v)
    assert f"1 {at_var} 0 {at_var} -1 " in text  # vanish a: if at(a) then "none of those"
    out = direct.solve(task, 20)
    assert out.status == Status.SOLVED and check_plan(task, out.plan).valid


# ------------------------------------------------------------------ the planner
IPC = ["blocks", "elevators", "freecell", "gripper", "logistics", "miconic", "transport"]


@pytest.mark.parametrize("case", [(shared_path("benchmarks", "ipc", d, "domain.pddl"),
                                   shared_path("benchmarks", "ipc", d, "task02.pddl")) for d in IPC]
                         + [(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl"),
                            (DATA / "features" / "costs_domain.pddl", DATA / "features" / "costs_problem.pddl")],
                         ids=IPC + ["doors", "costs"])
def test_plans_of_the_engine_with_direct_grounding_are_valid(case):
    from unified_planning.engines import PlanGenerationResultStatus as UPStatus
    from unified_planning.shortcuts import OneshotPlanner

    problem = up_problem(*case)
    with OneshotPlanner(name="llmflax", params={"fd_grounder": "direct"}) as planner:
        result = planner.solve(problem, timeout=60)
    assert result.status in (UPStatus.SOLVED_SATISFICING, UPStatus.SOLVED_OPTIMALLY)
    assert up_validate(problem, result.plan)


def test_the_outcome_reports_what_the_call_cost(direct):
    task = task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "train_8x8", "problem_0.pddl"))
    out = direct.solve(task, 30)
    assert out.status == Status.SOLVED and check_plan(task, out.plan).valid
    assert out.ground_operators == sas_task(task, instantiate(task)).operators
    assert out.translate_seconds is not None and out.search_seconds is not None
    assert "Direct grounding operators" in out.log and "Translator operators" not in out.log
    assert direct.cost_priors(task) == DIRECT_PRIORS and FastDownward().cost_priors(task) == {}


def test_relaxed_unsolvable_is_proven_without_a_search(direct):
    task = task_from_pddl(DATA / "unsolvable" / "domain.pddl", DATA / "unsolvable" / "problem.pddl")
    out = direct.solve(task, 20)
    assert out.status == Status.UNSOLVABLE_PROVEN and out.relaxed_unsolvable and out.search_seconds == 0.0


def test_unsolvable_beyond_the_relaxation_is_proven_by_the_search(direct, tmp_path):
    (tmp_path / "d.pddl").write_text(DELETER.replace("(:action arm :parameters () :precondition (and) :effect (armed))", ""))
    (tmp_path / "p.pddl").write_text(DELETER_PROBLEM.replace("(road b c)", "(road a c)")
                                     .replace("(seen c)", "(seen c) (seen b)"))
    task = task_from_pddl(tmp_path / "d.pddl", tmp_path / "p.pddl")
    out = direct.solve(task, 20)
    assert out.status == Status.UNSOLVABLE_PROVEN and not out.relaxed_unsolvable


def test_the_time_limit_kills_the_grounding_and_leaves_nothing(direct):
    task = task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "dev_15x15_hard", "problem_0.pddl"))
    t0 = time.monotonic()
    out = direct.solve(task, 0.5)
    assert out.status == Status.TIMEOUT and out.plan is None
    assert time.monotonic() - t0 < 5.0
    assert fd_processes() == [] and fd_temp_dirs() == []
    assert not [d for d in os.listdir(tempfile.gettempdir()) if d.startswith("llmflax-inv-")]


def test_what_the_grounding_does_not_take_goes_to_the_translator(direct, tmp_path):
    costs = (DATA / "features" / "costs_problem.pddl").read_text()
    fractional = re.sub(r"\(= \(distance ([^)]*)\) (\d+)\)", r"(= (distance \1) \2.5)", costs, count=1)
    (tmp_path / "p.pddl").write_text(fractional)
    task = task_from_pddl(DATA / "features" / "costs_domain.pddl", tmp_path / "p.pddl")
    assert not direct.direct_grounding(task)  # decided before any grounding
    out = direct.solve(task, 30)  # FD's translator rounds nothing either: it refuses, or plans
    assert "Direct grounding operators" not in out.log
    assert "Parsing" in out.log  # the translator ran
    assert out.status in (Status.SOLVED, Status.ERROR)


def test_direct_grounding_is_used_only_where_it_applies():
    adl = task_from_pddl(DATA / "features" / "adl_domain.pddl", DATA / "features" / "adl_problem.pddl")
    strips = task_from_pddl(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")
    assert FastDownward(grounder="direct").direct_grounding(strips)
    assert not FastDownward(grounder="direct").direct_grounding(adl)
    assert not FastDownward().direct_grounding(strips)
    assert not FastDownward(grounder="direct", alias="seq-sat-lama-2011").direct_grounding(strips)
    with pytest.raises(ConfigError, match="fd_grounder"):
        FastDownward(grounder="lifted")

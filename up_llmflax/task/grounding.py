"""A cheap estimate of how many ground actions a (sub-)task has, before any planner grounds it.

Fast Downward's time on object-rich tasks is almost all grounding and translation, and it grows
with the number of ground operators.  This module counts, per action schema, the parameter
bindings that satisfy the schema's *static* preconditions (predicates no action changes: grid
adjacency, roads, types written as unary facts) and multiplies by the number of objects each
remaining parameter can take.  Fluent preconditions are ignored, so the count is an upper bound of
what a relaxed-reachability grounder keeps; on the benchmark domains it is within a small factor
of FD's "Translator operators", and the factor is stable within a problem, which is what the
loop's cost model needs (it calibrates against the attempts it has made).

Cost: a join over the static facts of the kept objects, counted, never materialised beyond the
static part: milliseconds on a 15x15 MazeNamo task.
"""

from __future__ import annotations

import operator
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from .model import EQUALITY, Task


@dataclass(frozen=True)
class _SchemaShape:
    name: str
    params: tuple[tuple[str, str], ...]                    # (?name, type)
    static: tuple[tuple[str, tuple[str, ...]], ...]       # positive static preconditions (pred, terms)
    fluent: tuple[tuple[str, tuple[str, ...]], ...]       # positive fluent preconditions
    adds: tuple[tuple[str, tuple[str, ...]], ...]         # add effects


def _shapes(task: Task) -> tuple[frozenset[str], tuple[_SchemaShape, ...]]:
    """Static predicates and each schema's preconditions and adds (a function of the domain only)."""
    actions = task.analysis_actions  # STRIPS schemas that can do at least what ADL ones can
    changed = {f[0] for a in actions for f in a.add_effects + a.del_effects}
    static = frozenset(p for p in task.predicates if p not in changed)

    def lits(a, want_static: bool):
        return tuple((lit.fact[0], lit.fact[1:]) for lit in a.preconditions
                     if lit.positive and lit.fact[0] != EQUALITY and (lit.fact[0] in static) == want_static)

    shapes = tuple(_SchemaShape(a.name, a.parameters, lits(a, True), lits(a, False),
                                tuple((f[0], f[1:]) for f in a.add_effects)) for a in actions)
    return static, shapes


def _column(rows: list[tuple[str, ...]], k: int) -> set[str]:
    """The values at position ``k`` of ``rows``."""
    return set(map(operator.itemgetter(k), rows))


def _kept_facts(task: Task, objects: Mapping[str, str]) -> dict[str, list[tuple[str, ...]]]:
    """Predicate -> the argument tuples of the initial facts over ``objects`` only."""
    by_pred = task.init_by_predicate()
    if len(objects) == len(task.objects):  # ``objects`` is a subset of the task's: all of them
        return dict(by_pred)
    kept = frozenset(objects)
    return {pred: [args for args in rows if kept.issuperset(args)] for pred, rows in by_pred.items()}


def _parameter_domains(task: Task, shapes, objects, facts: Mapping[str, list[tuple[str, ...]]]
                       ) -> list[dict[str, set[str]]]:
    """Per schema, the objects each parameter can take in a relaxed, one-argument-at-a-time view:
    its type, the positions of its static and fluent preconditions (what the initial state or some
    reachable add effect can put there), computed to a fixpoint."""
    positions: dict[tuple[str, int], set[str]] = {}
    for pred, rows in facts.items():
        for i in range(len(rows[0]) if rows else 0):
            positions[(pred, i)] = _column(rows, i)
    typed: dict[str, set[str]] = {}
    for shape in shapes:
        for _, ptype in shape.params:
            if ptype not in typed:
                typed[ptype] = {o for o, t in objects.items() if task.is_subtype(t, ptype)}
    while True:  # positions only grow, so this ends
        grown = False
        domains: list[dict[str, set[str]]] = []
        for shape in shapes:
            dom = {pname: typed[ptype] for pname, ptype in shape.params}
            for pred, terms in shape.static + shape.fluent:
                for i, t in enumerate(terms):
                    if t in dom:
                        dom[t] = dom[t] & positions.get((pred, i), set())
            domains.append(dom)
            if any(not d for d in dom.values()):
                continue  # no reachable instance (yet)
            for pred, terms in shape.adds:
                for i, t in enumerate(terms):
                    new = dom[t] if t in dom else ({t} if t in objects else set())
                    have = positions.setdefault((pred, i), set())
                    if not new <= have:
                        have |= new
                        grown = True
        if not grown:
            break
    return domains


def estimate_ground_actions(task: Task, keep: Iterable[str] | None = None, cap: int = 10**9) -> int:
    """Ground actions of the sub-task on ``keep`` (all objects when None), estimated as above;
    counts stop at ``cap``."""
    static, shapes = task.per_domain(_shapes)
    objects = task.objects if keep is None else {o: task.objects[o] for o in set(keep) | task.protected_objects
                                                 if o in task.objects}
    facts = _kept_facts(task, objects)
    static_facts = {pred: rows for pred, rows in facts.items() if pred in static}
    total = 0
    for shape, domain in zip(shapes, _parameter_domains(task, shapes, objects, facts)):
        total += _count(shape, {p: sorted(d) for p, d in domain.items()}, static_facts, cap - total)
        if total >= cap:
            return cap
    return total


def _count(shape: _SchemaShape, domain: dict[str, list[str]], facts: dict[str, list[tuple[str, ...]]],
           cap: int) -> int:
    """Bindings of ``shape``'s parameters that satisfy its static literals, times the free domains.

    One function: a join whose index, filter and counting phases share the tables they build."""
    constrained = {t for _, terms in shape.static for t in terms if t.startswith("?")}
    free = 1
    for pname, _ in shape.params:
        if pname not in constrained:
            free *= len(domain[pname])
            if free == 0:
                return 0
    if not shape.static:
        return min(cap, free)
    allowed = {p: set(domain[p]) for p in constrained}
    # join order: fewest facts first; each step looks its facts up by the terms bound before it
    literals = sorted(shape.static, key=lambda lit: len(facts.get(lit[0], ())))
    steps = []
    bound: set[str] = set()
    for pred, terms in literals:
        key_pos = tuple(k for k, t in enumerate(terms) if not t.startswith("?") or t in bound)
        free_pos = tuple((k, t) for k, t in enumerate(terms) if t.startswith("?") and t not in bound)
        rows = [args for args in facts.get(pred, ()) if len(args) == len(terms)]
        # rows whose new arguments a parameter cannot take never join: left out here, once (a
        # check every row passes is not made row by row)
        checks = [(k, allowed[t]) for k, t in free_pos if not _column(rows, k) <= allowed[t]]
        if checks:
            rows = [args for args in rows if all(args[k] in al for k, al in checks)]
        index: dict[tuple, list[tuple[str, ...]]] = {}
        for args in rows:
            index.setdefault(tuple([args[k] for k in key_pos]), []).append(args)
        steps.append((terms, key_pos, index, free_pos))
        bound |= {t for _, t in free_pos}
    # the last step can be counted instead of walked when no parameter repeats in its literal
    last_terms = steps[-1][3]
    countable = len({t for _, t in last_terms}) == len(last_terms)
    count = 0

    def join(i: int, binding: dict[str, str]) -> None:
        nonlocal count
        if count * free >= cap:
            return
        if i == len(steps):
            count += 1
            return
        terms, key_pos, index, free_pos = steps[i]
        key = tuple(binding[terms[k]] if terms[k].startswith("?") else terms[k] for k in key_pos)
        if countable and i == len(steps) - 1:
            count += len(index.get(key, ()))
            return
        for args in index.get(key, ()):
            new = []
            for k, t in free_pos:
                a = args[k]
                cur = binding.get(t)
                if cur is None:
                    if a not in allowed[t]:
                        break
                    binding[t] = a
                    new.append(t)
                elif cur != a:  # the same parameter twice in one literal
                    break
            else:
                join(i + 1, binding)
            for t in new:
                del binding[t]

    join(0, {})
    return min(cap, count * free)

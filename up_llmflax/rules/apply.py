"""Apply relaxation and complementary rules to a task, exactly as ``DESIGN.md`` specifies.

Relaxation (one rule set): the rules run in file order, each on the state the previous rules
left.  For a rule, every binding of its variables is found first — the conjunction of the
``precond`` literals joined over the state, then each ``pre_compute`` lookup in order (a binding
with no matching object is dropped, so the rule does not fire for it) — and then all bindings'
effects are applied: deletes, then adds.

Goal objects and domain constants are protected: they are never deleted and a delete literal
that mentions one is skipped, but the rest of the binding still fires — its add effects too.
The hand-written DifficultLogistics rules rely on this: ``obj(x0) -> remove x0, assert
on-ground(x0), clear(x0)`` only has an effect on the goal packages it cannot remove, which it
puts on the ground, clear, ready to load.  After all rules, facts that mention a removed
object are dropped.

Complementary expansion: for every init fact of a rule's predicate and every (cond, cmpl) pair,
rules with two or more pairs add the ``cmpl`` objects when all ``cond`` objects are in the set;
one-pair rules add them when the ``cond`` objects are *not* all in the set (with cond == cmpl:
"always include").  Both read the set as it was before the pass; one pass, no fixpoint.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from typing import Iterable, Sequence

from ..task.model import Task
from .model import ComplementaryRule, RelaxationRule


@dataclass(frozen=True)
class Relaxed:
    task: Task
    removed: frozenset[str]
    fired: dict  # rule name -> number of bindings applied


def _index(state: Iterable[tuple]) -> dict[str, list[tuple]]:
    by_pred: dict[str, list[tuple]] = defaultdict(list)
    for fact in state:
        by_pred[fact[0]].append(fact[1:])
    return by_pred


def _bindings(rule: RelaxationRule, by_pred: dict[str, list[tuple]]) -> list[dict[int, str]]:
    bindings: list[dict[int, str]] = [{}]
    for pred, idx in rule.precond:
        extended = []
        facts = by_pred.get(pred, ())
        for b in bindings:
            for args in facts:
                nb = dict(b)
                if all(nb.setdefault(i, a) == a for i, a in zip(idx, args)) and len(args) == len(idx):
                    extended.append(nb)
        bindings = extended
        if not bindings:
            return []
    for pred, (i, j) in rule.pre_compute:
        lookup: dict[str, list[str]] = defaultdict(list)
        for args in by_pred.get(pred, ()):
            if len(args) == 2:
                lookup[args[0]].append(args[1])
        extended = []
        for b in bindings:
            for target in lookup.get(b[i], ()):
                if b.get(j, target) == target:
                    nb = dict(b)
                    nb[j] = target
                    extended.append(nb)
        bindings = extended
    return bindings


def apply_relaxation(task: Task, rules: Sequence[RelaxationRule]) -> Relaxed:
    """The relaxed task of ``task`` under one relaxation rule set."""
    state = set(task.init)
    protected = task.protected_objects
    removed: set[str] = set()
    fired: dict[str, int] = {}
    for rule in rules:
        by_pred = _index(state)
        deletes, adds, count = set(), set(), 0
        for b in _bindings(rule, by_pred):
            count += 1
            removed |= {b[i] for i in rule.delete_objects} - protected
            for pred, idx in rule.delete_effects:
                fact = (pred,) + tuple(b[i] for i in idx)
                if not protected.intersection(fact[1:]):
                    deletes.add(fact)
            for pred, idx in rule.add_effects:
                adds.add((pred,) + tuple(b[i] for i in idx))
        state -= deletes
        state |= adds
        fired[rule.name] = count
    init = frozenset(f for f in state if removed.isdisjoint(f[1:]))
    objects = {o: t for o, t in task.objects.items() if o not in removed}
    return Relaxed(task.with_state(objects, init), frozenset(removed), fired)


def complementary_expand(task: Task, objects: Iterable[str], rules: Sequence[ComplementaryRule]) -> frozenset[str]:
    """``Comp(objects)``: the set plus what the complementary rules bring along (one pass)."""
    current = frozenset(objects)
    added: set[str] = set()
    by_pred = task.init_by_predicate()  # computed once: the fallback expands the same task many times
    for rule in rules:
        single = len(rule.pairs) == 1
        for args in by_pred.get(rule.predicate, ()):
            for cond, cmpl in rule.pairs:
                if max(cond + cmpl) >= len(args):
                    continue
                inside = all(args[i] in current for i in cond)
                if inside != single:
                    added.update(args[i] for i in cmpl)
    return current | added

"""The compact task model: an immutable view of a typed STRIPS problem.

A :class:`Task` is what every stage of the pipeline works on.  It is built once per ``solve``
call (from a UP problem by :mod:`up_llmflax.task.from_up`, from PDDL files by
:mod:`up_llmflax.task.from_pddl`) and is cheap to restrict to a subset of its objects.

Derived views that several stages need (facts by predicate, the object adjacency, the schemas
by name) are computed once per task by the task itself; :meth:`Task.per_domain` memoises a
function of the domain part only, shared by every restriction of the task.

Names are canonical PDDL names: lower case, made of ``[a-z0-9_-]``, starting with a letter.
Facts are plain tuples ``(predicate, arg1, arg2, ...)``.  Action schemas reference their
parameters as ``?name`` and domain constants by name.
"""

from __future__ import annotations

import functools
import hashlib
import re
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Iterable, Iterator, Mapping, NamedTuple

Fact = tuple  # (predicate, arg, ...)

ROOT_TYPE = "object"
EQUALITY = "="

_PDDL_KEYWORDS = frozenset(
    {"and", "or", "not", "either", "define", "domain", "problem", "forall", "exists", "when",
     "imply", "increase", "decrease", "assign", "object"}
)
_BAD_CHARS = re.compile(r"[^a-z0-9_-]")


class Literal(NamedTuple):
    """A possibly negated atom.  ``fact[0]`` is the predicate (``"="`` for equality)."""

    positive: bool
    fact: Fact


#: A condition beyond a conjunction of literals, as nested tuples:
#: ``("and", f, ...)``, ``("or", f, ...)``, ``("not", f)``, ``("imply", f, g)``,
#: ``("forall", ((?v, type), ...), f)``, ``("exists", ((?v, type), ...), f)``, ``("lit", Literal)``.
Formula = tuple
#: An effect beyond add/delete lists: ``("add", fact)``, ``("del", fact)``,
#: ``("when", condition, (effect, ...))``, ``("forall", ((?v, type), ...), (effect, ...))``.
Effect = tuple
#: An action's cost: a number, or a static function term ``(function, arg, ...)`` valued by ``Task.numeric``.
Cost = float | tuple


@dataclass(frozen=True, eq=False)
class ActionSchema:
    """A lifted action: typed parameters, a precondition, effects, and possibly a cost.

    ``preconditions``, ``add_effects`` and ``del_effects`` are always there: the STRIPS view that
    analyses work on (for an action with ADL, the top-level literals of its precondition and
    every atom its effects add or delete).  ``condition`` and ``effects`` hold the exact ADL forms
    when the action has them (disjunctions, quantifiers, conditional effects): what the planner
    is given and what plan checking evaluates.  ``cost`` is its action cost (None: no costs).
    """

    name: str
    parameters: tuple[tuple[str, str], ...]  # ((?name, type), ...)
    preconditions: tuple[Literal, ...]
    add_effects: tuple[Fact, ...]
    del_effects: tuple[Fact, ...]
    condition: Formula | None = None
    effects: tuple[Effect, ...] | None = None
    cost: Cost | None = None

    @classmethod
    def from_formulas(cls, name: str, parameters, condition: Formula | None, effects, cost: Cost | None = None):
        """The schema of an action given by its condition and effects in any form: the STRIPS view
        is derived, and ``condition``/``effects`` are kept only where they go beyond STRIPS."""
        effects = tuple(effects)
        adds = tuple(dict.fromkeys(_effect_facts(effects, "add")))
        dels = tuple(dict.fromkeys(_effect_facts(effects, "del")))
        plain_effects = all(e[0] in ("add", "del") for e in effects)
        return cls(name, tuple(parameters), top_literals(condition), adds, dels,
                   condition=None if is_conjunction(condition) else condition,
                   effects=None if plain_effects else effects, cost=cost)

    @property
    def strips(self) -> bool:
        return self.condition is None and self.effects is None

    @functools.cached_property
    def relaxed_view(self) -> "ActionSchema":
        """A STRIPS schema that can do at least what this one can, for analyses that read STRIPS
        (reachability, relaxed plans, grounding estimates): the precondition's top-level literals,
        every effect made unconditional, and each forall effect's variables as extra parameters.
        The schema itself when it is STRIPS already."""
        if self.strips:
            return self
        extra: list[tuple[str, str]] = []
        adds: list[Fact] = []
        dels: list[Fact] = []

        def walk(effects):
            for e in effects:
                if e[0] in ("add", "del"):
                    (adds if e[0] == "add" else dels).append(e[1])
                elif e[0] == "when":
                    walk(e[2])
                else:  # forall
                    extra.extend(v for v in e[1] if v not in extra and v[0] not in dict(self.parameters))
                    walk(e[2])

        walk(self.effects or [("add", f) for f in self.add_effects] + [("del", f) for f in self.del_effects])
        return ActionSchema(self.name, self.parameters + tuple(extra), self.preconditions,
                            tuple(dict.fromkeys(adds)), tuple(dict.fromkeys(dels)), cost=self.cost)

    def constants(self) -> set[str]:
        """Objects the schema names directly (domain constants)."""
        facts = [lit.fact for lit in self.preconditions] + list(self.add_effects) + list(self.del_effects)
        facts += [lit.fact for lit in formula_literals(self.condition)] + list(effect_atoms(self.effects))
        if isinstance(self.cost, tuple):
            facts.append(self.cost)
        bound = {v for v, _ in quantified(self.condition, self.effects)}
        return {a for f in facts for a in f[1:] if not a.startswith("?") and a not in bound}


def ground_fact(fact: Fact, binding: Mapping[str, str]) -> Fact:
    """``fact`` with its variables replaced by their values in ``binding`` (constants stay)."""
    return (fact[0], *(binding.get(a, a) for a in fact[1:]))


def top_literals(condition: Formula | None) -> tuple[Literal, ...]:
    """The literals that must hold whatever else the condition says: its top-level conjuncts."""
    if condition is None:
        return ()
    if condition[0] == "lit":
        return (condition[1],)
    if condition[0] == "and":
        return tuple(c[1] for c in condition[1:] if c[0] == "lit")
    return ()


def conjoin(parts: Iterable[Formula | None]) -> Formula | None:
    """The conjunction of formulas (None standing for ``true``), nested conjunctions flattened."""
    flat: list = []
    for f in parts:
        if f is not None:
            flat.extend(f[1:] if f[0] == "and" else (f,))
    if not flat:
        return None
    return flat[0] if len(flat) == 1 else ("and", *flat)


def is_conjunction(condition: Formula | None) -> bool:
    """True for None, a literal, or a conjunction of literals (what STRIPS allows)."""
    return condition is None or condition[0] == "lit" or \
        (condition[0] == "and" and all(c[0] == "lit" for c in condition[1:]))


def _effect_facts(effects, kind: str):
    """Facts added (``kind="add"``) or deleted by the effects, conditional or not; facts over a
    forall's variables are left out (they are no single fact of the lifted action)."""
    for e in effects:
        if e[0] == kind:
            yield e[1]
        elif e[0] == "when":
            yield from _effect_facts(e[2], kind)
        elif e[0] == "forall":
            bound = {v for v, _ in e[1]}
            yield from (f for f in _effect_facts(e[2], kind) if not bound & set(f[1:]))


def formula_literals(f: Formula | None):
    """Every literal of a formula (through every connective and quantifier)."""
    if f is None:
        return
    if f[0] == "lit":
        yield f[1]
    elif f[0] in ("forall", "exists"):
        yield from formula_literals(f[2])
    else:
        for sub in f[1:]:
            yield from formula_literals(sub)


def effect_atoms(effects: tuple[Effect, ...] | None, conditions: bool = False):
    """Every atom the effects add or delete (and, with ``conditions``, those their conditions read)."""
    for e in effects or ():
        if e[0] in ("add", "del"):
            yield e[1]
        elif e[0] == "when":
            if conditions:
                yield from (lit.fact for lit in formula_literals(e[1]))
            yield from effect_atoms(e[2], conditions)
        elif e[0] == "forall":
            yield from effect_atoms(e[2], conditions)


def quantified(condition: Formula | None, effects: tuple[Effect, ...] | None) -> list[tuple[str, str]]:
    """The variables quantifiers introduce (in the condition and in forall effects)."""
    out: list[tuple[str, str]] = []

    def walk_f(f):
        if f is None or f[0] == "lit":
            return
        if f[0] in ("forall", "exists"):
            out.extend(f[1])
            walk_f(f[2])
        else:
            for sub in f[1:]:
                walk_f(sub)

    def walk_e(es):
        for e in es or ():
            if e[0] == "when":
                walk_f(e[1])
                walk_e(e[2])
            elif e[0] == "forall":
                out.extend(e[1])
                walk_e(e[2])

    walk_f(condition)
    walk_e(effects)
    return out


@dataclass(frozen=True, eq=False)
class Task:
    """A grounded STRIPS problem over typed objects.

    ``objects`` maps every object (constants included) to its type; ``types`` maps every type
    but the root to its parent; ``predicates`` maps a predicate to its argument types.
    """

    domain_name: str
    problem_name: str
    types: Mapping[str, str]
    predicates: Mapping[str, tuple[str, ...]]
    actions: tuple[ActionSchema, ...]
    objects: Mapping[str, str]
    constants: frozenset[str]
    init: frozenset[Fact]
    goal: tuple[Literal, ...]
    #: a goal beyond a conjunction of literals (``goal`` then holds its top-level literals)
    goal_condition: Formula | None = None
    #: values of the static numeric functions action costs refer to: ``(function, arg, ...) -> value``
    numeric: Mapping[tuple, float] = field(default_factory=dict)
    #: the quality metric: ``"total-cost"`` (minimise the sum of action costs) or None
    metric: str | None = None
    #: memo of derived views; only this class reads or writes it
    _memo: dict = field(default_factory=dict, repr=False, compare=False)
    #: memo of functions of the domain part, shared with every restriction of the task
    _domain_memo: dict = field(default_factory=dict, repr=False, compare=False)

    def _memoised(self, key: str, compute: Callable[[], Any]) -> Any:
        if key not in self._memo:
            self._memo[key] = compute()
        return self._memo[key]

    def per_domain(self, fn: Callable[["Task"], Any]) -> Any:
        """``fn(self)``, computed once for the task and all its restrictions; ``fn`` must depend
        only on the domain part (types, predicates, schemas, constants)."""
        if fn not in self._domain_memo:
            self._domain_memo[fn] = fn(self)
        return self._domain_memo[fn]

    # ----------------------------------------------------------------- derived facts
    @property
    def goal_objects(self) -> frozenset[str]:
        """Objects named by the goal."""
        lits = list(self.goal) + list(formula_literals(self.goal_condition))
        bound = {v for v, _ in quantified(self.goal_condition, None)}
        return frozenset(a for lit in lits for a in lit.fact[1:] if a not in bound and not a.startswith("?"))

    @property
    def strips(self) -> bool:
        """Typed STRIPS (with negative preconditions and equality): what every analysis handles exactly."""
        return self.goal_condition is None and all(a.strips for a in self.actions)

    @property
    def analysis_actions(self) -> tuple[ActionSchema, ...]:
        """The actions as STRIPS schemas that can do at least as much (see ``ActionSchema.relaxed_view``):
        what reachability, relaxed plans and grounding estimates read."""
        return tuple(a.relaxed_view for a in self.actions)

    @property
    def has_costs(self) -> bool:
        return self.metric is not None or any(a.cost is not None for a in self.actions)

    @property
    def protected_objects(self) -> frozenset[str]:
        """Objects no pruning may remove: goal objects and domain constants."""
        return self._memoised("protected", lambda: self.goal_objects | self.constants)

    def sorted_init(self) -> tuple[Fact, ...]:
        """The initial facts in sorted order (the order every deterministic reader uses)."""
        return self._memoised("sorted_init", lambda: tuple(sorted(self.init)))

    def init_by_predicate(self) -> Mapping[str, list[tuple[str, ...]]]:
        """Predicate -> the argument tuples of its initial facts."""
        def index():
            by_pred: dict[str, list[tuple[str, ...]]] = {}
            for fact in self.init:
                by_pred.setdefault(fact[0], []).append(fact[1:])
            return by_pred
        return self._memoised("init_by_predicate", index)

    def adjacency(self) -> Mapping[str, frozenset[str]]:
        """Object -> the objects it shares an initial fact with (itself included)."""
        def build():
            adj: dict[str, set[str]] = {}
            for f in self.init:
                for a in f[1:]:
                    adj.setdefault(a, set()).update(f[1:])
            return {o: frozenset(ns) for o, ns in adj.items()}
        return self._memoised("adjacency", build)

    def neighbours(self, objects: Iterable[str]) -> set[str]:
        """Objects that share an initial fact with a member of ``objects`` (members excluded)."""
        adj = self.adjacency()
        members = set(objects)
        out: set[str] = set()
        for o in members:
            out |= adj.get(o, frozenset())
        return out - members

    def schema(self, name: str) -> ActionSchema | None:
        """The action schema called ``name``."""
        return self._memoised("schemas", lambda: {a.name: a for a in self.actions}).get(name)

    def is_subtype(self, sub: str, sup: str) -> bool:
        """True if type ``sub`` equals ``sup`` or descends from it."""
        return is_subtype(sub, sup, self.types)

    def predicates_fingerprint(self) -> str:
        return predicates_fingerprint((name, len(args)) for name, args in self.predicates.items())

    def domain_digest(self) -> str:
        """A digest of the domain part (types, predicates, action schemas): the key of analyses of
        the domain alone, shared by every problem of it."""
        return self.per_domain(_domain_digest)

    # ----------------------------------------------------------------- restriction
    def restrict(self, keep: Iterable[str], name_suffix: str = "") -> "Task":
        """The sub-task on ``keep`` plus the protected objects.

        Keeps only the facts whose arguments are all kept; the goal is unchanged.
        """
        kept = frozenset((set(keep) | self.protected_objects) & self.objects.keys())
        objects = {o: t for o, t in self.objects.items() if o in kept}
        init = frozenset((pred, *args) for pred, rows in self.init_by_predicate().items()
                         for args in rows if kept.issuperset(args))
        numeric = {f: v for f, v in self.numeric.items() if all(a in kept for a in f[1:])} if self.numeric else {}
        return replace(self, objects=objects, init=init, numeric=numeric, _memo={},
                       problem_name=self.problem_name + name_suffix)

    def with_state(self, objects: Mapping[str, str], init: frozenset[Fact]) -> "Task":
        """A copy with other objects and initial facts (used by relaxation); numeric values over
        objects that are gone are dropped with them."""
        numeric = {f: v for f, v in self.numeric.items() if all(a in objects for a in f[1:])} if self.numeric else {}
        return replace(self, objects=dict(objects), init=init, numeric=numeric, _memo={})

    def content_key(self) -> str:
        """A digest of the problem part (objects, initial state, goal) and the domain's predicates:
        equal for equal problems, whatever their names; the key of every per-problem cache."""
        def digest():
            h = hashlib.sha256(self.predicates_fingerprint().encode())
            for part in (sorted(self.objects.items()), list(self.sorted_init()), [tuple(g) for g in self.goal],
                         self.goal_condition, sorted(self.numeric.items())):
                h.update(repr(part).encode())
            return h.hexdigest()
        return self._memoised("content_key", digest)


def type_ancestors(t: str, parents: Mapping[str, str]) -> Iterator[str]:
    """``t``, its parent, its parent's parent, ... up to (not including) the root type; a cycle in
    ``parents`` ends the walk."""
    seen: set[str] = set()
    while t != ROOT_TYPE and t not in seen:
        seen.add(t)
        yield t
        if t not in parents:
            return
        t = parents[t]


def is_subtype(sub: str, sup: str, parents: Mapping[str, str]) -> bool:
    """True if type ``sub`` equals ``sup`` or descends from it under ``parents``."""
    return sup == ROOT_TYPE or sub == sup or sup in type_ancestors(sub, parents)


def _domain_digest(task: Task) -> str:
    h = hashlib.sha256(repr((sorted(task.types.items()), sorted(task.predicates.items()))).encode())
    for a in task.actions:
        h.update(repr((a.name, a.parameters, a.preconditions, a.add_effects, a.del_effects, a.condition,
                       a.effects, a.cost)).encode())
    return h.hexdigest()


def predicates_fingerprint(signature: Iterable[tuple[str, int]]) -> str:
    """A stable fingerprint of a predicate signature: sha256 of sorted ``name/arity`` lines.

    Only names (lower-cased) and arities go in: they are what rules depend on.
    """
    lines = sorted(f"{name.lower()}/{arity}" for name, arity in signature if name != EQUALITY)
    return "sha256:" + hashlib.sha256("\n".join(lines).encode()).hexdigest()[:32]


class NameTable:
    """Maps arbitrary user names to unique canonical PDDL names, and back."""

    def __init__(self, reserved: Iterable[str] = ()):
        self._to_pddl: dict[object, str] = {}
        self.from_pddl: dict[str, object] = {}
        self._used = set(reserved)

    def add(self, key: object, raw_name: str) -> str:
        if key in self._to_pddl:
            return self._to_pddl[key]
        name = canonical_name(raw_name)
        candidate, n = name, 1
        while candidate in self._used:
            candidate = f"{name}_{n}"
            n += 1
        self._used.add(candidate)
        self._to_pddl[key] = candidate
        self.from_pddl[candidate] = key
        return candidate

    def __getitem__(self, key: object) -> str:
        return self._to_pddl[key]

    def __contains__(self, key: object) -> bool:
        return key in self._to_pddl


def canonical_name(raw: str) -> str:
    """Lower-case, PDDL-safe version of ``raw`` (collisions are handled by :class:`NameTable`)."""
    name = _BAD_CHARS.sub("_", raw.lower())
    if not name or not name[0].isalpha():
        name = "n" + name
    if name in _PDDL_KEYWORDS:
        name = name + "_"
    return name

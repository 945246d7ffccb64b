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


@dataclass(frozen=True, eq=False)
class ActionSchema:
    """A lifted STRIPS action: typed parameters, a conjunctive precondition, add/delete lists."""

    name: str
    parameters: tuple[tuple[str, str], ...]  # ((?name, type), ...)
    preconditions: tuple[Literal, ...]
    add_effects: tuple[Fact, ...]
    del_effects: tuple[Fact, ...]

    def constants(self) -> set[str]:
        """Objects the schema names directly (domain constants)."""
        facts = [lit.fact for lit in self.preconditions] + list(self.add_effects) + list(self.del_effects)
        return {a for f in facts for a in f[1:] if not a.startswith("?")}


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
        return frozenset(a for lit in self.goal for a in lit.fact[1:])

    @property
    def protected_objects(self) -> frozenset[str]:
        """Objects no pruning may remove: goal objects and domain constants."""
        return self._memoised("protected", lambda: self.goal_objects | self.constants)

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

    @property
    def uses_negative_preconditions(self) -> bool:
        return any(not lit.positive and lit.fact[0] != EQUALITY
                   for a in self.actions for lit in a.preconditions)

    @property
    def uses_equality(self) -> bool:
        return any(lit.fact[0] == EQUALITY for a in self.actions for lit in a.preconditions)

    def is_subtype(self, sub: str, sup: str) -> bool:
        """True if type ``sub`` equals ``sup`` or descends from it."""
        return is_subtype(sub, sup, self.types)

    def predicates_fingerprint(self) -> str:
        return predicates_fingerprint((name, len(args)) for name, args in self.predicates.items())

    # ----------------------------------------------------------------- restriction
    def restrict(self, keep: Iterable[str], name_suffix: str = "") -> "Task":
        """The sub-task on ``keep`` plus the protected objects.

        Keeps only the facts whose arguments are all kept; the goal is unchanged.
        """
        kept = set(keep) | self.protected_objects
        kept &= self.objects.keys()
        objects = {o: t for o, t in self.objects.items() if o in kept}
        init = frozenset(f for f in self.init if all(a in kept for a in f[1:]))
        return replace(self, objects=objects, init=init, _memo={}, problem_name=self.problem_name + name_suffix)

    def with_state(self, objects: Mapping[str, str], init: frozenset[Fact]) -> "Task":
        """A copy with other objects and initial facts (used by relaxation)."""
        return replace(self, objects=dict(objects), init=init, _memo={})

    def content_key(self) -> str:
        """A digest of the problem part (objects, initial state, goal) and the domain's predicates:
        equal for equal problems, whatever their names; the key of every per-problem cache."""
        def digest():
            h = hashlib.sha256(self.predicates_fingerprint().encode())
            for part in (sorted(self.objects.items()), sorted(self.init), [tuple(g) for g in self.goal]):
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


def canonical_name(raw: str) -> str:
    """Lower-case, PDDL-safe version of ``raw`` (collisions are handled by :class:`NameTable`)."""
    name = _BAD_CHARS.sub("_", raw.lower())
    if not name or not name[0].isalpha():
        name = "n" + name
    if name in _PDDL_KEYWORDS:
        name = name + "_"
    return name

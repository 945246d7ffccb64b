"""The compact task model: an immutable view of a typed STRIPS problem.

A :class:`Task` is what every stage of the pipeline works on.  It is built once per ``solve``
call (from a UP problem by :mod:`up_llmflax.from_up`, from PDDL files by
:mod:`up_llmflax.from_pddl`) and is cheap to restrict to a subset of its objects.

Names are canonical PDDL names: lower case, made of ``[a-z0-9_-]``, starting with a letter.
Facts are plain tuples ``(predicate, arg1, arg2, ...)``.  Action schemas reference their
parameters as ``?name`` and domain constants by name.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field, replace
from typing import Iterable, Mapping, NamedTuple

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
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    # ----------------------------------------------------------------- derived facts
    @property
    def goal_objects(self) -> frozenset[str]:
        """Objects named by the goal."""
        return frozenset(a for lit in self.goal for a in lit.fact[1:])

    @property
    def protected_objects(self) -> frozenset[str]:
        """Objects no pruning may remove: goal objects and domain constants."""
        if "protected" not in self._cache:
            self._cache["protected"] = self.goal_objects | self.constants
        return self._cache["protected"]

    @property
    def uses_negative_preconditions(self) -> bool:
        return any(not lit.positive and lit.fact[0] != EQUALITY
                   for a in self.actions for lit in a.preconditions)

    @property
    def uses_equality(self) -> bool:
        return any(lit.fact[0] == EQUALITY for a in self.actions for lit in a.preconditions)

    def is_subtype(self, sub: str, sup: str) -> bool:
        """True if type ``sub`` equals ``sup`` or descends from it."""
        seen = 0
        while sub != sup:
            if sub == ROOT_TYPE or sub not in self.types or seen > len(self.types):
                return sup == ROOT_TYPE
            sub = self.types[sub]
            seen += 1
        return True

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
        return replace(self, objects=objects, init=init, _cache=self._domain_cache(),
                       problem_name=self.problem_name + name_suffix)

    def with_state(self, objects: Mapping[str, str], init: frozenset[Fact]) -> "Task":
        """A copy with other objects and initial facts (used by relaxation)."""
        return replace(self, objects=dict(objects), init=init, _cache=self._domain_cache())

    def _domain_cache(self) -> dict:
        """Cache entries that depend only on the domain part, shared by restricted copies."""
        return {k: v for k, v in self._cache.items() if k.startswith("domain")}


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

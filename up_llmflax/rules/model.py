"""Relaxation and complementary rules: the data model (see ``DESIGN.md`` for the semantics).

Rule indices are variables x0, x1, ...; ``precond`` is a conjunctive query binding them;
``pre_compute`` ``{p: [i, j]}`` binds x_j to the objects with ``p(x_i, x_j)``.  A complementary
rule pairs ``cond`` and ``cmpl`` argument positions of one predicate.  Reading, checking and
writing rule files is :mod:`.artifact`; applying rules to a task is :mod:`.apply`; rules in
words is :mod:`.describe`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Mapping

SCHEMA_VERSION = 1
FORMAT = "llmflax-rules"


@dataclass(frozen=True)
class RelaxationRule:
    name: str
    precond: tuple[tuple[str, tuple[int, ...]], ...]
    pre_compute: tuple[tuple[str, tuple[int, int]], ...]
    delete_objects: tuple[int, ...]
    delete_effects: tuple[tuple[str, tuple[int, ...]], ...]
    add_effects: tuple[tuple[str, tuple[int, ...]], ...]

    def to_json(self) -> dict:
        return {
            "pre_compute": {p: list(i) for p, i in self.pre_compute},
            "precond": {p: list(i) for p, i in self.precond},
            "delete_objects": list(self.delete_objects),
            "delete_effects": {p: list(i) for p, i in self.delete_effects},
            "add_effects": {p: list(i) for p, i in self.add_effects},
        }

    def content_key(self) -> str:
        """Identity modulo the rule's name (used to find duplicates)."""
        return json.dumps(self.to_json(), sort_keys=True)

    def literals(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        """Every (predicate, indices) the rule mentions: precond, pre_compute, then the effects."""
        return self.precond + self.pre_compute + self.delete_effects + self.add_effects


@dataclass(frozen=True)
class ComplementaryRule:
    predicate: str
    pairs: tuple[tuple[tuple[int, ...], tuple[int, ...]], ...]  # (cond, cmpl)

    def to_json(self) -> dict:
        return {"cond": [list(c) for c, _ in self.pairs], "cmpl": [list(m) for _, m in self.pairs]}


@dataclass(frozen=True)
class RuleSet:
    """What the planner uses: relaxation levels and complementary rules, plus where they came from."""

    relaxation: tuple[tuple[RelaxationRule, ...], ...] = ()
    complementary: tuple[ComplementaryRule, ...] = ()
    domain_name: str | None = None
    fingerprint: str | None = None
    provenance: Mapping[str, Any] = field(default_factory=dict)
    source: str = "<memory>"
    predicates: Mapping[str, int] | None = None  # the domain's name -> arity, when known

    @property
    def empty(self) -> bool:
        return not any(self.relaxation) and not self.complementary

    def to_artifact(self) -> dict:
        return {
            "format": FORMAT,
            "schema_version": SCHEMA_VERSION,
            "domain": {"name": self.domain_name or "unknown", "predicates_fingerprint": self.fingerprint or "",
                       **({"predicates": dict(sorted(self.predicates.items()))} if self.predicates else {})},
            "provenance": dict(self.provenance),
            "relaxation": [{r.name: r.to_json() for r in level} for level in self.relaxation],
            "complementary": {r.predicate: r.to_json() for r in self.complementary},
        }

    def to_flax(self) -> tuple[list[dict], dict]:
        """Plain Flax JSON: one relaxation dict per level, and the complementary dict."""
        art = self.to_artifact()
        return art["relaxation"], art["complementary"]


EMPTY_RULES = RuleSet(source="<no rules>")

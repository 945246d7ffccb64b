"""Rules in words, with the domain's types: "for every obstacle x0, pos x1 with islight(x0) and ...: ...".

The one renderer of rules, used by ``rules generate`` and ``rules validate --explain``; without the
domain's signatures every variable reads as an ``object``.
"""

from __future__ import annotations

from typing import Mapping

from .model import ComplementaryRule, RelaxationRule


def _var_types(rule: RelaxationRule, signatures: Mapping[str, tuple[str, ...]]) -> dict[int, str]:
    types: dict[int, str] = {}
    for pred, idx in rule.literals():
        for pos, var in enumerate(idx):
            sig = signatures.get(pred, ())
            if var not in types and pos < len(sig):
                types[var] = sig[pos]
    return types


def _lit(pred: str, idx) -> str:
    return f"{pred}({', '.join(f'x{i}' for i in idx)})"


def describe_relaxation(rule: RelaxationRule, signatures: Mapping[str, tuple[str, ...]]) -> str:
    types = _var_types(rule, signatures)
    bound = sorted({i for _, idx in rule.precond for i in idx} | {j for _, (_, j) in rule.pre_compute})
    who = ", ".join(f"{types.get(i, 'object')} x{i}" for i in bound)
    cond = " and ".join(_lit(p, i) for p, i in rule.precond + rule.pre_compute)
    acts = []
    if rule.delete_objects:
        acts.append("remove " + ", ".join(f"x{i}" for i in rule.delete_objects))
    if rule.delete_effects:
        acts.append("make false " + ", ".join(_lit(p, i) for p, i in rule.delete_effects))
    if rule.add_effects:
        acts.append("make true " + ", ".join(_lit(p, i) for p, i in rule.add_effects))
    return f"for every {who} with {cond}: {'; '.join(acts) or 'do nothing'}"


def describe_complementary(rule: ComplementaryRule, signatures: Mapping[str, tuple[str, ...]]) -> str:
    """E.g. ``oat(obstacle, pos): a kept obstacle brings its pos; a kept pos brings its obstacle``."""
    sig = signatures.get(rule.predicate, ())

    def args(positions) -> str:
        return " and ".join(sig[p] if p < len(sig) else f"argument {p}" for p in positions)

    head = f"{rule.predicate}({', '.join(sig)})"
    if len(rule.pairs) == 1:
        c, m = rule.pairs[0]
        if c == m:
            return f"{head}: always keep the {args(c)} of every {rule.predicate} fact"
        return f"{head}: when the {args(c)} is left out, keep its {args(m)}"
    return f"{head}: " + "; ".join(f"a kept {args(c)} brings its {args(m)}" for c, m in rule.pairs)

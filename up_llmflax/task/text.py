"""A task as compact text for a language model (Stage 2 recovery, Stage 3 scoring).

Facts are grouped by predicate, one line each, arguments separated by spaces and facts by
``;`` — ``oat: o1 p3_4; o2 p5_5`` — which is about half the size of PDDL's
``(oat o1 p3_4) (oat o2 p5_5)``.  Every function takes a character budget and says how much it
left out, so prompts can be fitted to a context window and a time budget.
"""

from __future__ import annotations

from typing import Any, Collection, Iterable

from .model import Fact, Task


def goal_text(task: Task) -> str:
    return "; ".join(("" if lit.positive else "not ") + " ".join(lit.fact) for lit in task.goal)


def objects_text(task: Task, names: Iterable[str]) -> str:
    """``type: a b c`` lines for ``names``, grouped by type."""
    by_type: dict[str, list[str]] = {}
    for n in sorted(names):
        by_type.setdefault(task.objects.get(n, "object"), []).append(n)
    return "\n".join(f"{t}: {' '.join(ns)}" for t, ns in sorted(by_type.items()))


def facts_text(facts: Iterable[Fact], max_chars: int | None = None) -> tuple[str, int, int]:
    """Facts grouped by predicate; returns (text, facts written, facts left out for the budget)."""
    by_pred: dict[str, list[str]] = {}
    for f in sorted(facts):
        by_pred.setdefault(f[0], []).append(" ".join(f[1:]))
    lines, written, left_out, size = [], 0, 0, 0
    for pred, items in sorted(by_pred.items()):
        if not items or items == [""]:
            line, n = pred, len(items)
        else:
            line, n = f"{pred}: " + "; ".join(items), len(items)
        if max_chars is not None and size + len(line) + 1 > max_chars:
            # keep as many of this predicate's facts as fit, then stop
            room = max_chars - size - len(pred) - 3
            kept = []
            for it in items:
                if room - len(it) - 2 < 0:
                    break
                kept.append(it)
                room -= len(it) + 2
            if kept:
                lines.append(f"{pred}: " + "; ".join(kept))
            written += len(kept)
            left_out += n - len(kept)
            size = max_chars
            continue
        lines.append(line)
        written += n
        size += len(line) + 1
    return "\n".join(lines), written, left_out


def facts_about(task: Task, objects: Iterable[str]) -> list[Fact]:
    """Initial facts that mention at least one of ``objects``, those with more of them first."""
    wanted = set(objects)
    scored = [(-sum(a in wanted for a in f[1:]), f) for f in task.init if any(a in wanted for a in f[1:])]
    return [f for _, f in sorted(scored)]


#: above this many candidates the answer schema lists none (a grammar with thousands of alternatives
#: is slow to build); the names are still checked against the candidates afterwards
MAX_ENUM = 500


def names_schema(key: str, candidates: Collection[str], max_items: int) -> dict:
    """The schema of an answer ``{key: [object name, ...]}``, names limited to ``candidates``."""
    items: dict[str, Any] = {"type": "string"}
    if len(candidates) <= MAX_ENUM:
        items["enum"] = sorted(candidates)
    return {"type": "object", "required": [key],
            "properties": {key: {"type": "array", "items": items, "maxItems": max_items}}}


def names_from_answer(data: Any, key: str, valid: Collection[str]) -> tuple[list[str], int] | None:
    """The valid, distinct names of an answer ``{key: [...]}`` (or of its first list, or of a bare
    list), in order, and how many entries were dropped; None when the answer holds no list."""
    if isinstance(data, dict):
        data = data.get(key, next((v for v in data.values() if isinstance(v, list)), None))
    if not isinstance(data, list):
        return None
    names: list[str] = []
    dropped = 0
    for item in data:
        name = str(item).strip().lower() if isinstance(item, (str, int)) else None
        if name in valid and name not in names:
            names.append(name)
        else:
            dropped += 1
    return names, dropped

"""Write a :class:`~up_llmflax.task.Task` as PDDL text, directly from its tuples.

UP's ``PDDLWriter`` takes seconds on a 15x15 MazeNamo problem because it walks the grounded
initial state; a sub-task is written here in milliseconds.  Domain text depends only on the
schemas and is cached on the task.
"""

from __future__ import annotations

from collections import defaultdict

from .model import ROOT_TYPE, Literal, Task, type_ancestors


def _atom(fact) -> str:
    return "(" + " ".join(fact) + ")"


def _literal(lit: Literal) -> str:
    return _atom(lit.fact) if lit.positive else f"(not {_atom(lit.fact)})"


def _typed_list(pairs, typed: bool) -> str:
    """``a b - t1 c - t2`` from ``[(a, t1), (b, t1), (c, t2)]`` grouped by type."""
    if not typed:
        return " ".join(name for name, _ in pairs)
    groups: dict[str, list[str]] = defaultdict(list)
    for name, typ in pairs:
        groups[typ].append(name)
    return " ".join(" ".join(names) + f" - {typ}" for typ, names in groups.items())


def _is_typed(task: Task) -> bool:
    return bool(task.types) or any(t != ROOT_TYPE for t in task.objects.values())


def _types_parents_first(task: Task) -> list[tuple[str, str]]:
    """(type, parent) pairs ordered by depth, so every parent is declared before its children."""
    return sorted(task.types.items(), key=lambda tp: (len(list(type_ancestors(tp[0], task.types))), tp[0]))


def domain_pddl(task: Task) -> str:
    """The domain of ``task`` as PDDL text (computed once for a task and all its restrictions)."""
    return task.per_domain(domain_text)


def domain_text(task: Task) -> str:
    """The domain of ``task`` as PDDL text, written afresh (:func:`domain_pddl` memoises it)."""
    typed = _is_typed(task)
    reqs = [":strips"]
    if typed:
        reqs.append(":typing")
    if task.uses_negative_preconditions:
        reqs.append(":negative-preconditions")
    if task.uses_equality:
        reqs.append(":equality")
    out = [f"(define (domain {task.domain_name or 'domain'})", f"  (:requirements {' '.join(reqs)})"]
    if typed:
        out.append("  (:types " + _typed_list(_types_parents_first(task), True) + ")")
    if task.constants:
        consts = sorted((c, task.objects[c]) for c in task.constants)
        out.append("  (:constants " + _typed_list(consts, typed) + ")")
    out.append("  (:predicates")
    for name, arg_types in task.predicates.items():
        params = [(f"?a{i}", t) for i, t in enumerate(arg_types)]
        out.append(f"    ({name}{' ' if params else ''}{_typed_list(params, typed)})")
    out.append("  )")
    for act in task.actions:
        out.append(f"  (:action {act.name}")
        out.append(f"    :parameters ({_typed_list(act.parameters, typed)})")
        pre = " ".join(_literal(lit) for lit in act.preconditions)
        out.append(f"    :precondition (and {pre})")
        eff = " ".join([_atom(f) for f in act.add_effects] +
                       [f"(not {_atom(f)})" for f in act.del_effects])
        out.append(f"    :effect (and {eff}))")
    out.append(")")
    return "\n".join(out) + "\n"


def problem_pddl(task: Task) -> str:
    """The problem part of ``task`` (objects, init, goal) as PDDL text."""
    typed = _is_typed(task)
    objs = [(o, t) for o, t in task.objects.items() if o not in task.constants]
    lines = [f"(define (problem {task.problem_name})", f"  (:domain {task.domain_name or 'domain'})",
             "  (:objects " + _typed_list(objs, typed) + ")", "  (:init"]
    lines.extend("    " + _atom(f) for f in sorted(task.init))
    lines.append("  )")
    goal = " ".join(_literal(lit) for lit in task.goal)
    lines.append(f"  (:goal (and {goal}))")
    lines.append(")")
    return "\n".join(lines) + "\n"


__all__ = ["domain_pddl", "problem_pddl"]

"""Write a :class:`~up_llmflax.task.Task` as PDDL text, directly from its tuples.

UP's ``PDDLWriter`` takes seconds on a 15x15 MazeNamo problem because it walks the grounded
initial state; a sub-task is written here in milliseconds.  Domain text depends only on the
schemas and is cached on the task.  ADL conditions and effects and action costs are written as
they are (Fast Downward handles them), with the requirements they need.
"""

from __future__ import annotations

from collections import defaultdict

from .model import EQUALITY, ROOT_TYPE, Literal, Task, formula_literals, type_ancestors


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


def _formula(f, typed: bool) -> str:
    kind = f[0]
    if kind == "lit":
        return _literal(f[1])
    if kind in ("and", "or"):
        return f"({kind} " + " ".join(_formula(g, typed) for g in f[1:]) + ")"
    if kind == "not":
        return f"(not {_formula(f[1], typed)})"
    if kind == "imply":
        return f"(imply {_formula(f[1], typed)} {_formula(f[2], typed)})"
    return f"({kind} ({_typed_list(f[1], typed)}) {_formula(f[2], typed)})"  # forall / exists


def _effect(e, typed: bool) -> str:
    if e[0] == "add":
        return _atom(e[1])
    if e[0] == "del":
        return f"(not {_atom(e[1])})"
    inner = " ".join(_effect(x, typed) for x in e[2])
    if e[0] == "when":
        return f"(when {_formula(e[1], typed)} (and {inner}))"
    return f"(forall ({_typed_list(e[1], typed)}) (and {inner}))"


def _requirements(task: Task, typed: bool) -> list[str]:
    reqs = [":strips"]
    if typed:
        reqs.append(":typing")
    lits = [lit for a in task.actions for lit in list(a.preconditions) + list(formula_literals(a.condition))]
    lits += list(task.goal) + list(formula_literals(task.goal_condition))
    if any(not lit.positive and lit.fact[0] != EQUALITY for lit in lits):
        reqs.append(":negative-preconditions")
    if any(lit.fact[0] == EQUALITY for lit in lits):
        reqs.append(":equality")
    if not task.strips:
        reqs.append(":adl")
    if task.has_costs:
        reqs.append(":action-costs")
    return reqs


def _action(act, typed: bool) -> list[str]:
    out = [f"  (:action {act.name}", f"    :parameters ({_typed_list(act.parameters, typed)})"]
    if act.condition is not None:
        out.append(f"    :precondition {_formula(act.condition, typed)}")
    else:
        out.append(f"    :precondition (and {' '.join(_literal(lit) for lit in act.preconditions)})")
    if act.effects is not None:
        eff = [_effect(e, typed) for e in act.effects]
    else:
        eff = [_atom(f) for f in act.add_effects] + [f"(not {_atom(f)})" for f in act.del_effects]
    if act.cost is not None:
        amount = _number(act.cost) if not isinstance(act.cost, tuple) else _atom(act.cost)
        eff.append(f"(increase (total-cost) {amount})")
    out.append(f"    :effect (and {' '.join(eff)}))")
    return out


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else repr(float(x))


def domain_text(task: Task) -> str:
    """The domain of ``task`` as PDDL text, written afresh (:func:`domain_pddl` memoises it)."""
    typed = _is_typed(task)
    out = [f"(define (domain {task.domain_name or 'domain'})",
           f"  (:requirements {' '.join(_requirements(task, typed))})"]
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
    if task.has_costs:
        functions = {a.cost[0]: len(a.cost) - 1 for a in task.actions if isinstance(a.cost, tuple)}
        decl = " ".join(f"({f} {' '.join(f'?a{i}' for i in range(n))})" if n else f"({f})"
                        for f, n in sorted(functions.items()))
        out.append(f"  (:functions (total-cost) - number {decl + ' - number' if decl else ''})")
    for act in task.actions:
        out += _action(act, typed)
    out.append(")")
    return "\n".join(out) + "\n"


def problem_pddl(task: Task) -> str:
    """The problem part of ``task`` (objects, init, goal) as PDDL text."""
    typed = _is_typed(task)
    objs = [(o, t) for o, t in task.objects.items() if o not in task.constants]
    lines = [f"(define (problem {task.problem_name})", f"  (:domain {task.domain_name or 'domain'})",
             "  (:objects " + _typed_list(objs, typed) + ")", "  (:init"]
    lines.extend("    " + _atom(f) for f in task.sorted_init())
    if task.has_costs:
        lines.append("    (= (total-cost) 0)")
        lines.extend(f"    (= {_atom(f)} {_number(v)})" for f, v in sorted(task.numeric.items()))
    lines.append("  )")
    if task.goal_condition is not None:
        lines.append(f"  (:goal {_formula(task.goal_condition, typed)})")
    else:
        lines.append(f"  (:goal (and {' '.join(_literal(lit) for lit in task.goal)}))")
    if task.has_costs:
        lines.append("  (:metric minimize (total-cost))")
    lines.append(")")
    return "\n".join(lines) + "\n"


__all__ = ["domain_pddl", "problem_pddl"]

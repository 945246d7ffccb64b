"""Check a plan against a :class:`~up_llmflax.task.model.Task` by simulating it.

Every plan the pipeline returns is checked here against the *full* task (pruned and relaxed
tasks prove nothing).  Tests additionally check plans with UP's own validator.  ADL conditions
are evaluated with quantifiers ranging over the task's objects of the quantified type;
conditional effects read the state before the action; an atom both deleted and added ends up
true (as Fast Downward has it).  With action costs the check also sums the plan's cost.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import product

from .model import EQUALITY, ActionSchema, Task, ground_fact


@dataclass(frozen=True)
class PlanCheck:
    valid: bool
    message: str = ""
    failed_step: int | None = None
    cost: float | None = None  # the plan's cost, when the task has action costs

    def __bool__(self) -> bool:
        return self.valid


def _holds_literal(lit, binding, state) -> bool:
    g = ground_fact(lit.fact, binding)
    holds = (g[1] == g[2]) if g[0] == EQUALITY else (g in state)
    return holds == lit.positive


def _instances(task: Task, variables, binding):
    """Bindings of quantified ``variables`` (extending ``binding``) over the task's objects."""
    domains = [[o for o, t in task.objects.items() if task.is_subtype(t, vt)] for _, vt in variables]
    for combo in product(*domains):
        yield {**binding, **{v: o for (v, _), o in zip(variables, combo)}}


def holds(task: Task, f, binding: Mapping[str, str], state) -> bool:
    """The truth of formula ``f`` under ``binding`` in ``state``."""
    kind = f[0]
    if kind == "lit":
        return _holds_literal(f[1], binding, state)
    if kind == "and":
        return all(holds(task, g, binding, state) for g in f[1:])
    if kind == "or":
        return any(holds(task, g, binding, state) for g in f[1:])
    if kind == "not":
        return not holds(task, f[1], binding, state)
    if kind == "imply":
        return not holds(task, f[1], binding, state) or holds(task, f[2], binding, state)
    if kind == "forall":
        return all(holds(task, f[2], b, state) for b in _instances(task, f[1], binding))
    if kind == "exists":
        return any(holds(task, f[2], b, state) for b in _instances(task, f[1], binding))
    raise ValueError(f"unknown connective {kind!r}")


def _effects(task: Task, effects, binding, state, adds: set, dels: set) -> None:
    for e in effects:
        if e[0] == "add":
            adds.add(ground_fact(e[1], binding))
        elif e[0] == "del":
            dels.add(ground_fact(e[1], binding))
        elif e[0] == "when":
            if holds(task, e[1], binding, state):
                _effects(task, e[2], binding, state, adds, dels)
        else:  # forall
            for b in _instances(task, e[1], binding):
                _effects(task, e[2], b, state, adds, dels)


def _cost(task: Task, act: ActionSchema, binding) -> float:
    if act.cost is None:
        return 0.0
    if not isinstance(act.cost, tuple):
        return float(act.cost)
    term = ground_fact(act.cost, binding)
    if term not in task.numeric:
        raise KeyError(" ".join(term))
    return task.numeric[term]


def check_plan(task: Task, steps: Sequence[tuple[str, ...]], states: list[frozenset] | None = None) -> PlanCheck:
    """Simulate ``steps`` (``(action, arg, ...)``) from ``task.init``; check the goal at the end.

    ``states``, if given, receives the initial state and the state after each applied step.
    """
    state = set(task.init)
    cost = 0.0
    if states is not None:
        states.append(frozenset(state))
    for i, step in enumerate(steps):
        act = task.schema(step[0])
        if act is None:
            return PlanCheck(False, f"step {i}: unknown action '{step[0]}'", i)
        args = step[1:]
        if len(args) != len(act.parameters):
            return PlanCheck(False, f"step {i}: '{step[0]}' takes {len(act.parameters)} arguments, got {len(args)}", i)
        binding = {}
        for (pname, ptype), obj in zip(act.parameters, args):
            if obj not in task.objects:
                return PlanCheck(False, f"step {i}: unknown object '{obj}'", i)
            if not task.is_subtype(task.objects[obj], ptype):
                return PlanCheck(False, f"step {i}: object '{obj}' of type {task.objects[obj]} does not fit {pname} - {ptype}", i)
            binding[pname] = obj
        shown = " ".join(step)
        for lit in act.preconditions:
            if not _holds_literal(lit, binding, state):
                g = " ".join(ground_fact(lit.fact, binding))
                return PlanCheck(False, f"step {i} ({shown}): precondition {'' if lit.positive else 'not '}({g}) does not hold", i)
        if act.condition is not None and not holds(task, act.condition, binding, state):
            return PlanCheck(False, f"step {i} ({shown}): its precondition does not hold", i)
        try:
            cost += _cost(task, act, binding)
        except KeyError as exc:
            return PlanCheck(False, f"step {i} ({shown}): the initial state gives no value for ({exc.args[0]})", i)
        if act.effects is not None:
            adds, dels = set(), set()
            _effects(task, act.effects, binding, state, adds, dels)
        else:
            adds = {ground_fact(f, binding) for f in act.add_effects}
            dels = {ground_fact(f, binding) for f in act.del_effects}
        state.difference_update(dels)
        state.update(adds)
        if states is not None:
            states.append(frozenset(state))
    for lit in task.goal:
        if not _holds_literal(lit, {}, state):
            g = lit.fact
            return PlanCheck(False, f"goal {'' if lit.positive else 'not '}({' '.join(g)}) does not hold after the plan")
    if task.goal_condition is not None and not holds(task, task.goal_condition, {}, state):
        return PlanCheck(False, "the goal does not hold after the plan")
    return PlanCheck(True, cost=cost if task.has_costs else None)

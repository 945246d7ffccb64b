"""Check a plan against a :class:`~up_llmflax.task.Task` by simulating it.

Every plan the pipeline returns is checked here against the *full* task (pruned and relaxed
tasks prove nothing).  Tests additionally check plans with UP's own validator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from .model import EQUALITY, Task


@dataclass(frozen=True)
class PlanCheck:
    valid: bool
    message: str = ""
    failed_step: int | None = None

    def __bool__(self) -> bool:
        return self.valid


def check_plan(task: Task, steps: Sequence[tuple[str, ...]], states: list[frozenset] | None = None) -> PlanCheck:
    """Simulate ``steps`` (``(action, arg, ...)``) from ``task.init``; check the goal at the end.

    ``states``, if given, receives the initial state and the state after each applied step.
    """
    state = set(task.init)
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

        def ground(fact):
            return (fact[0],) + tuple(binding.get(a, a) for a in fact[1:])

        for lit in act.preconditions:
            g = ground(lit.fact)
            holds = (g[1] == g[2]) if g[0] == EQUALITY else (g in state)
            if holds != lit.positive:
                shown = " ".join(g)
                return PlanCheck(False, f"step {i} ({' '.join(step)}): precondition {'' if lit.positive else 'not '}({shown}) does not hold", i)
        state.difference_update(ground(f) for f in act.del_effects)
        state.update(ground(f) for f in act.add_effects)
        if states is not None:
            states.append(frozenset(state))
    for lit in task.goal:
        g = lit.fact
        holds = (g[1] == g[2]) if g[0] == EQUALITY else (g in state)
        if holds != lit.positive:
            return PlanCheck(False, f"goal {'' if lit.positive else 'not '}({' '.join(g)}) does not hold after the plan")
    return PlanCheck(True)

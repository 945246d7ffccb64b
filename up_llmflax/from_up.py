"""Build a :class:`~up_llmflax.task.Task` from a unified-planning ``Problem``.

Reads ``explicit_initial_values`` (never ``initial_values``, which grounds every fluent and
costs seconds on a 15x15 MazeNamo problem).  Anything outside typed STRIPS with negative
preconditions and equality raises :class:`UnsupportedProblemError` naming the construct.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Sequence

from .errors import UnsupportedProblemError
from .task import EQUALITY, ROOT_TYPE, ActionSchema, Literal, NameTable, Task


@dataclass(frozen=True)
class UPMapping:
    """How canonical task names map back to UP objects and actions."""

    objects: dict[str, Any]
    actions: dict[str, Any]

    def to_up_plan(self, problem, steps: Sequence[tuple[str, ...]]):
        """A UP ``SequentialPlan`` for ``steps`` of ``(action, arg, ...)`` canonical names."""
        from unified_planning.plans import ActionInstance, SequentialPlan

        em = problem.environment.expression_manager
        instances = [
            ActionInstance(self.actions[step[0]], [em.ObjectExp(self.objects[a]) for a in step[1:]])
            for step in steps
        ]
        return SequentialPlan(instances, problem.environment)


def task_from_up(problem) -> tuple[Task, UPMapping]:
    """Convert ``problem``; raise :class:`UnsupportedProblemError` for unsupported features."""
    from unified_planning.model import InstantaneousAction

    types = NameTable(reserved={ROOT_TYPE})
    type_parent: dict[str, str] = {}

    def type_name(t) -> str:
        if not t.is_user_type():
            raise UnsupportedProblemError(f"type {t} is not a user type (only object types are supported)")
        if t.name.lower() == ROOT_TYPE:
            return ROOT_TYPE
        if t in types._to_pddl:
            return types[t]
        name = types.add(t, t.name)
        type_parent[name] = type_name(t.father) if t.father is not None else ROOT_TYPE
        return name

    for t in problem.user_types:
        type_name(t)

    objects = NameTable()
    obj_types: dict[str, str] = {}
    for o in problem.all_objects:
        obj_types[objects.add(o, o.name)] = type_name(o.type)

    preds = NameTable(reserved={EQUALITY})
    predicates: dict[str, tuple[str, ...]] = {}
    fluent_by_name = {}
    for f in problem.fluents:
        if not f.type.is_bool_type():
            raise UnsupportedProblemError(f"fluent '{f.name}' has type {f.type}; only boolean fluents are supported")
        name = preds.add(f, f.name)
        predicates[name] = tuple(type_name(p.type) for p in f.signature)
        fluent_by_name[name] = f

    def term(arg, params: dict) -> str:
        if arg.is_parameter_exp():
            return params[arg.parameter().name]
        if arg.is_object_exp():
            return objects[arg.object()]
        raise UnsupportedProblemError(f"argument '{arg}' is neither a parameter nor an object")

    def atom(node, params: dict) -> tuple:
        return (preds[node.fluent()],) + tuple(term(a, params) for a in node.args)

    def literals(node, params: dict, where: str) -> list[Literal]:
        if node.is_and():
            return [lit for a in node.args for lit in literals(a, params, where)]
        if node.is_true():
            return []
        positive = True
        if node.is_not():
            positive, node = False, node.arg(0)
        if node.is_fluent_exp():
            return [Literal(positive, atom(node, params))]
        if node.is_equals() and all(a.is_parameter_exp() or a.is_object_exp() for a in node.args):
            return [Literal(positive, (EQUALITY,) + tuple(term(a, params) for a in node.args))]
        raise UnsupportedProblemError(f"{where}: condition '{node}' is not a conjunction of literals")

    actions = NameTable()
    schemas = []
    for act in problem.actions:
        if not isinstance(act, InstantaneousAction):
            raise UnsupportedProblemError(f"action '{act.name}' is a {type(act).__name__}; only instantaneous actions are supported")
        aname = actions.add(act, act.name)
        pnames = NameTable()
        params = {p.name: "?" + pnames.add(p.name, p.name) for p in act.parameters}
        parameters = tuple((params[p.name], type_name(p.type)) for p in act.parameters)
        pre = [lit for c in act.preconditions for lit in literals(c, params, f"action '{act.name}'")]
        adds, dels = [], []
        for e in act.effects:
            if e.is_conditional() or not e.is_assignment() or e.is_forall():
                raise UnsupportedProblemError(f"action '{act.name}': effect '{e}' is not a plain STRIPS add/delete effect")
            if not (e.value.is_true() or e.value.is_false()):
                raise UnsupportedProblemError(f"action '{act.name}': effect '{e}' assigns a non-constant value")
            (adds if e.value.is_true() else dels).append(atom(e.fluent, params))
        schemas.append(ActionSchema(aname, parameters, tuple(pre), tuple(adds), tuple(dels)))

    init = set()
    for fluent_exp, value in problem.explicit_initial_values.items():
        if value.is_true():
            init.add(atom(fluent_exp, {}))
        elif not value.is_false():
            raise UnsupportedProblemError(f"initial value of '{fluent_exp}' is '{value}', not true/false")
    for f, default in problem.fluents_defaults.items():
        if default.is_true():  # closed world does not hold for this fluent: ground it
            name = preds[f]
            explicit = {k for k, v in problem.explicit_initial_values.items() if k.fluent() == f and v.is_false()}
            falses = {atom(k, {}) for k in explicit}
            domains = [[o for o, t in obj_types.items() if _subtype(t, at, type_parent)] for at in predicates[name]]
            init.update(fact for fact in ((name,) + combo for combo in itertools.product(*domains)) if fact not in falses)

    goal = [lit for g in problem.goals for lit in literals(g, {}, "goal")]
    if problem.kind.has_quality_metrics():
        raise UnsupportedProblemError("quality metrics are not supported (the planner is satisficing)")

    schema_constants = set().union(*(a.constants() for a in schemas)) if schemas else set()
    task = Task(
        domain_name="domain",  # UP keeps no domain name; shipped artifacts match by fingerprint
        problem_name=_safe(getattr(problem, "name", None) or "problem", "problem"),
        types=type_parent, predicates=predicates, actions=tuple(schemas), objects=obj_types,
        constants=frozenset(schema_constants), init=frozenset(init), goal=tuple(goal),
    )
    return task, UPMapping(objects=dict(objects.from_pddl), actions=dict(actions.from_pddl))


def _subtype(sub: str, sup: str, parents: dict[str, str]) -> bool:
    while True:
        if sub == sup or sup == ROOT_TYPE:
            return True
        if sub == ROOT_TYPE:
            return False
        sub = parents.get(sub, ROOT_TYPE)


def _safe(name: str, fallback: str) -> str:
    from .task import canonical_name

    return canonical_name(name) if name else fallback

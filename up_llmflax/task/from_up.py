"""Build a :class:`~up_llmflax.task.model.Task` from a unified-planning ``Problem``.

Reads ``explicit_initial_values`` (never ``initial_values``, which grounds every fluent and
costs seconds on a 15x15 MazeNamo problem).  Anything outside typed STRIPS with negative
preconditions and equality raises :class:`UnsupportedProblemError` naming the construct.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Sequence

from unified_planning.model import InstantaneousAction
from unified_planning.plans import ActionInstance, SequentialPlan

from ..errors import UnsupportedProblemError
from .model import EQUALITY, ROOT_TYPE, ActionSchema, Literal, NameTable, Task, canonical_name, is_subtype


@dataclass(frozen=True)
class UPMapping:
    """How canonical task names map back to UP objects and actions."""

    objects: dict[str, Any]
    actions: dict[str, Any]

    def to_up_plan(self, problem, steps: Sequence[tuple[str, ...]]) -> SequentialPlan:
        """A UP ``SequentialPlan`` for ``steps`` of ``(action, arg, ...)`` canonical names."""
        em = problem.environment.expression_manager
        instances = [
            ActionInstance(self.actions[step[0]], [em.ObjectExp(self.objects[a]) for a in step[1:]])
            for step in steps
        ]
        return SequentialPlan(instances, problem.environment)


def task_from_up(problem) -> tuple[Task, UPMapping]:
    """Convert ``problem``; raise :class:`UnsupportedProblemError` for unsupported features."""
    return _Converter(problem).task()


class _Converter:
    """One conversion: the name tables, then types, objects, predicates, schemas, state, goal."""

    def __init__(self, problem):
        self.problem = problem
        self.types = NameTable(reserved={ROOT_TYPE})
        self.type_parent: dict[str, str] = {}
        self.objects = NameTable()
        self.obj_types: dict[str, str] = {}
        self.preds = NameTable(reserved={EQUALITY})
        self.predicates: dict[str, tuple[str, ...]] = {}
        self.actions = NameTable()

    # ------------------------------------------------------------------ names
    def type_name(self, t) -> str:
        if not t.is_user_type():
            raise UnsupportedProblemError(f"type {t} is not a user type (only object types are supported)")
        if t.name.lower() == ROOT_TYPE:
            return ROOT_TYPE
        if t in self.types._to_pddl:
            return self.types[t]
        name = self.types.add(t, t.name)
        self.type_parent[name] = self.type_name(t.father) if t.father is not None else ROOT_TYPE
        return name

    def term(self, arg, params: dict) -> str:
        if arg.is_parameter_exp():
            return params[arg.parameter().name]
        if arg.is_object_exp():
            return self.objects[arg.object()]
        raise UnsupportedProblemError(f"argument '{arg}' is neither a parameter nor an object")

    def atom(self, node, params: dict) -> tuple:
        return (self.preds[node.fluent()],) + tuple(self.term(a, params) for a in node.args)

    def literals(self, node, params: dict, where: str) -> list[Literal]:
        if node.is_and():
            return [lit for a in node.args for lit in self.literals(a, params, where)]
        if node.is_true():
            return []
        positive = True
        if node.is_not():
            positive, node = False, node.arg(0)
        if node.is_fluent_exp():
            return [Literal(positive, self.atom(node, params))]
        if node.is_equals() and all(a.is_parameter_exp() or a.is_object_exp() for a in node.args):
            return [Literal(positive, (EQUALITY,) + tuple(self.term(a, params) for a in node.args))]
        raise UnsupportedProblemError(f"{where}: condition '{node}' is not a conjunction of literals")

    # ------------------------------------------------------------------ parts
    def read_signature(self) -> None:
        for t in self.problem.user_types:
            self.type_name(t)
        for o in self.problem.all_objects:
            self.obj_types[self.objects.add(o, o.name)] = self.type_name(o.type)
        for f in self.problem.fluents:
            if not f.type.is_bool_type():
                raise UnsupportedProblemError(f"fluent '{f.name}' has type {f.type}; only boolean fluents are supported")
            name = self.preds.add(f, f.name)
            self.predicates[name] = tuple(self.type_name(p.type) for p in f.signature)

    def schema(self, act) -> ActionSchema:
        if not isinstance(act, InstantaneousAction):
            raise UnsupportedProblemError(f"action '{act.name}' is a {type(act).__name__}; only instantaneous "
                                          "actions are supported")
        aname = self.actions.add(act, act.name)
        pnames = NameTable()
        params = {p.name: "?" + pnames.add(p.name, p.name) for p in act.parameters}
        parameters = tuple((params[p.name], self.type_name(p.type)) for p in act.parameters)
        pre = [lit for c in act.preconditions for lit in self.literals(c, params, f"action '{act.name}'")]
        adds, dels = [], []
        for e in act.effects:
            if e.is_conditional() or not e.is_assignment() or e.is_forall():
                raise UnsupportedProblemError(f"action '{act.name}': effect '{e}' is not a plain STRIPS add/delete effect")
            if not (e.value.is_true() or e.value.is_false()):
                raise UnsupportedProblemError(f"action '{act.name}': effect '{e}' assigns a non-constant value")
            (adds if e.value.is_true() else dels).append(self.atom(e.fluent, params))
        return ActionSchema(aname, parameters, tuple(pre), tuple(adds), tuple(dels))

    def initial_state(self) -> set:
        problem = self.problem
        init = set()
        for fluent_exp, value in problem.explicit_initial_values.items():
            if value.is_true():
                init.add(self.atom(fluent_exp, {}))
            elif not value.is_false():
                raise UnsupportedProblemError(f"initial value of '{fluent_exp}' is '{value}', not true/false")
        for f, default in problem.fluents_defaults.items():
            if default.is_true():  # closed world does not hold for this fluent: ground it
                name = self.preds[f]
                falses = {self.atom(k, {}) for k, v in problem.explicit_initial_values.items()
                          if k.fluent() == f and v.is_false()}
                domains = [[o for o, t in self.obj_types.items() if is_subtype(t, at, self.type_parent)]
                           for at in self.predicates[name]]
                init.update(fact for fact in ((name,) + combo for combo in itertools.product(*domains))
                            if fact not in falses)
        return init

    def task(self) -> tuple[Task, UPMapping]:
        problem = self.problem
        self.read_signature()
        schemas = [self.schema(act) for act in problem.actions]
        init = self.initial_state()
        goal = [lit for g in problem.goals for lit in self.literals(g, {}, "goal")]
        if problem.kind.has_quality_metrics():
            raise UnsupportedProblemError("quality metrics are not supported (the planner is satisficing)")
        schema_constants = set().union(*(a.constants() for a in schemas)) if schemas else set()
        name = getattr(problem, "name", None)
        task = Task(
            domain_name="",  # UP keeps no domain name; shipped artifacts match by predicate fingerprint
            problem_name=canonical_name(name) if name else "problem",
            types=self.type_parent, predicates=self.predicates, actions=tuple(schemas), objects=self.obj_types,
            constants=frozenset(schema_constants), init=frozenset(init), goal=tuple(goal),
        )
        return task, UPMapping(objects=dict(self.objects.from_pddl), actions=dict(self.actions.from_pddl))

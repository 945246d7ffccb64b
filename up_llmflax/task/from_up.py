"""Build a :class:`~up_llmflax.task.model.Task` from a unified-planning ``Problem``.

Reads ``explicit_initial_values`` (never ``initial_values``, which grounds every fluent and
costs seconds on a 15x15 MazeNamo problem).  Takes what :mod:`.from_pddl` takes: typed STRIPS
with negative preconditions and equality, ADL conditions (or, not, imply, forall, exists) and
effects (conditional, forall), and action costs (constants or static numeric fluents, the
``MinimizeActionCosts`` metric).  Anything else raises :class:`UnsupportedProblemError` naming
the construct.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Sequence

from unified_planning.model import InstantaneousAction
from unified_planning.plans import ActionInstance, SequentialPlan

from ..errors import UnsupportedProblemError
from .model import (EQUALITY, ROOT_TYPE, ActionSchema, Literal, NameTable, Task, canonical_name, conjoin,
                    is_conjunction,
                    is_subtype, top_literals)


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
        self.functions: dict[Any, str] = {}  # numeric fluent -> function name
        self.numeric: dict[tuple, float] = {}
        self.cost_metric = None

    # ------------------------------------------------------------------ names
    def type_name(self, t) -> str:
        if not t.is_user_type():
            raise UnsupportedProblemError(f"type {t} is not a user type (only object types are supported)")
        if t.name.lower() == ROOT_TYPE:
            return ROOT_TYPE
        if t in self.types:
            return self.types[t]
        name = self.types.add(t, t.name)
        self.type_parent[name] = self.type_name(t.father) if t.father is not None else ROOT_TYPE
        return name

    def term(self, arg, scope: dict) -> str:
        if arg.is_parameter_exp():
            return scope[arg.parameter().name]
        if arg.is_variable_exp():
            return scope[arg.variable().name]
        if arg.is_object_exp():
            return self.objects[arg.object()]
        raise UnsupportedProblemError(f"argument '{arg}' is neither a parameter nor an object")

    def atom(self, node, scope: dict) -> tuple:
        return (self.preds[node.fluent()],) + tuple(self.term(a, scope) for a in node.args)

    def ground_atom(self, node, names: dict) -> tuple:
        """:meth:`atom` of a ground fluent expression, with ``names`` caching the name of every
        fluent and argument node by identity: an initial state has thousands of facts over a few
        hundred nodes, and hashing UP's objects is most of the time otherwise (UP keeps one node
        per expression, and the problem keeps them alive while we read it)."""
        f = node.fluent()
        name = names.get(id(f))
        if name is None:
            name = names[id(f)] = self.preds[f]
        out = [name]
        for a in node.args:
            arg = names.get(id(a))
            if arg is None:
                arg = names[id(a)] = self.term(a, {})
            out.append(arg)
        return tuple(out)

    def bind(self, variables, scope: dict) -> tuple[tuple, dict]:
        """Quantified variables as ``((?v, type), ...)`` and the scope that sees them."""
        inner = dict(scope)
        bound = []
        for v in variables:
            inner[v.name] = "?" + canonical_name(v.name)
            bound.append((inner[v.name], self.type_name(v.type)))
        return tuple(bound), inner

    def formula(self, node, scope: dict, where: str):
        """A condition as a :data:`~up_llmflax.task.model.Formula` (None when it is ``true``)."""
        if node.is_true():
            return None
        if node.is_and():
            return conjoin(self.formula(a, scope, where) for a in node.args)
        if node.is_or():
            return ("or", *[self.formula(a, scope, where) or ("and",) for a in node.args])
        if node.is_not():
            inner = self.formula(node.arg(0), scope, where)
            if inner is not None and inner[0] == "lit":
                return ("lit", Literal(not inner[1].positive, inner[1].fact))
            return ("not", inner if inner is not None else ("and",))
        if node.is_implies():
            return ("imply", self.formula(node.arg(0), scope, where) or ("and",),
                    self.formula(node.arg(1), scope, where) or ("and",))
        if node.is_forall() or node.is_exists():
            variables, inner = self.bind(node.variables(), scope)
            body = self.formula(node.arg(0), inner, where) or ("and",)
            return ("forall" if node.is_forall() else "exists", variables, body)
        if node.is_fluent_exp():
            if node.fluent() in self.functions:
                raise UnsupportedProblemError(f"{where}: condition '{node}' reads the numeric fluent "
                                              f"'{node.fluent().name}' (numeric fluents are supported in action "
                                              "costs only)")
            return ("lit", Literal(True, self.atom(node, scope)))
        if node.is_equals() and all(a.is_parameter_exp() or a.is_object_exp() or a.is_variable_exp()
                                    for a in node.args):
            return ("lit", Literal(True, (EQUALITY,) + tuple(self.term(a, scope) for a in node.args)))
        raise UnsupportedProblemError(f"{where}: condition '{node}' is neither a literal nor a connective or "
                                      "quantifier over literals (numeric conditions are not supported)")

    # ------------------------------------------------------------------ parts
    def read_signature(self) -> None:
        for t in self.problem.user_types:
            self.type_name(t)
        for o in self.problem.all_objects:
            self.obj_types[self.objects.add(o, o.name)] = self.type_name(o.type)
        for f in self.problem.fluents:
            if f.type.is_int_type() or f.type.is_real_type():
                self.functions[f] = self.preds.add(f, f.name)  # one name space; only action costs may read it
                continue
            if not f.type.is_bool_type():
                raise UnsupportedProblemError(f"fluent '{f.name}' has type {f.type}; only boolean fluents (and "
                                              "numeric ones in action costs) are supported")
            name = self.preds.add(f, f.name)
            self.predicates[name] = tuple(self.type_name(p.type) for p in f.signature)

    def effect(self, e, scope: dict, where: str) -> tuple:
        if e.is_increase() or e.is_decrease() or not e.is_assignment() or e.fluent.fluent() in self.functions:
            raise UnsupportedProblemError(f"{where}: effect '{e}' changes a numeric fluent (only action costs, "
                                          "given as the MinimizeActionCosts metric, are supported)")
        if not (e.value.is_true() or e.value.is_false()):
            raise UnsupportedProblemError(f"{where}: effect '{e}' assigns a non-constant value")
        variables, inner = self.bind(e.forall, scope) if e.is_forall() else ((), scope)
        out = ("add" if e.value.is_true() else "del", self.atom(e.fluent, inner))
        if e.is_conditional():
            out = ("when", self.formula(e.condition, inner, where) or ("and",), (out,))
        return ("forall", variables, (out,)) if variables else out

    def cost(self, act, scope: dict, where: str):
        """The action's cost under a MinimizeActionCosts metric: a number or a static function term."""
        if self.cost_metric is None:
            return None
        expr = self.cost_metric.get_action_cost(act)
        if expr is None:
            return None
        expr = expr.simplify()
        if expr.is_int_constant() or expr.is_real_constant():
            return float(expr.constant_value())
        if expr.is_fluent_exp() and expr.fluent() in self.functions:
            return (self.functions[expr.fluent()],) + tuple(self.term(a, scope) for a in expr.args)
        raise UnsupportedProblemError(f"{where}: action cost '{expr}' is neither a number nor a static numeric fluent")

    def schema(self, act) -> ActionSchema:
        if not isinstance(act, InstantaneousAction):
            raise UnsupportedProblemError(f"action '{act.name}' is a {type(act).__name__}; only instantaneous "
                                          "actions are supported")
        aname = self.actions.add(act, act.name)
        pnames = NameTable()
        scope = {p.name: "?" + pnames.add(p.name, p.name) for p in act.parameters}
        parameters = tuple((scope[p.name], self.type_name(p.type)) for p in act.parameters)
        where = f"action '{act.name}'"
        condition = conjoin(self.formula(c, scope, where) for c in act.preconditions)
        effects = [self.effect(e, scope, where) for e in act.effects]
        return ActionSchema.from_formulas(aname, parameters, condition, effects, self.cost(act, scope, where))

    def metric(self):
        """The MinimizeActionCosts metric, if any; other metrics are refused (plan length is the default)."""
        found = None
        for m in self.problem.quality_metrics:
            if m.is_minimize_action_costs():
                found = m
            elif not m.is_minimize_sequential_plan_length():
                raise UnsupportedProblemError(f"quality metric '{m}' is not supported (only action costs and plan "
                                              "length)")
        return found

    def initial_state(self) -> set:
        problem = self.problem
        init = set()
        names: dict[int, str] = {}
        for fluent_exp, value in problem.explicit_initial_values.items():
            if self.functions and fluent_exp.fluent() in self.functions:
                if not (value.is_int_constant() or value.is_real_constant()):
                    raise UnsupportedProblemError(f"initial value of '{fluent_exp}' is '{value}', not a number")
                key = (self.functions[fluent_exp.fluent()],) + tuple(self.term(a, {}) for a in fluent_exp.args)
                self.numeric[key] = float(value.constant_value())
            elif value.is_true():
                init.add(self.ground_atom(fluent_exp, names))
            elif not value.is_false():
                raise UnsupportedProblemError(f"initial value of '{fluent_exp}' is '{value}', not true/false")
        for f, default in problem.fluents_defaults.items():
            if f in self.functions:
                continue
            if default.is_true():  # closed world does not hold for this fluent: ground it
                name = self.preds[f]
                falses = {self.ground_atom(k, names) for k, v in problem.explicit_initial_values.items()
                          if k.fluent() == f and v.is_false()}
                domains = [[o for o, t in self.obj_types.items() if is_subtype(t, at, self.type_parent)]
                           for at in self.predicates[name]]
                init.update(fact for fact in ((name,) + combo for combo in itertools.product(*domains))
                            if fact not in falses)
        return init

    def task(self) -> tuple[Task, UPMapping]:
        problem = self.problem
        self.read_signature()
        self.cost_metric = self.metric()
        schemas = [self.schema(act) for act in problem.actions]
        init = self.initial_state()
        goal_formula = conjoin(self.formula(g, {}, "goal") for g in problem.goals)
        schema_constants = set().union(*(a.constants() for a in schemas)) if schemas else set()
        name = getattr(problem, "name", None)
        task = Task(
            domain_name="",  # UP keeps no domain name; shipped artifacts match by predicate fingerprint
            problem_name=canonical_name(name) if name else "problem",
            types=self.type_parent, predicates=self.predicates, actions=tuple(schemas), objects=self.obj_types,
            constants=frozenset(schema_constants), init=frozenset(init), goal=top_literals(goal_formula),
            goal_condition=None if is_conjunction(goal_formula) else goal_formula, numeric=self.numeric,
            metric="total-cost" if self.cost_metric is not None else None,
        )
        return task, UPMapping(objects=dict(self.objects.from_pddl), actions=dict(self.actions.from_pddl))

"""Fast Downward's input (the SAS+ text its search reads) written from our own grounding.

Fast Downward's translator spends most of a MazeNamo sub-task's time grounding and translating;
this module writes what it would write, from :func:`up_llmflax.task.instantiate.instantiate`:

* **variables**: the mutex groups of :mod:`.mutexes` (FD's invariant synthesis), chosen largest
  first, each a variable with a value per fact and ``<none of those>`` (left out when nothing
  reaches it); every other fact that can change is a binary variable (``Atom p(a)`` /
  ``NegatedAtom p(a)``), as is every fact a precondition or the goal needs false.  A fact no
  reachable action changes is a constant: a condition on it holds or rules the action out.
* **order**: the variables numbered as the translator numbers them (sorted by their facts), then
  put in FD's causal-graph order (its ``variable_order`` code), those that cannot matter for the
  goal left out; operators sorted by name, each one's conditions and effects sorted by the
  numbering before the order, as the translator leaves them.  The search's time depends on this
  order (see docs/BENCHMARKS.md); on the benchmark tasks we compared, the text from the initial
  state on is the translator's, byte for byte.
* **operators**: an effect that sets what the precondition requires is a prevail condition; an
  action that changes nothing is left out; when an action both adds and deletes a fact, the add
  wins (PDDL's and FD's semantics); a delete of a group's fact the precondition does not require
  is a conditional effect (if it holds, the variable becomes ``<none of those>``).

Cost, on a MazeNamo 15x15 task's 293 046 operators: 4.5 s for the text (12.5 s before its hot parts
were rewritten: each schema's facts built by a function generated for it, FD's causal-graph
weights added once per operator shape, the operators and text in flat loops), most of it the
operators and their text; the search binary then takes 2 s to read it.

Without mutex groups (``lifted=None``) every variable is binary.  Costs: an action's cost must be
a non-negative integer (a number, or a static function the task values); otherwise
:class:`~up_llmflax.errors.UnsupportedProblemError` (the caller then uses FD's translator).
"""

from __future__ import annotations

import functools
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from operator import attrgetter
from types import SimpleNamespace

from fast_downward.translate.variable_order import CausalGraph

from ..errors import UnsupportedProblemError
from ..task.generated import define
from ..task.instantiate import Grounding
from ..task.model import EQUALITY, Task, ground_fact
from .mutexes import choose_groups, ground_groups


@dataclass(frozen=True)
class SasTask:
    """The text for FD's search, and what it holds; ``unsolvable`` when the goal is not even
    reachable in the delete relaxation (``text`` is then None)."""

    text: str | None
    variables: int
    operators: int
    unsolvable: bool = False


def _atom(fact: tuple) -> str:
    return f"{fact[0]}({', '.join(fact[1:])})"


def _whole(value) -> bool:
    return value >= 0 and value == int(value)


def integer_costs(task: Task) -> bool:
    """True when every action cost the task can give is a non-negative integer (what Fast
    Downward's input takes): checked on the schemas' numbers and the task's static values, before
    any grounding."""
    return all(_whole(a.cost) for a in task.actions if isinstance(a.cost, (int, float))) and \
        all(_whole(v) for v in task.numeric.values())


def _cost(task: Task, schema, args: tuple[str, ...], has_costs: bool) -> int:
    cost = schema.cost
    if cost is None:
        return 0 if has_costs else 1
    if isinstance(cost, tuple):
        binding = dict(zip((p for p, _ in schema.parameters), args))
        term = ground_fact(cost, binding)
        if term not in task.numeric:
            raise UnsupportedProblemError(f"action {schema.name} {' '.join(args)}: no value for its cost {term}")
        cost = task.numeric[term]
    if not _whole(cost):
        raise UnsupportedProblemError(f"action {schema.name} {' '.join(args)}: cost {cost} is not a "
                                      "non-negative integer (Fast Downward's input needs one)")
    return int(cost)


@functools.lru_cache(maxsize=1024)  # a schema's maker is the same on every sub-task of its domain
def _fact_maker(schema, static: frozenset[str]) -> Callable[[tuple[str, ...]], tuple[list, list, list, list]]:
    """A function from a ground action's arguments to its fluent facts: (positive preconditions,
    negative ones, adds, deletes), each a list of fact tuples.

    It is generated per schema as one expression (argument ``k`` is ``a[k]``; a predicate or a
    constant the schema names is a variable of the function's own namespace, never text of the
    source), because building these tuples is most of what a large task's SAS+ text costs."""
    slots = {p: i for i, (p, _) in enumerate(schema.parameters)}
    names: dict[str, str] = {}  # predicate or constant -> its name in the namespace

    def name(value: str) -> str:
        return names.setdefault(value, f"_{len(names)}")

    def term(t: str) -> str:
        return f"a[{slots[t]}]" if t in slots else name(t)

    def facts(rows) -> str:
        return "[" + "".join(f"({', '.join([name(f[0]), *map(term, f[1:])])},), " for f in rows) + "]"

    fluent = [lit for lit in schema.preconditions if lit.fact[0] != EQUALITY and lit.fact[0] not in static]
    body = ", ".join([facts(lit.fact for lit in fluent if lit.positive),
                      facts(lit.fact for lit in fluent if not lit.positive),
                      facts(schema.add_effects), facts(schema.del_effects)])
    return define(f"def make(a):\n    return ({body})\n", {n: value for value, n in names.items()}, "make")


def prepare(task: Task, static: frozenset[str]) -> None:
    """Build in this process every schema's fact maker (cached), so that a fork made after this
    (the grounding child) finds them built."""
    for schema in task.actions:
        _fact_maker(schema, static)


def _schema_cost(task: Task, schema, has_costs: bool) -> int | None:
    """A schema's cost when it is the same for every ground action of it (None: it depends on them)."""
    return None if isinstance(schema.cost, tuple) else _cost(task, schema, (), has_costs)


def sas_task(task: Task, grounding: Grounding, lifted: list[list[tuple]] | None = None) -> SasTask:
    """The SAS+ text of ``task`` from its ``grounding`` (see the module docstring); ``lifted``: its
    mutex groups (:func:`.mutexes.lifted_groups`), which make multi-valued variables (None: every
    variable binary)."""
    static = grounding.static
    makers = [_fact_maker(s, static) for s in task.actions]
    ground = []  # (schema index, args, pre, neg, adds, dels) with facts ground
    added: set[tuple] = set()
    deleted: set[tuple] = set()
    negative = {lit.fact for lit in task.goal if not lit.positive}
    for si, args in grounding.actions:
        pre, neg, adds, dels = facts = makers[si](args)
        added.update(adds)
        deleted.update(dels)
        if neg:
            negative.update(neg)
        ground.append((si, args, *facts))
    init = task.init
    variable_facts = {f for f in added if f not in init} | {f for f in deleted if f in init}
    grounded = ground_groups(lifted, variable_facts) if lifted else []
    chosen = choose_groups([[f for f in g if f not in negative] for g in grounded])
    value: dict[tuple, tuple[int, int]] = {}   # fact -> (variable, value)
    domains: list[list[str]] = []
    initial: list[int] = []
    covered = {f for g in chosen for f in g}
    # numbered as FD's translator numbers them before it orders them: groups and the facts no group
    # covers (binary variables), sorted by their facts
    encoding = sorted([sorted(g) for g in chosen] + [[f] for f in variable_facts if f not in covered])
    binary = [len(g) == 1 for g in encoding]
    for v, group in enumerate(encoding):
        for k, f in enumerate(group):
            value[f] = (v, k)
        if binary[v]:
            domains.append([f"Atom {_atom(group[0])}", f"NegatedAtom {_atom(group[0])}"])
            initial.append(0 if group[0] in init else 1)
            continue
        domains.append([f"Atom {_atom(f)}" for f in group] + ["<none of those>"])
        true = [k for k, f in enumerate(group) if f in init]
        if len(true) > 1:
            raise UnsupportedProblemError(f"mutex group {[_atom(f) for f in group]}: "
                                          f"{len(true)} of its facts hold initially")
        initial.append(true[0] if true else len(group))
    none = [len(d) - 1 for d in domains]  # a group's "none of those"; a binary variable's "false"

    goal: dict[int, int] = {}
    for lit in task.goal:
        if lit.fact[0] == EQUALITY:
            if (lit.fact[1] == lit.fact[2]) != lit.positive:
                return SasTask(None, len(domains), 0, unsolvable=True)
            continue
        if _conditions((lit.fact,), value, init, goal, lit.positive) is None:
            return SasTask(None, len(domains), 0, unsolvable=True)

    has_costs = task.has_costs
    costs = [_schema_cost(task, s, has_costs) for s in task.actions]
    ops: list[_Operator] = []
    find = value.get
    for si, args, pre, neg, adds, dels in ground:
        cond = _conditions(pre, value, init, {}, True)
        if cond is None or (neg and _conditions(neg, value, init, cond, False) is None):
            continue
        eff: dict[int, int] = {}
        when: dict[int, int] = {}  # variable -> the value it is set to "none" from, if it has it
        for f in dels:
            vv = find(f)
            if vv is None:
                continue
            v, x = vv
            if binary[v]:
                eff[v] = 1
            elif cond.get(v) == x:
                eff[v] = none[v]
            elif v not in cond:
                when[v] = x
        for f in adds:  # after the deletes: an add wins
            vv = find(f)
            if vv is not None:
                eff[vv[0]] = vv[1]
                when.pop(vv[0], None)
        eff = {v: x for v, x in eff.items() if cond.get(v) != x}
        if eff or when:
            schema = task.actions[si]
            cost = costs[si]
            ops.append(_Operator(f"{schema.name} {' '.join(args)}".rstrip(), cond, eff, when,
                                 _cost(task, schema, args, has_costs) if cost is None else cost))
    mutexes = [[value[f] for f in g] for g in grounded if len(g) > 1]
    order = _variable_order(len(domains), ops, goal)
    return _write(order, domains, initial, none, mutexes, goal, ops, has_costs)


def _conditions(facts, value: dict, init, into: dict, positive: bool) -> dict | None:
    """Add the conditions that ``facts`` hold (``positive``) or not to ``into``; None if one can
    never hold.  A fact with no variable is a constant, true iff initially true; only binary
    variables hold negated facts (value 1)."""
    for f in facts:
        vv = value.get(f)
        if vv is None:
            if (f in init) != positive:
                return None
            continue
        v, x = vv if positive else (vv[0], 1)
        if into.setdefault(v, x) != x:
            return None
    return into


@dataclass
class _Operator:
    __slots__ = ("name", "cond", "eff", "when", "cost")
    name: str
    cond: dict[int, int]
    eff: dict[int, int]
    when: dict[int, int]
    cost: int


class _CausalGraph(CausalGraph):
    """FD's translator's causal graph, weighted from our operators in one pass over their shapes.

    FD weighs the edge source -> target by the operators with a condition on ``source`` (a prevail
    condition or an effect's precondition) and an effect on ``target`` (an effect's condition on
    ``target`` itself is the only one ours have, and FD skips an edge to itself).  Many operators
    share their variables (one robot-position variable, say, and the cells it moves between), so
    the edges are added once per shape, weighted by how many operators have it."""

    def weight_graph_from_ops(self, operators: list[_Operator]) -> None:
        shapes = Counter((tuple(op.cond), (*op.eff, *op.when)) for op in operators)
        weights, predecessors = self.weighted_graph, self.predecessor_graph
        for (sources, targets), count in shapes.items():
            for target in targets:
                preds = predecessors[target]
                for source in sources:
                    if source != target:
                        weights[source][target] += count
                        preds.add(source)


def _variable_order(n: int, ops: list[_Operator], goal: dict[int, int]) -> list[int]:
    """The variables in FD's translator's order (its causal-graph ordering), those that cannot
    matter for the goal (no path to it in the causal graph) left out."""
    task = SimpleNamespace(operators=ops, axioms=[], variables=SimpleNamespace(ranges=[0] * n),
                           goal=SimpleNamespace(pairs=list(goal.items())))
    graph = _CausalGraph(task)
    necessary = graph.calculate_important_vars(task.goal)
    return [v for v in graph.get_ordering() if necessary[v]]


def _write(order, domains, initial, none, mutexes, goal, ops: list[_Operator], has_costs: bool) -> SasTask:
    new = {v: i for i, v in enumerate(order)}
    # a group's "none of those" that no action sets and the initial state does not hold is left out
    # (FD's translator finds these unreachable values too): the last value, so no other one moves
    none_set = {v for v in range(len(domains)) if initial[v] == none[v]}
    for op in ops:
        none_set.update(op.when)
        none_set.update(v for v, x in op.eff.items() if x == none[v])
    domains = [d if len(d) == 2 or v in none_set else d[:-1] for v, d in enumerate(domains)]
    out = ["begin_version\n3\nend_version", f"begin_metric\n{1 if has_costs else 0}\nend_metric", str(len(order))]
    for i, v in enumerate(order):
        out.append(f"begin_variable\nvar{i}\n-1\n{len(domains[v])}\n" + "\n".join(domains[v]) + "\nend_variable")
    groups = [[(new[v], x) for v, x in g if v in new] for g in mutexes]
    groups = [g for g in groups if len({v for v, _ in g}) > 1]
    out.append(str(len(groups)))
    for g in groups:
        out.append(f"begin_mutex_group\n{len(g)}\n" + "".join(f"{v} {x}\n" for v, x in g) + "end_mutex_group")
    out.append("begin_state\n" + "\n".join(str(initial[v]) for v in order) + "\nend_state")
    out.append(f"begin_goal\n{len(goal)}\n" + "".join(f"{new[v]} {x}\n" for v, x in sorted(goal.items(), key=lambda g: new[g[0]]))
               + "end_goal")
    written = []
    # conditions and effects in the variables' order before ordering (FD's translator sorts them
    # then and keeps that order): which order the search reads them in changes its tie-breaking,
    # and with it its time, by up to 5x on SokomindPlus; FD's own is the reference we keep
    for op in sorted(ops, key=attrgetter("name")):  # as FD's translator sorts them
        cond, eff = op.cond, op.eff
        effects = [(v, cond.get(v, -1), x, "0 ") for v, x in eff.items() if v in new]
        if op.when:
            effects += [(v, -1, none[v], f"1 {new[v]} {x} ") for v, x in op.when.items() if v in new]
        if not effects:
            continue
        effects.sort()
        prevail = [f"{new[v]} {x}\n" for v, x in sorted(cond.items()) if v not in eff and v in new]
        written.append(f"begin_operator\n{op.name}\n{len(prevail)}\n{''.join(prevail)}{len(effects)}\n"
                       + "".join([f"{c}{new[v]} {pre} {x}\n" for v, pre, x, c in effects])
                       + f"{op.cost}\nend_operator")
    out.append(str(len(written)))
    out.extend(written)
    out.append("0")
    return SasTask("\n".join(out) + "\n", len(order), len(written))

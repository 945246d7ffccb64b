"""Every ground action of a typed STRIPS task that delete-relaxed reachability allows.

This is what Fast Downward's translator computes first (its "instantiating" phase), done on the
task's own schemas: a fixpoint over the facts reachable when deletes are ignored.  A fact that
becomes reached goes into per-pattern hash indexes and triggers every schema with a positive
precondition over its predicate; the rest of the precondition is joined over the facts reached so
far, in an order fixed per (schema, trigger literal) when the domain is compiled.  A ground action
is therefore found when the last of its positive preconditions is reached, and its add effects
are then reached in turn.  Static predicates (no schema changes them) are indexed up front and
never trigger; schemas without a fluent positive precondition are grounded once, at the start.
Negative preconditions over fluent predicates do not restrict reachability (the delete
relaxation); those over static predicates, equalities and parameter types are checked as soon as
their terms are bound.

Each (schema, trigger literal) plan runs as Python generated for it when the task is grounded
(:func:`_join_source`): nested loops over the index rows, with every predicate, constant, index and
type a name of the code's namespace (never text of its source).  This is three times faster than
walking the plan's steps (1.0 s against 3.1 s for the 293 046 ground actions of a MazeNamo 15x15
task); a plan nesting deeper than Python allows runs in the step-walking interpreter, which finds
the same actions.  The joins are generated only once the grounding has found 3 000 actions
(``_GENERATE_AFTER``): below, compiling them would cost more than it saves.  Compiled code is
kept per process (:mod:`.generated`); the forked grounding child returns the sources it
generated, and the planner compiles them in its own process for the forks after it.

Unlike :mod:`.relaxed` (which completes only the ground actions that make a fact cheaper), this
finds every reachable ground action: it is a grounder, the first half of
:mod:`up_llmflax.planners.sas`.  Typed STRIPS only (negative preconditions and equality
included); :attr:`Task.strips <up_llmflax.task.model.Task.strips>` says whether a task is.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from ..errors import UnsupportedProblemError
from .generated import define
from .model import EQUALITY, ROOT_TYPE, Task, is_subtype

# step kinds of a join plan
_JOIN, _ENUM, _EQ, _NEQ, _NOT_STATIC = 0, 1, 2, 3, 4

#: how many reached facts between two looks at the deadline
_CHECK_EVERY = 512


class GroundingTimeout(Exception):
    """The grounding did not finish by its deadline."""


@dataclass(frozen=True)
class Grounding:
    """The result: ``actions`` as (schema index into ``task.actions``, parameter values) in the order
    they were found; ``reached`` every fluent fact true initially or added by one of them;
    ``static`` the predicates no schema changes."""

    actions: list[tuple[int, tuple[str, ...]]]
    reached: set[tuple]
    static: frozenset[str]
    #: the sources of the joins this grounding generated: a forked grounding hands them to its
    #: parent, which compiles them (:func:`~.generated.compile_source`) for the forks after it
    sources: tuple[str, ...] = ()


class _Compiled:
    """One schema, compiled against one task: slots (parameters first, then the constants it
    names), each parameter's allowed objects, and a join plan per trigger literal."""

    def __init__(self, index: int, schema, static: frozenset[str], by_type, task: Task):
        self.index = index
        params = [p for p, _ in schema.parameters]
        self.arity = len(params)
        slots: dict[str, int] = {p: i for i, p in enumerate(params)}
        self.initial: list = [None] * len(params)

        def slot(term: str) -> int:
            if term not in slots:
                if term.startswith("?"):
                    raise UnsupportedProblemError(f"action {schema.name}: {term} is not one of its parameters")
                slots[term] = len(self.initial)
                self.initial.append(term)
            return slots[term]

        self.allowed: list = [None] * len(params)
        for i, (_, t) in enumerate(schema.parameters):
            if t != ROOT_TYPE:
                self.allowed[i] = by_type(t)
        pos_fluent, pos_static, checks = [], [], []
        for lit in schema.preconditions:
            pred, terms = lit.fact[0], tuple(slot(a) for a in lit.fact[1:])
            if pred == EQUALITY:
                checks.append((_EQ if lit.positive else _NEQ, terms))
            elif not lit.positive:
                if pred in static:
                    checks.append((_NOT_STATIC, (pred, terms)))
            else:
                (pos_static if pred in static else pos_fluent).append((pred, terms))
        self.adds = [(f[0], tuple(slot(a) for a in f[1:])) for f in schema.add_effects]
        self.constant_slots = frozenset(range(len(params), len(self.initial)))
        self.patterns: set[tuple[str, tuple[int, ...]]] = set()
        self.fluent = pos_fluent
        self.plans = {k: self._plan(pos_fluent[k], pos_fluent[:k] + pos_fluent[k + 1:], pos_static, checks, task)
                      for k in range(len(pos_fluent))}
        self.start_plan = None if pos_fluent else self._plan(None, [], pos_static, checks, task)

    def _plan(self, trigger, fluent, static_lits, checks, task) -> list[tuple]:
        """Join steps after ``trigger`` has bound its terms: the remaining literals, most bound
        first (static ones on ties), then every parameter still free, each check as soon as its
        terms are bound."""
        bound = set(self.constant_slots)
        if trigger is not None:
            bound |= set(trigger[1])
        todo = [(p, t, False) for p, t in fluent] + [(p, t, True) for p, t in static_lits]
        checks = list(checks)
        steps: list[tuple] = []

        def place_checks():
            for c in list(checks):
                terms = c[1] if c[0] != _NOT_STATIC else c[1][1]
                if bound.issuperset(terms):
                    steps.append(c)
                    checks.remove(c)

        place_checks()
        while todo:
            def key(item):
                _, terms, is_static = item
                n_bound = sum(1 for s in terms if s in bound)
                return (n_bound == len(terms), n_bound, is_static, -len(terms))
            item = max(todo, key=key)
            todo.remove(item)
            pred, terms, is_static = item
            positions = tuple(i for i, s in enumerate(terms) if s in bound)
            free, same, first = [], [], {}
            for i, s in enumerate(terms):
                if s in bound:
                    continue
                if s in first:
                    same.append((first[s], i))
                else:
                    first[s] = i
                    free.append((i, s, self.allowed[s] if s < self.arity else None))
            self.patterns.add((pred, positions))
            steps.append((_JOIN, pred, positions, tuple(terms[i] for i in positions), tuple(free), tuple(same)))
            bound |= set(terms)
            place_checks()
        for s in range(self.arity):
            if s not in bound:
                values = self.allowed[s] if self.allowed[s] is not None else task.objects.keys()
                steps.append((_ENUM, s, tuple(sorted(values))))
                bound.add(s)
                place_checks()
        return steps


#: ground actions found in the interpreter before the joins are generated: below, generating
#: them costs more than it saves (about 0.5 ms to compile a join; a MazeNamo domain has 135)
_GENERATE_AFTER = 3000
#: loops a generated join may nest (Python allows 20 statically nested blocks); a deeper plan
#: runs in the interpreter (:func:`instantiate`'s ``join``)
_MAX_LOOPS = 18


class _Namespace(dict):
    """The names a generated join reads: each object it needs once, under a name of its own."""

    def __init__(self, **fixed):
        super().__init__(fixed)
        self._names: dict = {}

    def name(self, obj, key=None) -> str:
        key = id(obj) if key is None else key
        if key not in self._names:
            self._names[key] = f"_k{len(self._names)}"
            self[self._names[key]] = obj
        return self._names[key]

    def text(self, value: str) -> str:
        return self.name(value, ("text", value))


def _join_source(c: _Compiled, terms: tuple[int, ...] | None, plan: list[tuple], ns: _Namespace,
                 index: dict, static_facts: set) -> str | None:
    """Python source of ``def run(f)``: unify the fact ``f`` (None: no trigger) with the trigger's
    ``terms``, follow ``plan`` as nested loops, and record each ground action found (and its new
    facts) as the interpreter's ``join`` and ``emit`` do.  None when the plan nests too deep.

    Every object the source needs (a predicate, a constant, an index, a type's objects) is a name
    in ``ns``: no text of the task is ever part of the source."""
    if sum(step[0] in (_JOIN, _ENUM) for step in plan) > _MAX_LOOPS:
        return None
    lines = ["def run(f):"]
    depth = 1
    bound: set[int] = set()

    def line(text: str) -> None:
        lines.append("    " * depth + text)

    def slot(s: int) -> str:
        return f"s{s}" if s < c.arity else ns.text(c.initial[s])

    def tup(values) -> str:
        return "(" + "".join(f"{v}, " for v in values) + ")"

    def bind(s: int, value: str, miss: str) -> None:
        """Bind slot ``s`` to ``value`` (a parameter's type checked); ``miss`` if it does not fit."""
        if s >= c.arity or s in bound:
            line(f"if {value} != {slot(s)}: {miss}")
            return
        bound.add(s)
        line(f"s{s} = {value}")
        if c.allowed[s] is not None:
            line(f"if s{s} not in {ns.name(c.allowed[s])}: {miss}")

    for pos, s in enumerate(terms or ()):
        bind(s, f"f[{pos + 1}]", "return")
    for k, step in enumerate(plan):
        kind = step[0]
        if kind == _JOIN:
            _, pred, positions, key_slots, free, same = step
            line(f"rows{k} = {ns.name(index[(pred, positions)])}.get({tup(map(slot, key_slots))})")
            line(f"if rows{k}:")
            depth += 1
            line(f"for r{k} in rows{k}:")
            depth += 1
            for i, j in same:
                line(f"if r{k}[{i}] != r{k}[{j}]: continue")
            for i, s2, _allowed in free:
                bind(s2, f"r{k}[{i}]", "continue")
        elif kind == _ENUM:
            bound.add(step[1])
            line(f"for s{step[1]} in {ns.name(step[2])}:")
            depth += 1
        elif kind in (_EQ, _NEQ):
            x, y = step[1]
            line(f"if {slot(x)} {'==' if kind == _EQ else '!='} {slot(y)}:")
            depth += 1
        else:  # _NOT_STATIC
            pred, fact_terms = step[1]
            line(f"if {tup([ns.text(pred), *map(slot, fact_terms)])} not in {ns.name(static_facts)}:")
            depth += 1
    line(f"key = ({c.index}, {tup(slot(s) for s in range(c.arity))})")
    line("if key not in seen:")
    depth += 1
    line("seen.add(key)")
    line("actions.append(key)")
    for pred, slots in c.adds:
        line(f"fact = {tup([ns.text(pred), *map(slot, slots)])}")
        line("if fact not in reached:")
        line("    reached.add(fact)")
        line("    queue.append(fact)")
    return "\n".join(lines) + "\n"


def relaxed_goal_reached(task: Task, grounding: Grounding) -> bool:
    """True when every positive goal fact is reached (or static and true) and no negative one is a
    static fact that holds: the goal is reachable in the delete relaxation."""
    for lit in task.goal:
        f = lit.fact
        if f[0] == EQUALITY:
            if (f[1] == f[2]) != lit.positive:
                return False
        elif lit.positive:
            if f not in grounding.reached and f not in task.init:
                return False
        elif f[0] in grounding.static and f in task.init:
            return False
    return True


def static_predicates(task: Task) -> frozenset[str]:
    """The predicates no schema changes (with those only the initial state names)."""
    changed = {f[0] for a in task.actions for f in a.add_effects + a.del_effects}
    return frozenset(p for p in task.predicates if p not in changed) | \
        frozenset(f[0] for f in task.init if f[0] not in changed)


def instantiate(task: Task, deadline: float | None = None) -> Grounding:
    """Every ground action reachable in the delete relaxation of ``task`` (see the module
    docstring); raises :class:`GroundingTimeout` past ``deadline`` (a ``time.monotonic()`` value)
    and :class:`UnsupportedProblemError` for a task beyond typed STRIPS."""
    if not task.strips:
        raise UnsupportedProblemError("the direct grounder handles typed STRIPS only "
                                      "(no disjunctions, quantifiers or conditional effects)")
    static = static_predicates(task)
    type_cache: dict[str, frozenset[str]] = {}

    def by_type(t: str) -> frozenset[str]:
        if t not in type_cache:
            type_cache[t] = frozenset(o for o, ot in task.objects.items() if is_subtype(ot, t, task.types))
        return type_cache[t]

    compiled = [_Compiled(i, a, static, by_type, task) for i, a in enumerate(task.actions)]
    patterns: dict[str, list[tuple[int, ...]]] = {}
    for c in compiled:
        for pred, positions in c.patterns:
            if positions not in patterns.setdefault(pred, []):
                patterns[pred].append(positions)
    # indexes: (pred, positions) -> key values -> rows
    index: dict[tuple[str, tuple[int, ...]], dict[tuple, list[tuple]]] = {
        (pred, pos): {} for pred, plist in patterns.items() for pos in plist}
    static_facts = {f for f in task.init if f[0] in static}

    def insert(fact: tuple) -> None:
        pred, args = fact[0], fact[1:]
        for positions in patterns.get(pred, ()):
            index[(pred, positions)].setdefault(tuple(args[i] for i in positions), []).append(args)

    for f in static_facts:
        insert(f)
    triggers: dict[str, list[tuple[_Compiled, tuple[int, ...], list]]] = {}
    for c in compiled:
        for k, (pred, terms) in enumerate(c.fluent):
            triggers.setdefault(pred, []).append((c, terms, c.plans[k]))

    seen: set[tuple[int, tuple[str, ...]]] = set()
    actions: list[tuple[int, tuple[str, ...]]] = []
    reached: set[tuple] = set()
    queue: list[tuple] = []
    found: list[tuple[str, ...]] = []

    def join(steps, k: int, b: list) -> None:
        if k == len(steps):
            found.append(tuple(b))
            return
        step = steps[k]
        kind = step[0]
        if kind == _JOIN:
            _, pred, positions, key_slots, free, same = step
            rows = index[(pred, positions)].get(tuple(b[s] for s in key_slots))
            if not rows:
                return
            for row in rows:
                for i, j in same:
                    if row[i] != row[j]:
                        break
                else:
                    for i, s, allowed in free:
                        v = row[i]
                        if allowed is not None and v not in allowed:
                            break
                        b[s] = v
                    else:
                        join(steps, k + 1, b)
        elif kind == _ENUM:
            s = step[1]
            for v in step[2]:
                b[s] = v
                join(steps, k + 1, b)
        elif kind == _EQ:
            x, y = step[1]
            if b[x] == b[y]:
                join(steps, k + 1, b)
        elif kind == _NEQ:
            x, y = step[1]
            if b[x] != b[y]:
                join(steps, k + 1, b)
        else:  # _NOT_STATIC
            pred, terms = step[1]
            if (pred, *(b[s] for s in terms)) not in static_facts:
                join(steps, k + 1, b)

    def emit(c: _Compiled) -> None:
        for b in found:
            args = b[:c.arity]
            key = (c.index, args)
            if key in seen:
                continue
            seen.add(key)
            actions.append(key)
            for pred, slots in c.adds:
                fact = (pred, *(b[s] for s in slots))
                if fact not in reached:
                    reached.add(fact)
                    queue.append(fact)
        found.clear()

    def interpreted(c: _Compiled, terms: tuple[int, ...] | None, plan: list[tuple]):
        """The trigger's join in the interpreter: before the joins are generated, and for a plan
        too deep to generate."""
        def run(fact: tuple | None) -> None:
            b = list(c.initial)
            for pos, s in enumerate(terms or ()):
                v, cur = fact[pos + 1], b[s]
                if cur is None:
                    allowed = c.allowed[s] if s < c.arity else None
                    if allowed is not None and v not in allowed:
                        return
                    b[s] = v
                elif cur != v:
                    return
            join(plan, 0, b)
            emit(c)
        return run

    def compiled_run(c: _Compiled, terms: tuple[int, ...] | None, plan: list[tuple]):
        # a namespace per join: its source then depends on its plan alone, the same on every
        # sub-task of the domain, and compiled once per process
        ns = _Namespace(seen=seen, actions=actions, reached=reached, queue=queue)
        source = _join_source(c, terms, plan, ns, index, static_facts)
        if source is None:
            return interpreted(c, terms, plan)
        sources.append(source)
        return define(source, ns, "run")

    # the joins start interpreted; once the grounding has found _GENERATE_AFTER actions, each
    # predicate's joins are generated when its next fact comes
    runs: dict[str, list] = {pred: [interpreted(c, terms, plan) for c, terms, plan in entries]
                             for pred, entries in triggers.items()}
    pending = set(triggers)  # predicates whose joins are not generated yet
    sources: list[str] = []
    for f in task.init:
        if f[0] not in static and f not in reached:
            reached.add(f)
            queue.append(f)
    for c in compiled:
        if c.start_plan is not None:
            interpreted(c, None, c.start_plan)(None)  # runs once: generating it would not pay
    i = 0
    while i < len(queue):
        if deadline is not None and i % _CHECK_EVERY == 0 and time.monotonic() > deadline:
            raise GroundingTimeout(f"grounding stopped after {len(actions)} actions")
        fact = queue[i]
        i += 1
        insert(fact)
        pred = fact[0]
        if pred in pending and len(actions) >= _GENERATE_AFTER:
            pending.discard(pred)
            runs[pred] = [compiled_run(*entry) for entry in triggers[pred]]
        for run in runs.get(pred, ()):
            run(fact)
    return Grounding(actions, reached, static, tuple(sources))

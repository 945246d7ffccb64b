"""Delete-relaxed reachability and relaxed plans, computed lazily on a task's own schemas.

Relaxed reachability is computed on the action schemas, grounded lazily: a generalised Dijkstra
over facts with h_add costs (Knuth's algorithm; exact, since an action costs its own cost plus the
sum of its preconditions' costs).  A popped fact goes into per-pattern hash indexes and triggers
the schemas with a precondition literal over its predicate; the rest of the precondition is joined
over the facts popped so far, in a join order fixed per (schema, trigger literal) when the domain
is compiled (cached per domain), so a ground action is found when its last precondition is popped
and its cost is final.  Whenever some effects become ground during the join, those that already
have a cost at most the binding's lower bound are dropped, and the join stops when none is left
(branch and bound: only ground actions that can make a fact cheaper are completed; the facts'
costs are still exact).  Static predicates are indexed up front and never trigger; static unary
preconditions (``TRUCK(?t)`` in untyped domains) filter parameters.  Negative preconditions and
goals are compiled away: ``not p(x)`` holds at cost 0 if ``p(x)`` is false initially, otherwise
once an action deleting ``p(x)`` is reached.  An action costs the number of atoms it changes
(``action_costs="effects"``; ``"unit"`` is available), plus, when a ``penalty`` is given, the
penalty of every object it uses (the loop's diagnosis makes objects outside a pruned set
expensive, so the relaxed plan reads "which excluded objects does the goal need?").  The search
stops once every goal fact is popped (or at ``max_seconds``, with a warning); the relaxed plan
is read backwards from the goal through the best supporters.

Users: the ``relaxed`` scorer (:mod:`scorers.structural`) and the loop's diagnosis of why a
pruned task failed (:mod:`up_llmflax.diagnosis`).  Pure Python, no dependencies.
"""

from __future__ import annotations

import heapq
import operator
import logging
import math
import threading
import time
from collections.abc import Iterable, Mapping

from ..errors import UnsupportedProblemError
from .model import EQUALITY, ROOT_TYPE

log = logging.getLogger(__name__)

NEG = "¬"  # predicate prefix of a "p is false" fact; never part of a canonical PDDL name

# join step kinds
_POS, _NEG, _EQ, _ENUM, _CHECK, _POS_CHECK = 0, 1, 2, 3, 4, 5
_INF = math.inf



def _bind(args, free, b, allowed):
    """Bind the free variables of a join step to ``args``; the variables set, or None (undone)."""
    set_here = []
    for pos, var in free:
        v = args[pos]
        cur = b[var]
        if cur is None:
            al = allowed[var]
            if al is not None and v not in al:
                break
            b[var] = v
            set_here.append(var)
        elif cur != v:
            break
    else:
        return set_here
    for var in set_here:
        b[var] = None
    return None

class _Schema:
    """An action schema compiled (once per domain) for lazy relaxed grounding.

    Terms are slot numbers into a binding list: parameters first, then the constants the schema
    names (pre-filled), so every argument is looked up the same way.  Static unary preconditions
    (``TRUCK(?t)`` in untyped domains) become per-parameter filters instead of joins; static
    literals over constants only are checked once per problem.

    Every trigger literal has its own join plan (the order is fixed by the domain only, so the
    scores do not depend on which problem was scored first); check steps sit wherever effects
    become ground.
    """

    def __init__(self, index: int, schema, static: frozenset[str], neg_preds: frozenset[str]):
        self.index, self.name = index, schema.name
        n = self.nparams = len(schema.parameters)
        self.param_types = tuple(t for _, t in schema.parameters)
        slots = {name: i for i, (name, _) in enumerate(schema.parameters)}
        consts: list[str] = []

        def slot(arg: str) -> int:
            if arg.startswith("?"):
                if arg not in slots:
                    raise UnsupportedProblemError(f"action '{schema.name}' uses undeclared parameter {arg}")
                return slots[arg]
            if arg not in consts:
                consts.append(arg)
            return n + consts.index(arg)

        self.pos: list[tuple[str, tuple[int, ...]]] = []
        self.neg: list[tuple[str, tuple[int, ...]]] = []
        self.eq: list[tuple[int, int, bool]] = []
        self.unary_filters: list[tuple[str, int]] = []   # static p(?v): ?v must satisfy p initially
        self.const_checks: list[tuple] = []              # static facts over constants only
        for lit in schema.preconditions:
            pred = lit.fact[0]
            terms = tuple(slot(a) for a in lit.fact[1:])
            if pred == EQUALITY:
                self.eq.append((terms[0], terms[1], lit.positive))
            elif not lit.positive:
                self.neg.append((pred, terms))
            elif pred in static and all(t >= n for t in terms):
                self.const_checks.append((pred,) + tuple(consts[t - n] for t in terms))
            elif pred in static and len(terms) == 1:
                self.unary_filters.append((pred, terms[0]))
            else:
                self.pos.append((pred, terms))
        self.template = tuple([None] * n + consts)
        #: cost under ``action_costs="effects"``: the number of atoms the action changes
        self.effect_cost = float(max(1, len(schema.add_effects) + len(schema.del_effects)))
        # effects that can make a fact true in the relaxation: adds, and deletes of atoms some
        # negative precondition or goal asks to be false
        self.effects: list[tuple[bool, str, tuple[int, ...]]] = (
            [(False, f[0], tuple(slot(a) for a in f[1:])) for f in schema.add_effects]
            + [(True, f[0], tuple(slot(a) for a in f[1:])) for f in schema.del_effects if f[0] in neg_preds])
        self.static = static
        # triggers: fluent positive literals, and negative literals whose atom some action deletes
        self.triggers: list[tuple[str, tuple[int, ...], list[tuple]]] = []
        for i, (pred, terms) in enumerate(self.pos):
            if pred not in static:
                self.triggers.append((pred, terms, self._plan(("pos", i))))
        for i, (pred, terms) in enumerate(self.neg):
            if pred in neg_preds:
                self.triggers.append((NEG + pred, terms, self._plan(("neg", i))))
        self.untriggered = self._plan(None) if not self.triggers else None

    def _plan(self, trigger) -> list[tuple]:
        """Join steps once ``trigger`` is bound: membership checks as early as possible, then the
        literal with most bound arguments (static first); a check step wherever effects become
        ground, so bindings that cannot improve any fact are cut early.

        Long because it is one greedy ordering loop whose cases share its state.

        One function: a single greedy loop over the sets of bound slots and pending literals; run
        once per (schema, trigger) per domain."""
        n = self.nparams
        bound = set(range(n, len(self.template)))
        pos = list(range(len(self.pos)))
        neg = list(range(len(self.neg)))
        if trigger is not None:
            kind, i = trigger
            terms = self.pos[i][1] if kind == "pos" else self.neg[i][1]
            (pos if kind == "pos" else neg).remove(i)
            bound |= set(terms)
        eqs = list(range(len(self.eq)))
        effects = list(range(len(self.effects)))
        steps: list[tuple] = []
        while True:
            for i in list(neg):
                if set(self.neg[i][1]) <= bound:
                    steps.append((_NEG, self.neg[i][0], self.neg[i][1]))
                    neg.remove(i)
            for i in list(eqs):
                a, b, positive = self.eq[i]
                if a in bound and b in bound:
                    steps.append((_EQ, a, b, positive))
                    eqs.remove(i)
            ground = [e for e in effects if set(self.effects[e][2]) <= bound]
            if ground:
                for e in ground:
                    effects.remove(e)
                steps.append((_CHECK, tuple(self.effects[e] for e in ground), len(effects)))
            if pos:
                def key(i):
                    pred, terms = self.pos[i]
                    nb = sum(1 for t in terms if t in bound)
                    free = len(set(terms) - bound)
                    return (free > 0, -nb, pred not in self.static, free, i)

                i = min(pos, key=key)
                pos.remove(i)
                pred, terms = self.pos[i]
                pattern = tuple(k for k, t in enumerate(terms) if t in bound)
                key_slots = tuple(terms[k] for k in pattern)
                free = tuple((k, terms[k]) for k, t in enumerate(terms) if t not in bound)
                steps.append((_POS, pred, pattern, key_slots, free))
                bound |= set(terms)
                continue
            need = set()
            for i in neg:
                need |= set(self.neg[i][1])
            for i in eqs:
                need |= {self.eq[i][0], self.eq[i][1]}
            for e in effects:
                need |= set(self.effects[e][2])
            unbound = sorted(need - bound)
            if not unbound:
                break
            steps.append((_ENUM, unbound[0]))
            bound.add(unbound[0])
        # a check right after a join step is done inside that step's loop (saves a call per binding)
        fused: list[tuple] = []
        for st in steps:
            if st[0] == _CHECK and fused and fused[-1][0] == _POS and fused[-1][4]:
                fused[-1] = (_POS_CHECK,) + fused[-1][1:] + st[1:]
            else:
                fused.append(st)
        return fused


_DOMAIN_CACHE: dict[tuple, tuple] = {}
_DOMAIN_LOCK = threading.Lock()


def _compile_domain(task) -> tuple[frozenset[str], frozenset[str], list[_Schema]]:
    """Static predicates, negated predicates and compiled schemas; cached per domain."""
    actions = task.analysis_actions  # STRIPS schemas that can do at least what ADL ones can
    key = (tuple((a.name, a.parameters, a.preconditions, a.add_effects, a.del_effects) for a in actions),
           tuple(sorted(task.predicates.items())),
           frozenset(lit.fact[0] for lit in task.goal if not lit.positive))
    with _DOMAIN_LOCK:
        hit = _DOMAIN_CACHE.get(key)
    if hit is not None:
        return hit
    added = {f[0] for a in actions for f in a.add_effects}
    static = frozenset(p for p in task.predicates if p not in added)
    neg_used = {lit.fact[0] for a in actions for lit in a.preconditions
                if not lit.positive and lit.fact[0] != EQUALITY}
    neg_used |= {lit.fact[0] for lit in task.goal if not lit.positive and lit.fact[0] != EQUALITY}
    deleted = {f[0] for a in actions for f in a.del_effects}
    neg_preds = frozenset(neg_used & deleted)
    out = (static, neg_preds, [_Schema(i, a, static, neg_preds) for i, a in enumerate(actions)])
    with _DOMAIN_LOCK:
        if len(_DOMAIN_CACHE) >= 16:
            _DOMAIN_CACHE.pop(next(iter(_DOMAIN_CACHE)))
        _DOMAIN_CACHE[key] = out
    return out


class RelaxedExploration:
    """Relaxed reachability (h_add, generalised Dijkstra) from the initial state towards the goal."""

    def __init__(self, task, max_seconds: float, action_costs: str = "effects",
                 penalty: Mapping[str, float] | None = None):
        self.task = task
        self.max_seconds = max_seconds
        self.penalty = penalty or None  # object -> extra cost of every ground action that uses it
        self.static, self.neg_preds, self.schemas = _compile_domain(task)
        self.action_cost = [s.effect_cost if action_costs == "effects" else 1.0 for s in self.schemas]
        self.init = task.init
        objects = sorted(task.objects)
        unary: dict[str, set] = {}
        for f in task.init:
            if len(f) == 2 and f[0] in self.static:
                unary.setdefault(f[0], set()).add(f[1])
        by_type: dict[str, frozenset[str]] = {}
        # per schema: allowed objects per parameter (None: any), objects to enumerate, applicable at all
        self.allowed: list[list] = []
        self.enum: list[list] = []
        self.live: list[bool] = []
        for s in self.schemas:
            allowed: list = []
            for ptype in s.param_types:
                if ptype not in by_type:
                    by_type[ptype] = frozenset(o for o in objects if task.is_subtype(task.objects[o], ptype))
                allowed.append(None if ptype == ROOT_TYPE else by_type[ptype])
            for pred, v in s.unary_filters:
                members = frozenset(unary.get(pred, ()))
                allowed[v] = members if allowed[v] is None else allowed[v] & members
            live = all(f in task.init for f in s.const_checks) and not any(a is not None and not a for a in allowed)
            self.allowed.append(allowed)
            self.enum.append([objects if a is None else sorted(a) for a in allowed])
            self.live.append(live)
        self.cost: dict[tuple, float] = {}   # popped (final) facts -> h_add cost
        self.best: dict[tuple, float] = {}   # best cost pushed so far
        self.support: dict[tuple, tuple[int, tuple]] = {}  # fact -> (schema index, parameter binding)
        # fact tables, one per (predicate, bound positions, type filter of the free positions): a
        # join step walks only the facts its free parameters can take (untyped logistics joins
        # at(?truck, l) over the trucks at l, not over the hundreds of packages there too)
        self.index: dict[str, list[tuple[tuple[int, ...], tuple, dict[tuple, list]]]] = {}
        tables: dict[tuple, dict[tuple, list]] = {}
        self.triggers: dict[str, list] = {}
        self.untriggered: list[tuple[_Schema, list]] = []
        for s in self.schemas:
            if not self.live[s.index]:
                continue
            for pred, terms, plan in s.triggers:
                self.triggers.setdefault(pred, []).append(
                    self._trigger_entry(s, terms, self._with_tables(s, plan, tables)))
            if s.untriggered is not None:
                self.untriggered.append((s, self._with_tables(s, s.untriggered, tables)))
        self.heap: list = []
        self.counter = 0
        self.pops = 0
        self.complete = True  # False when the time budget cut the search short

    def _with_tables(self, s: _Schema, plan: list, tables: dict) -> list:
        """``plan`` for this problem: each join step holds its fact table in place of its
        predicate (see ``self.index``); tables are shared between steps with the same view."""
        allowed = self.allowed[s.index]
        out = []
        for st in plan:
            if st[0] in (_POS, _POS_CHECK):
                pred, pattern, free = st[1], st[2], st[4]
                checks = tuple((k, allowed[var]) for k, var in free if allowed[var] is not None)
                key = (pred, pattern, tuple((k, id(al)) for k, al in checks))
                if key not in tables:
                    tables[key] = {}
                    self.index.setdefault(pred, []).append((pattern, checks, tables[key]))
                st = (st[0], tables[key]) + st[2:]
            out.append(st)
        return out

    # ------------------------------------------------------------------ search
    def _insert(self, fact: tuple, c: float) -> None:
        views = self.index.get(fact[0])
        if views:
            args = fact[1:]
            for pattern, checks, table in views:
                for k, al in checks:
                    if args[k] not in al:
                        break
                else:
                    table.setdefault(tuple([args[k] for k in pattern]), []).append((args, c))

    def _push(self, fact: tuple, c: float, support) -> None:
        if c >= self.best.get(fact, _INF):
            return
        self.best[fact] = c
        if support is not None:
            self.support[fact] = support
        self.counter += 1
        heapq.heappush(self.heap, (c, self.counter, fact))

    def _join(self, s: _Schema, plan: list, k: int, b: list, acc: float, live: list) -> None:
        """Extend binding ``b`` with plan steps ``k:``; ``live`` holds the ground effects that
        could still improve on their best cost (all effects are ground at the end).

        One function: the innermost loop of the scorer, where a call per step kind costs 20-30 %."""
        if k == len(plan):
            c = acc + self.action_cost[s.index]
            if self.penalty is not None:
                c += sum(self.penalty.get(o, 0.0) for o in set(b[:s.nparams]))
            support = (s.index, tuple(b[:s.nparams]))
            for fact in live:
                self._push(fact, c, support)
            return
        st = plan[k]
        kind = st[0]
        if kind == _POS:
            bucket = st[1].get(tuple([b[t] for t in st[3]]))
            if not bucket:
                return
            free = st[4]
            if not free:
                self._join(s, plan, k + 1, b, acc + bucket[0][1], live)
                return
            allowed = self.allowed[s.index]
            for args, c in bucket:
                set_here = _bind(args, free, b, allowed)
                if set_here is not None:
                    self._join(s, plan, k + 1, b, acc + c, live)
                    for var in set_here:
                        b[var] = None
        elif kind == _POS_CHECK:  # a join step followed by a check (see _CHECK)
            bucket = st[1].get(tuple([b[t] for t in st[3]]))
            if not bucket:
                return
            free, effects, undetermined = st[4], st[5], st[6]
            allowed = self.allowed[s.index]
            best, init, step_cost = self.best, self.init, self.action_cost[s.index]
            for args, c in bucket:
                set_here = _bind(args, free, b, allowed)
                if set_here is not None:
                    bound = acc + c + step_cost
                    out = [f for f in live if best.get(f, _INF) > bound] if live else []
                    for is_neg, pred, terms in effects:
                        fact = (pred,) + tuple([b[t] for t in terms])
                        if is_neg:
                            if fact not in init:
                                continue
                            fact = (NEG + pred,) + fact[1:]
                        if best.get(fact, _INF) > bound:
                            out.append(fact)
                    if out or undetermined:
                        self._join(s, plan, k + 1, b, acc + c, out)
                    for var in set_here:
                        b[var] = None
        elif kind == _CHECK:
            # effects that just became ground: keep those that could still get cheaper; stop when
            # none can and every effect is ground
            _, effects, undetermined = st
            best, init, bound = self.best, self.init, acc + self.action_cost[s.index]
            out = [f for f in live if best.get(f, _INF) > bound]
            for is_neg, pred, terms in effects:
                fact = (pred,) + tuple([b[t] for t in terms])
                if is_neg:
                    if fact not in init:
                        continue  # false initially already: nothing to achieve
                    fact = (NEG + pred,) + fact[1:]
                if best.get(fact, _INF) > bound:
                    out.append(fact)
            if out or undetermined:
                self._join(s, plan, k + 1, b, acc, out)
        elif kind == _NEG:
            _, pred, terms = st
            atom = (pred,) + tuple([b[t] for t in terms])
            if atom not in self.init:
                self._join(s, plan, k + 1, b, acc, live)
            else:
                c = self.cost.get((NEG + pred,) + atom[1:])
                if c is not None:
                    self._join(s, plan, k + 1, b, acc + c, live)
        elif kind == _EQ:
            _, x, y, positive = st
            if (b[x] == b[y]) == positive:
                self._join(s, plan, k + 1, b, acc, live)
        else:  # _ENUM: a parameter no positive precondition binds
            var = st[1]
            for o in self.enum[s.index][var]:
                b[var] = o
                self._join(s, plan, k + 1, b, acc, live)
            b[var] = None

    def _trigger(self, fact: tuple, c: float) -> None:
        args = fact[1:]
        for s, plan, arity, filters, binds, same in self.triggers.get(fact[0], ()):
            if arity != len(args):
                continue
            for pos, al in filters:  # the parameters' types first: most facts fail here, cheaply
                if args[pos] not in al:
                    break
            else:
                b = list(s.template)
                for pos, slot in binds:
                    b[slot] = args[pos]
                for pos, slot in same:  # a parameter repeated, or a constant of the schema
                    if b[slot] != args[pos]:
                        break
                else:
                    self._join(s, plan, 0, b, c, [])

    def _trigger_entry(self, s: _Schema, terms: tuple[int, ...], plan: list) -> tuple:
        """A trigger literal of ``s`` as :meth:`_trigger` matches it against a popped fact: the
        type filter of each parameter's first position, the positions that bind, and the
        positions that must equal a slot already set (repeated parameters, constants)."""
        allowed = self.allowed[s.index]
        filters, binds, same, seen = [], [], [], set()
        for pos, t in enumerate(terms):
            if s.template[t] is not None or t in seen:
                same.append((pos, t))
                continue
            seen.add(t)
            binds.append((pos, t))
            if allowed[t] is not None:
                filters.append((pos, allowed[t]))
        return s, plan, len(terms), tuple(filters), tuple(binds), tuple(same)

    def _insert_static(self, facts: list[tuple]) -> None:
        """:meth:`_insert` of every static fact at cost 0, predicate by predicate and pattern by
        pattern (the initial state of an object-rich task is mostly static: a complete ``above``
        order over 150 floors is 11 000 facts)."""
        by_pred: dict[str, list[tuple]] = {}
        for f in facts:
            self.cost[f] = 0.0
            by_pred.setdefault(f[0], []).append(f[1:])
        for pred, all_rows in by_pred.items():
            for pattern, checks, table in self.index.get(pred, ()):
                # a check every row passes (the column lies within the type) is not made row by row
                checks = [(k, al) for k, al in checks if not al.issuperset(map(operator.itemgetter(k), all_rows))]
                rows = [args for args in all_rows if all(args[k] in al for k, al in checks)] if checks else all_rows
                if not pattern:
                    table.setdefault((), []).extend((args, 0.0) for args in rows)
                    continue
                key = operator.itemgetter(*pattern)
                one = len(pattern) == 1
                for args in rows:
                    k = key(args)
                    table.setdefault((k,) if one else k, []).append((args, 0.0))

    def run(self, goal_facts: Iterable[tuple]) -> None:
        t0 = time.perf_counter()
        pending = {f for f in goal_facts if f[0] not in self.static}  # static goal facts hold or never will
        ordered = self.task.sorted_init()
        self._insert_static([f for f in ordered if f[0] in self.static])
        for s, plan in self.untriggered:
            self._join(s, plan, 0, list(s.template), 0.0, [])
        for f in ordered:
            if f[0] not in self.static:
                self._push(f, 0.0, None)
        while self.heap and pending:
            c, _, fact = heapq.heappop(self.heap)
            if fact in self.cost:
                continue
            self.cost[fact] = c
            self._insert(fact, c)
            pending.discard(fact)
            if not pending:
                break
            self._trigger(fact, c)
            self.pops += 1
            if self.pops % 128 == 0 and time.perf_counter() - t0 > self.max_seconds:
                log.warning("relaxed scorer: relaxed exploration of %s stopped after %d facts and %.2fs; "
                            "scoring with a partial relaxed plan", self.task.problem_name, len(self.cost),
                            time.perf_counter() - t0)
                self.complete = False
                break

    # ------------------------------------------------------------------ relaxed plan
    def ground_preconditions(self, si: int, binding: tuple) -> list[tuple]:
        s = self.schemas[si]
        b = list(binding) + list(s.template[s.nparams:])
        out = [(pred,) + tuple(b[t] for t in terms) for pred, terms in s.pos if pred not in self.static]
        for pred, terms in s.neg:
            atom = (pred,) + tuple(b[t] for t in terms)
            if atom in self.init:
                out.append((NEG + pred,) + atom[1:])
        return out

    def relaxed_plan(self, goal_facts: Iterable[tuple]) -> dict[tuple[int, tuple], float]:
        """hFF's relaxed plan through the best supporters: (schema index, binding) -> h_add cost."""
        plan: dict[tuple[int, tuple], float] = {}
        seen: set[tuple] = set()
        stack = [f for f in goal_facts if f in self.cost]
        while stack:
            f = stack.pop()
            if f in seen:
                continue
            seen.add(f)
            sup = self.support.get(f)
            if sup is None or sup in plan:
                continue
            plan[sup] = self.cost.get(f, self.best.get(f, 0.0))
            stack.extend(g for g in self.ground_preconditions(*sup) if g not in seen)
        return plan


def goal_facts(task) -> list[tuple]:
    """The goal as facts to reach: positive literals, and ``¬p`` for negative ones that hold initially."""
    facts = []
    for lit in task.goal:
        if lit.fact[0] == EQUALITY:
            continue
        if lit.positive:
            facts.append(tuple(lit.fact))
        elif tuple(lit.fact) in task.init:
            facts.append((NEG + lit.fact[0],) + tuple(lit.fact[1:]))
    return facts


#: the extra cost of every ground action that uses an object outside the kept set (diagnosis)
EXCLUDED_PENALTY = 100.0


def missing_objects(task, keep, max_seconds: float = 2.0) -> tuple[frozenset[str], bool]:
    """Which objects outside ``keep`` does the goal need, as far as the delete relaxation can tell?

    A relaxed plan of the *full* task in which every action using an excluded object costs
    :data:`EXCLUDED_PENALTY` more: it uses excluded objects only where the relaxation of the
    sub-task cannot reach the goal without them.  Returns (those objects, whether the relaxed goal
    is reachable in the full task at all); an empty set means the sub-task on ``keep`` is relaxed
    solvable (its failure, if it failed, lies beyond the relaxation: dead ends, room to move).
    """
    kept = set(keep) | task.protected_objects
    penalty = {o: EXCLUDED_PENALTY for o in task.objects if o not in kept}
    ex = RelaxedExploration(task, max_seconds, "effects", penalty)
    goal = goal_facts(task)
    ex.run(goal)
    if not all(f in ex.cost for f in goal):
        return frozenset(), False
    used = {o for (_, binding) in ex.relaxed_plan(goal) for o in binding if o is not None}
    return frozenset(used - kept) & frozenset(task.objects), True

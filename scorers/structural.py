"""Training-free structural object scorer (``scorer: "relaxed"``).

No model and no training data: an object's score comes from the structure of the task, in
three parts.

1. **A delete-relaxed plan** (the FF heuristic's relaxed plan).  Relaxed reachability is
   computed on the task's own action schemas, grounded lazily: a generalised Dijkstra over facts
   with h_add costs (Knuth's algorithm; exact, since an action costs its own cost plus the sum of
   its preconditions' costs).  A popped fact goes into per-pattern hash indexes and triggers the
   schemas with a precondition literal over its predicate; the rest of the precondition is joined
   over the facts popped so far, in a join order fixed per (schema, trigger literal) when the
   domain is compiled (cached per domain), so a ground action is found when its last
   precondition is popped and its cost is final.  Whenever some effects become ground during the
   join, those that already have a cost at most the binding's lower bound are dropped, and the
   join stops when none is left (branch and bound: only ground actions that can make a fact
   cheaper are completed; the facts' costs are still exact).  Static predicates are indexed up
   front and never trigger; static unary preconditions (``TRUCK(?t)`` in untyped domains) filter
   parameters.  Negative preconditions and goals are compiled away: ``not p(x)`` holds at cost 0
   if ``p(x)`` is false initially, otherwise once an action deleting ``p(x)`` is reached.  An
   action costs the number of atoms it changes (``action_costs="effects"``; ``"unit"`` is
   available), so relaxed plans walk round an obstacle rather than move it when they can.  The
   search stops once every goal fact is popped (or at ``max_seconds``, with a warning); the
   relaxed plan is read backwards from the goal through the best supporters.  Its objects and the
   goal objects form the *core*.

2. **Rings**: hop distance from the core in the object graph of the initial state (a node per
   object; objects sharing a fact of arity >= 2 are linked).  Objects of very high degree (hubs)
   are reached but not expanded, so one shared constant does not put everything at distance 2.

3. **Corridors**: for every goal literal, how far an object lies off the shortest connections
   between the literal's objects (sum of its distances to them minus the smallest such sum), in
   the graph of the goal objects and the objects some reached relaxed action uses (walls and
   unreachable cells drop out).  Routes other than the relaxed plan's get in early this way.

Each object gets a distance *level*: 0 for the core; for the *structure* (objects in a static
relation of arity >= 2: grid cells, road-network locations) the smaller of its ring and half its
corridor detour; for movable *items* (everything else: boxes, packages, trucks) its ring plus
one, corridors ignored: an item nobody asked for multiplies the state space, so it only comes
once the space around it is in.  Sets made of structure and few items are also the ones Fast
Downward rejects quickly when they are too small (the goal is relaxed-unreachable), instead of
searching a large unsolvable state space.

The score is ``gamma ** x`` (gamma = 0.9, Step 1's decay factor) with ``x`` laid out so that
Step 1's schedule (0.81 = 0.9^2, then x0.9 per round) adds one level per round: goal objects
``x = 0`` (score 1); other core objects ``x`` in [0.2, 1.8] (score above 0.81: kept in the
first round); level ``l > 0`` gives ``x`` in ``[ceil(l) + 1.1, ceil(l) + 1.9]``; objects at no
finite distance come last.  Inside a band ``x`` varies smoothly with the fractional level, the
distance from the goal objects and the relaxed cost of the cheapest reached fact whose supporter
uses the object, so the scores take many distinct values, never two.  Without a goal every
object scores 0.5.

Cost: ~0.1 s on a 15x15 MazeNamo problem (361 objects); DifficultLogistics, whose relaxed
states hold every package at every location, ~0.5 s.  Pure Python, no dependencies.
"""

from __future__ import annotations

import heapq
import logging
import math
import threading
import time
from typing import Iterable

from up_llmflax.errors import ScorerError
from up_llmflax.task import EQUALITY, ROOT_TYPE, Task
from up_llmflax.task.graph import bfs, object_graph

from .base import Scorer, Scores

log = logging.getLogger(__name__)

NEG = "¬"  # predicate prefix of a "p is false" fact; never part of a canonical PDDL name
MAX_CORRIDOR_OBJECTS = 64  # corridors cost a BFS per goal object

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
                    raise ScorerError(f"relaxed scorer: action '{schema.name}' uses undeclared parameter {arg}")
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

    def patterns(self) -> Iterable[tuple[str, tuple[int, ...]]]:
        plans = [p for _, _, p in self.triggers] + ([self.untriggered] if self.untriggered else [])
        for plan in plans:
            for st in plan:
                if st[0] in (_POS, _POS_CHECK):
                    yield st[1], st[2]


_DOMAIN_CACHE: dict[tuple, tuple] = {}
_DOMAIN_LOCK = threading.Lock()


def _compile_domain(task) -> tuple[frozenset[str], frozenset[str], list[_Schema]]:
    """Static predicates, negated predicates and compiled schemas; cached per domain."""
    key = (tuple((a.name, a.parameters, a.preconditions, a.add_effects, a.del_effects) for a in task.actions),
           tuple(sorted(task.predicates.items())),
           frozenset(lit.fact[0] for lit in task.goal if not lit.positive))
    with _DOMAIN_LOCK:
        hit = _DOMAIN_CACHE.get(key)
    if hit is not None:
        return hit
    added = {f[0] for a in task.actions for f in a.add_effects}
    static = frozenset(p for p in task.predicates if p not in added)
    neg_used = {lit.fact[0] for a in task.actions for lit in a.preconditions
                if not lit.positive and lit.fact[0] != EQUALITY}
    neg_used |= {lit.fact[0] for lit in task.goal if not lit.positive and lit.fact[0] != EQUALITY}
    deleted = {f[0] for a in task.actions for f in a.del_effects}
    neg_preds = frozenset(neg_used & deleted)
    out = (static, neg_preds, [_Schema(i, a, static, neg_preds) for i, a in enumerate(task.actions)])
    with _DOMAIN_LOCK:
        if len(_DOMAIN_CACHE) >= 16:
            _DOMAIN_CACHE.pop(next(iter(_DOMAIN_CACHE)))
        _DOMAIN_CACHE[key] = out
    return out


class _Exploration:
    """Relaxed reachability (h_add, generalised Dijkstra) from the initial state towards the goal."""

    def __init__(self, task, max_seconds: float, action_costs: str = "effects"):
        self.task = task
        self.max_seconds = max_seconds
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
        self.index: dict[str, dict[tuple, dict[tuple, list]]] = {}
        for s in self.schemas:
            for pred, pattern in s.patterns():
                self.index.setdefault(pred, {}).setdefault(pattern, {})
        self.triggers: dict[str, list] = {}
        for s in self.schemas:
            if self.live[s.index]:
                for pred, terms, plans in s.triggers:
                    self.triggers.setdefault(pred, []).append((s, terms, plans))
        self.heap: list = []
        self.counter = 0
        self.pops = 0
        self.complete = True  # False when the time budget cut the search short

    # ------------------------------------------------------------------ search
    def _insert(self, fact: tuple, c: float) -> None:
        patterns = self.index.get(fact[0])
        if patterns:
            args = fact[1:]
            for pattern, table in patterns.items():
                table.setdefault(tuple(args[k] for k in pattern), []).append((args, c))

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
            support = (s.index, tuple(b[:s.nparams]))
            for fact in live:
                self._push(fact, c, support)
            return
        st = plan[k]
        kind = st[0]
        if kind == _POS:
            bucket = self.index[st[1]][st[2]].get(tuple([b[t] for t in st[3]]))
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
            bucket = self.index[st[1]][st[2]].get(tuple([b[t] for t in st[3]]))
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
        for s, terms, plan in self.triggers.get(fact[0], ()):
            if len(terms) != len(args):
                continue
            b = list(s.template)
            allowed = self.allowed[s.index]
            ok = True
            for t, v in zip(terms, args):
                cur = b[t]
                if cur is None:
                    al = allowed[t]
                    if al is not None and v not in al:
                        ok = False
                        break
                    b[t] = v
                elif cur != v:
                    ok = False
                    break
            if ok:
                self._join(s, plan, 0, b, c, [])

    def run(self, goal_facts: Iterable[tuple]) -> None:
        t0 = time.perf_counter()
        pending = {f for f in goal_facts if f[0] not in self.static}  # static goal facts hold or never will
        for f in sorted(self.init):
            if f[0] in self.static:
                self.cost[f] = 0.0
                self._insert(f, 0.0)
        for s in self.schemas:
            if s.untriggered is not None and self.live[s.index]:
                self._join(s, s.untriggered, 0, list(s.template), 0.0, [])
        for f in sorted(self.init):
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


def _goal_facts(task) -> list[tuple]:
    facts = []
    for lit in task.goal:
        if lit.fact[0] == EQUALITY:
            continue
        if lit.positive:
            facts.append(tuple(lit.fact))
        elif tuple(lit.fact) in task.init:
            facts.append((NEG + lit.fact[0],) + tuple(lit.fact[1:]))
    return facts


def _corridor(task, adj, allowed: frozenset[str], hubs: frozenset[str]) -> dict[str, float]:
    """Detour of each object off the shortest connections between the objects of a goal literal:
    ``min over literals of (sum of distances to the literal's objects) - (its minimum)``, in the
    graph of ``allowed`` objects (the goal objects and those some reached relaxed action uses)."""
    dist_from: dict[str, dict[str, int]] = {}
    out: dict[str, float] = {}
    if len(task.goal_objects) > MAX_CORRIDOR_OBJECTS:
        return out  # one BFS per goal object: large goals keep to the rings
    for lit in task.goal:
        objs = [a for a in dict.fromkeys(lit.fact[1:]) if a in adj]
        if lit.fact[0] == EQUALITY or not objs:
            continue
        for a in objs:
            if a not in dist_from:
                dist_from[a] = bfs(adj, [a], hubs, allowed)
        common = set(dist_from[objs[0]])
        for a in objs[1:]:
            common &= dist_from[a].keys()
        if not common:
            continue
        total = {o: sum(dist_from[a][o] for a in objs) for o in common}
        low = min(total.values())
        for o, v in total.items():
            if v - low < out.get(o, math.inf):
                out[o] = v - low
    return out


class RelaxedScorer(Scorer):
    """Scores objects by relaxed-plan membership and graph distance; no training (module docstring).

    ``gamma`` should be Step 1's decay factor: with the default 0.9 each distance level is one
    round of the threshold schedule.  ``action_costs`` is ``"effects"`` (an action costs the
    number of atoms it changes, so relaxed plans prefer walking round an obstacle to moving it) or
    ``"unit"``.  ``max_seconds`` bounds the relaxed exploration (beyond it the scorer uses a
    partial relaxed plan and logs a warning).  The answer's ``info`` describes the relaxed plan
    and the exploration.
    """

    name = "relaxed"

    def __init__(self, gamma: float = 0.9, action_costs: str = "effects", max_seconds: float = 2.0,
                 hub_factor: float = 8.0, hub_min_degree: int = 16, cache_size: int = 32):
        super().__init__(cache_size)
        if not 0.0 < float(gamma) < 1.0:
            raise ScorerError(f"relaxed scorer: gamma must be in (0, 1), got {gamma}")
        if action_costs not in ("effects", "unit"):
            raise ScorerError(f"relaxed scorer: action_costs must be 'effects' or 'unit', got {action_costs!r}")
        if float(max_seconds) <= 0:
            raise ScorerError(f"relaxed scorer: max_seconds must be positive, got {max_seconds}")
        self.gamma = float(gamma)
        self.action_costs = action_costs
        self.max_seconds = float(max_seconds)
        self.hub_factor, self.hub_min_degree = float(hub_factor), int(hub_min_degree)

    def _score(self, task: Task, time_limit: float | None) -> Scores:
        objects = sorted(task.objects)
        if not objects:
            return Scores({})
        goal_objects = task.goal_objects & task.objects.keys()
        goal_facts = _goal_facts(task)
        if not goal_facts and not goal_objects:
            return Scores(dict.fromkeys(objects, 0.5), {"core": 0, "relaxed_plan": 0, "note": "no goal"})

        limit = self.max_seconds if time_limit is None else max(0.05, min(self.max_seconds, time_limit))
        ex = _Exploration(task, limit, self.action_costs)
        ex.run(goal_facts)
        plan = ex.relaxed_plan(goal_facts)
        rp_objects = {o for (_, binding) in plan for o in binding if o in task.objects}
        core = set(goal_objects) | rp_objects
        reach = _reach(ex)
        horizon = max([ex.cost[f] for f in goal_facts if f in ex.cost] + list(reach.values()) + [1.0])
        adj = object_graph(task)
        hubs = self._hubs(adj)
        ring = bfs(adj, sorted(core), hubs) if core else {}
        detour = _corridor(task, adj, frozenset(reach) | goal_objects, hubs)
        dgoal = bfs(adj, sorted(goal_objects or core), hubs)
        level = _levels(task, ex, objects, core, ring, detour)
        lmax = math.ceil(max([v for v in level.values() if v < math.inf], default=0.0))
        dmax = max(dgoal.values(), default=0) + 1
        scores = {}
        for o in objects:
            g = dgoal.get(o, dmax) / dmax  # 0 (goal) .. 1 (unreachable)
            r = min(reach[o] / horizon, 1.0) if o in reach else 1.0
            scores[o] = self.gamma ** _exponent(level[o], 0.6 * g + 0.4 * r, o in goal_objects, lmax)
        info = {"core": len(core), "relaxed_plan": len(plan), "relaxed_plan_objects": len(rp_objects),
                "goal_reached": all(f in ex.cost for f in goal_facts), "complete": ex.complete,
                "supported_facts": len(ex.support), "facts": len(ex.cost), "levels": lmax, "hubs": len(hubs)}
        log.debug("relaxed scorer: %s: %s", task.problem_name, info)
        return Scores(scores, info)

    def _hubs(self, adj: dict[str, list[str]]) -> frozenset[str]:
        """Objects of very high degree: reached by the rings, never expanded."""
        degrees = sorted(len(v) for v in adj.values())
        hub_limit = max(self.hub_min_degree, self.hub_factor * degrees[len(degrees) // 2])
        return frozenset(o for o, row in adj.items() if len(row) > hub_limit)


def _reach(ex: _Exploration) -> dict[str, float]:
    """Object -> the cost of the cheapest reached fact whose best supporter uses it (relaxed "reach")."""
    reach: dict[str, float] = {}
    for f, (_, binding) in ex.support.items():
        c = ex.best[f]
        for o in binding:
            if o is not None and c < reach.get(o, math.inf):
                reach[o] = c
    return reach


def _levels(task, ex: _Exploration, objects, core, ring, detour) -> dict[str, float]:
    """Distance levels: 0 for the core; for the structure (objects in a static relation: cells,
    roads' locations) the nearer of the ring around the core and half the detour off a goal
    literal's corridor (grid detours come in steps of two); movable items one ring later than
    their ring, and never through the corridor (each one multiplies the state space)."""
    structure = {a for f in task.init if f[0] in ex.static and len(f) > 2 for a in f[1:]}
    level: dict[str, float] = {}
    for o in objects:
        if o in core:
            level[o] = 0.0
        elif o in structure:
            level[o] = min(ring.get(o, math.inf), detour.get(o, math.inf) / 2)
        else:
            level[o] = ring.get(o, math.inf) + 1.0
    return level


def _exponent(lv: float, t: float, goal: bool, lmax: int) -> float:
    """``x`` of the score ``gamma ** x`` (see the module docstring); ``t`` in [0, 1], lower is better."""
    if goal:
        return 0.0
    if lv == 0.0:
        return 0.2 + 1.6 * t
    band = math.ceil(lv) if lv < math.inf else lmax + 1
    frac = band - lv if lv < math.inf else 0.0  # in [0, 1): nearer within the band first
    return band + 1.1 + 0.8 * (0.5 * t + 0.5 * (1.0 - frac))


__all__ = ["RelaxedScorer"]

"""Breadth-first search of a small task's state space, and the objects at the border of what a
pruned task can reach.

A pruned task the planner proves unsolvable says only "no"; the delete relaxation cannot say why
when the relaxed goal is reachable (MazeNamo: every cell the robot needs is there, but no room
to push the box that stands on its way).  Its real state space can: on small pruned tasks it has
hundreds to thousands of states, which :func:`explore` enumerates in well under a second.  The
facts true in some reachable state tell where the task can get; :func:`border_objects` names the
excluded objects of the full task's ground actions that are applicable at that border (every
precondition over kept objects true in some reached state, every other one true initially), with
what each would cost: the ground operators it adds to the set.  The loop adds the cheapest of them
and explores again (:meth:`up_llmflax.loop.Context.border_walk`), so a set grows by the few cells
and obstacles a plan needs next instead of a ring of every neighbour.

The search is exact: it expands the ground actions of :func:`~.instantiate.instantiate` (every
reachable one) with their delete effects, so an exhausted search without the goal proves the task
unsolvable, and a plan it finds (shortest in steps) is a plan of the task.  Typed STRIPS only
(negative preconditions and equality included); other tasks raise
:class:`~up_llmflax.errors.UnsupportedProblemError`.  Pure Python: meant for tasks of a few
thousand operators, bounded by ``max_states`` and ``max_seconds``.
"""

from __future__ import annotations

import time
from collections import Counter, deque
from collections.abc import Iterable
from dataclasses import dataclass, replace

from ..errors import UnsupportedProblemError
from .grounding import estimate_ground_actions
from .instantiate import GroundingTimeout, instantiate, static_predicates
from .model import EQUALITY, Fact, Task, ground_fact

#: states between two looks at the clock
_CHECK_EVERY = 256


@dataclass(frozen=True)
class Exploration:
    """What :func:`explore` found."""

    #: a shortest plan as (action, arg, ...) steps when the goal was reached, else None
    plan: tuple[tuple[str, ...], ...] | None
    #: every reachable state was expanded: with no plan, the task is proven unsolvable
    exhausted: bool
    states: int
    #: the fluent facts true in some state seen (the initial ones included)
    reached: frozenset[Fact]
    operators: int
    seconds: float


@dataclass(frozen=True)
class _Op:
    step: tuple[str, ...]
    pre: frozenset[Fact]
    neg: frozenset[Fact]
    add: frozenset[Fact]
    dele: frozenset[Fact]


def _operators(task: Task, actions, static: frozenset[str]) -> list[_Op]:
    ops = []
    for si, values in actions:
        a = task.actions[si]
        b = {p: v for (p, _), v in zip(a.parameters, values)}
        fluent = [lit for lit in a.preconditions if lit.fact[0] != EQUALITY and lit.fact[0] not in static]
        ops.append(_Op((a.name, *values),
                       frozenset(ground_fact(lit.fact, b) for lit in fluent if lit.positive),
                       frozenset(ground_fact(lit.fact, b) for lit in fluent if not lit.positive),
                       frozenset(ground_fact(f, b) for f in a.add_effects),
                       frozenset(ground_fact(f, b) for f in a.del_effects)))
    return ops


def _goal_test(task: Task, static: frozenset[str]):
    """The goal's (positive, negative) fluent facts; None when a static or equality literal of it
    does not hold (the goal is never reached)."""
    pos, neg = [], []
    for lit in task.goal:
        f = lit.fact
        if f[0] == EQUALITY:
            if (f[1] == f[2]) != lit.positive:
                return None
        elif f[0] in static:
            if (f in task.init) != lit.positive:
                return None
        else:
            (pos if lit.positive else neg).append(f)
    return pos, neg


def explore(task: Task, max_states: int = 20000, max_seconds: float = 1.0) -> Exploration:
    """Breadth-first search of ``task`` until the goal, ``max_states`` states or ``max_seconds``."""
    if not task.strips:
        raise UnsupportedProblemError("state-space exploration handles typed STRIPS only")
    t0 = time.monotonic()
    deadline = t0 + max_seconds
    static = static_predicates(task)
    ops = _operators(task, instantiate(task, deadline=deadline).actions, static)
    # states are bit masks over the fluent facts; an operator is looked at only in states holding
    # its rarest precondition (its key)
    bits: dict[Fact, int] = {}

    def mask(facts) -> int:
        m = 0
        for f in facts:
            m |= 1 << bits.setdefault(f, len(bits))
        return m

    init = mask(f for f in task.init if f[0] not in static)
    freq = Counter(f for op in ops for f in op.pre)
    keyed: dict[int, list[tuple]] = {}
    free: list[tuple] = []
    for op in ops:
        entry = (mask(op.pre), mask(op.neg), mask(op.add), ~mask(op.dele), op.step)
        if op.pre:
            keyed.setdefault(bits[min(op.pre, key=lambda f: (freq[f], f))], []).append(entry)
        else:
            free.append(entry)
    keys = 0
    for k in keyed:
        keys |= 1 << k
    reached = init

    def done(plan, exhausted, states):
        facts = [f for f, i in bits.items() if reached >> i & 1]
        return Exploration(plan, exhausted, states, frozenset(facts), len(ops), time.monotonic() - t0)

    goal = _goal_test(task, static)
    if goal is None:  # a static goal fact that does not hold: nothing to search
        return done(None, True, 1)
    goal_pos, goal_neg = mask(goal[0]), mask(goal[1])
    parent: dict[int, tuple[int, tuple[str, ...]] | None] = {init: None}
    queue = deque([init])
    expanded = 0
    while queue:
        s = queue.popleft()
        if s & goal_pos == goal_pos and not s & goal_neg:
            steps = []
            while parent[s] is not None:
                s, step = parent[s]
                steps.append(step)
            return done(tuple(reversed(steps)), False, len(parent))
        expanded += 1
        if expanded % _CHECK_EVERY == 0 and time.monotonic() > deadline:
            return done(None, False, len(parent))
        candidates = list(free)
        m = s & keys
        while m:
            low = m & -m
            candidates += keyed[low.bit_length() - 1]
            m ^= low
        for pre, neg, add, keep, step in candidates:
            if s & pre == pre and not s & neg:
                t = (s & keep) | add
                if t not in parent:
                    parent[t] = (s, step)
                    queue.append(t)
                    reached |= add
        if len(parent) >= max_states:
            return done(None, False, len(parent))
    return done(None, True, len(parent))


def border_objects(task: Task, keep: Iterable[str], reached: Iterable[Fact],
                   deadline: float | None = None) -> dict[str, int]:
    """The excluded objects of ground actions of ``task`` that are applicable at the border of the
    sub-task on ``keep``: they use a kept object, their preconditions over kept objects are all in
    ``reached`` (the facts of some reachable state of the sub-task) and the others hold initially.
    Each is mapped to the ground operators it would add to the set (:func:`estimate_ground_actions`,
    cheapest first).  With a ``deadline`` (a ``time.monotonic()`` value): past it, no grounding is
    started (:class:`~.instantiate.GroundingTimeout`), and objects not yet costed are left out."""
    if deadline is not None and time.monotonic() > deadline:
        raise GroundingTimeout("no time left to look for the border")
    kept = frozenset(keep) | task.protected_objects
    static = static_predicates(task)
    reached = frozenset(reached)
    # the actions applicable in one "state" holding every reached fact of the set and the initial
    # facts of the rest: a grounding of the task with no effects (so nothing chains), whose fluent
    # negative preconditions are dropped (each may hold in some state: a border errs on the large side)
    init = frozenset(f for f in task.init if f[0] in static or not kept.issuperset(f[1:])) | \
        frozenset(f for f in reached if kept.issuperset(f[1:]))

    def probe_schema(a):
        pre = tuple(lit for lit in a.preconditions if lit.positive or lit.fact[0] in static or lit.fact[0] == EQUALITY)
        return replace(a, preconditions=pre, add_effects=(), del_effects=())

    probe = replace(task, init=init, actions=tuple(probe_schema(a) for a in task.actions), _memo={})
    found = {v for _, values in instantiate(probe, deadline=deadline).actions
             if any(v in kept for v in values) for v in values if v not in kept}
    base = estimate_ground_actions(task, kept)
    costs = []
    for o in sorted(found):
        if deadline is not None and time.monotonic() > deadline:
            break
        costs.append((o, estimate_ground_actions(task, kept | {o}) - base))
    return dict(sorted(costs, key=lambda item: (item[1], item[0])))

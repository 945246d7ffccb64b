"""Training-free structural object scorer (``scorer: "relaxed"``).

No model and no training data: an object's score comes from the structure of the task, in
three parts.

1. **A delete-relaxed plan** (the FF heuristic's relaxed plan), from the relaxed reachability of
   :mod:`up_llmflax.task.relaxed` (lazily grounded h_add Dijkstra on the task's own schemas; an
   action costs the number of atoms it changes, so relaxed plans walk round an obstacle rather
   than move it when they can).  Its objects and the goal objects form the *core*.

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

import logging
import math

from up_llmflax.errors import ScorerError
from up_llmflax.task import EQUALITY, Task
from up_llmflax.task.graph import bfs, object_graph
from up_llmflax.task.relaxed import RelaxedExploration, goal_facts

from .base import Scorer, Scores

log = logging.getLogger(__name__)

MAX_CORRIDOR_OBJECTS = 64  # corridors cost a BFS per goal object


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
        goal = goal_facts(task)
        if not goal and not goal_objects:
            return Scores(dict.fromkeys(objects, 0.5), {"core": 0, "relaxed_plan": 0, "note": "no goal"})

        limit = self.max_seconds if time_limit is None else max(0.05, min(self.max_seconds, time_limit))
        ex = RelaxedExploration(task, limit, self.action_costs)
        ex.run(goal)
        plan = ex.relaxed_plan(goal)
        rp_objects = {o for (_, binding) in plan for o in binding if o in task.objects}
        core = set(goal_objects) | rp_objects
        reach = _reach(ex)
        horizon = max([ex.cost[f] for f in goal if f in ex.cost] + list(reach.values()) + [1.0])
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
                "goal_reached": all(f in ex.cost for f in goal), "complete": ex.complete,
                "supported_facts": len(ex.support), "facts": len(ex.cost), "levels": lmax, "hubs": len(hubs)}
        log.debug("relaxed scorer: %s: %s", task.problem_name, info)
        return Scores(scores, info)

    def _hubs(self, adj: dict[str, list[str]]) -> frozenset[str]:
        """Objects of very high degree: reached by the rings, never expanded."""
        degrees = sorted(len(v) for v in adj.values())
        hub_limit = max(self.hub_min_degree, self.hub_factor * degrees[len(degrees) // 2])
        return frozenset(o for o, row in adj.items() if len(row) > hub_limit)


def _reach(ex: RelaxedExploration) -> dict[str, float]:
    """Object -> the cost of the cheapest reached fact whose best supporter uses it (relaxed "reach")."""
    reach: dict[str, float] = {}
    for f, (_, binding) in ex.support.items():
        c = ex.best[f]
        for o in binding:
            if o is not None and c < reach.get(o, math.inf):
                reach[o] = c
    return reach


def _levels(task, ex: RelaxedExploration, objects, core, ring, detour) -> dict[str, float]:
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

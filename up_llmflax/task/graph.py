"""The object graph of a task's initial state, and breadth-first distances in any graph.

Two graphs are in use:

* :meth:`Task.adjacency <up_llmflax.task.model.Task.adjacency>` — objects linked when they share
  *any* initial fact (unary facts link an object to itself); the loop's fallback grows sets by it
  and the LLM scorer measures distances in it;
* :func:`object_graph` — objects linked when they share a fact of arity two or more, in a fixed
  order (sorted objects, facts in sorted order), so distances and ties are deterministic; the
  relaxed scorer's rings use it.

:func:`bfs` is the one breadth-first search: hop distances from sources, with *hubs* (reached but
not expanded) and an optional set of nodes it may enter.  The problem generators use it on grids.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Hashable, Iterable, Mapping

from .model import Task


def object_graph(task: Task) -> dict[str, list[str]]:
    """Object -> the other objects it shares an initial fact of arity >= 2 with (see the module)."""
    adj: dict[str, dict[str, None]] = {o: {} for o in sorted(task.objects)}
    for f in task.sorted_init():
        if len(f) == 3:  # the common case, without the general one's list building
            a, b = f[1], f[2]
            if a != b and a in adj and b in adj:
                adj[a][b] = None
                adj[b][a] = None
            continue
        args = [a for a in dict.fromkeys(f[1:]) if a in adj]
        if len(args) < 2:
            continue
        for a in args:
            row = adj[a]
            for o in args:
                if o != a:
                    row[o] = None
    return {o: list(row) for o, row in adj.items()}


def bfs(neighbours: Mapping[Hashable, Iterable[Hashable]] | Callable[[Hashable], Iterable[Hashable]],
        sources: Iterable[Hashable], hubs: frozenset = frozenset(),
        allowed: frozenset | None = None) -> dict[Hashable, int]:
    """Hop distances from ``sources`` in the graph ``neighbours`` (a mapping or a function).

    Hubs other than the sources are reached but not expanded; nodes outside ``allowed`` (when
    given) are not entered.  Sources missing from a mapping graph are ignored.
    """
    step = neighbours if callable(neighbours) else (lambda n: neighbours.get(n, ()))
    known = (lambda n: True) if callable(neighbours) else (lambda n: n in neighbours)
    dist: dict[Hashable, int] = {}
    queue: deque = deque()
    for s in sources:
        if known(s) and s not in dist:
            dist[s] = 0
            queue.append(s)
    while queue:
        node = queue.popleft()
        if node in hubs and dist[node] > 0:
            continue
        d = dist[node] + 1
        for n in step(node):
            if n not in dist and (allowed is None or n in allowed):
                dist[n] = d
                queue.append(n)
    return dist

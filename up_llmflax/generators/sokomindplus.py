"""SokomindPlus problems in the shipped form (``benchmarks/sokomindplus``).

The form, as read from all 450 shipped problems (``dev_15x15``, ``dev_18x18``, ``dev_20x20``,
``train`` = 10x10):

* a ``size`` x ``size`` grid of cells ``p0 .. p{size*size-1}``, row-major; there is **no** wall
  border: the grid's edge is simply where adjacency stops, and walls are spread over all cells;
* a **wall** is a cell with no fact at all: not ``posEmpty``, no box, no adjacency;
* boxes ``b0 .. b{k-1}`` (all with ``isBox``; no shipped file has an object without it) on
  distinct non-wall cells, numbered in random order, each as ``(oAt bK pI) (isBox bK)``;
* ``(posEmpty pI)`` for every non-wall cell without a box, in cell order, the robot's included;
* adjacency between every two orthogonally neighbouring non-wall cells, written per cell in
  cell order, neighbours in the order up, down, left, right, each as the pair of facts seen from
  the neighbour and from the cell (so every fact appears twice): for ``j`` above ``i``
  ``(upTo pj pi) (downTo pi pj)``, below ``(downTo pj pi) (upTo pi pj)``, left
  ``(leftTo pj pi) (rightTo pi pj)``, right ``(rightTo pj pi) (leftTo pi pj)``;
* the robot ``r`` on a non-wall, box-free cell; the goal ``(and (oAt bX pY) ...)`` for one or two
  distinct boxes, each to a distinct cell that is empty at the start and not the robot's.

Proportions measured over the shipped files (mean fraction of all cells; 15x15 / 18x18 / 20x20 /
10x10): walls 0.194 / 0.193 / 0.191 / 0.187 with a spread matching independent per-cell draws;
box count between ``int(0.06 n)`` and ``int(0.2 n)`` (13..45, 19..64, 24..80, 6..20),
spread evenly over that range; one goal in 61 / 60 / 62 / 72 % of the files, else two.

The generator draws every cell as wall with probability ``walls`` (default 0.19: after the
cheap dead-end filter below that leaves 0.187 walls on 10x10 and 0.189 on 15x15, against the
shipped 0.187 and 0.194), then the number of goals from ``goal_weights`` (0.6, 0.4), the box
count evenly in ``[int(boxes[0] n), int(boxes[1] n)]``, the robot and boxes on distinct free
cells, the goal boxes among the boxes and their goal cells among the remaining empty cells.

With ``pulls=N`` (``--pulls``) a grid is built backwards from its goal instead
(:func:`reverse_soko`): the same draw, the goal boxes put on their goal cells, then N random pulls.
Such a grid is solvable by construction and comes with a plan (``SokoGrid.plan``), so it can be
kept even when plain FD does not finish it (``difficulty="beyond"``): problems known to be
solvable that plain FD cannot do, like most of the shipped 18x18 and 20x20 ones.  Its make-up
differs from the shipped form's in one way: the goal boxes start where the pulls left them, not
on cells drawn at random.
"""

from __future__ import annotations

import random
import re
from collections import deque
from dataclasses import dataclass, field

from ..errors import ProblemGenerationError
from ..task.graph import bfs
from .common import (
    CandidateRejected,
    ProblemFamily,
    check_at_least,
    check_probability,
    derive_seed,
    scaled,
)

#: thresholds (seconds of plain FD) for 10x10; other sizes scale with the cube of the width
BASE_THRESHOLDS = (1.0, 3.0, 10.0)


@dataclass(frozen=True)
class SokoGrid:
    size: int
    walls: tuple[int, ...]  # wall cells, ascending
    boxes: tuple[int, ...]  # the cell of b0, b1, ...
    robot: int
    goals: tuple[tuple[int, int], ...]  # (box number, cell), in the goal's order
    #: a plan known to solve the grid (``reverse_soko``), as ``(action, arg, ...)`` steps; not
    #: part of the problem, so not compared
    plan: tuple[tuple[str, ...], ...] = field(default=(), compare=False)

    def counts(self) -> dict[str, int]:
        n = self.size * self.size
        return {"pos": n, "walls": len(self.walls), "boxes": len(self.boxes),
                "empty": n - len(self.walls) - len(self.boxes), "goals": len(self.goals)}


def _neighbours(i: int, w: int):
    """(direction, j) for the up, down, left and right neighbours of ``i`` inside the grid."""
    row, col = divmod(i, w)
    if row > 0:
        yield "up", i - w
    if row < w - 1:
        yield "down", i + w
    if col > 0:
        yield "left", i - 1
    if col < w - 1:
        yield "right", i + 1


_OPPOSITE = {"up": "down", "down": "up", "left": "right", "right": "left"}


def _direction(a: int, b: int, w: int) -> str:
    """The direction of the step from cell ``a`` to its neighbour ``b``."""
    return {-w: "up", w: "down", -1: "left", 1: "right"}[b - a]


def soko_to_pddl(grid: SokoGrid) -> str:
    """The problem text in the shipped layout (2/8/10-space indents, no final newline)."""
    n, w = grid.size * grid.size, grid.size
    wall = set(grid.walls)
    box_at = set(grid.boxes)
    ind = "        "
    objs = [f"{ind}r - robot"] + [f"{ind}b{k} - obj" for k in range(len(grid.boxes))]
    objs += [f"{ind}p{i} - pos" for i in range(n)]
    init = [f"{ind}(rAt r p{grid.robot})"]
    for k, p in enumerate(grid.boxes):
        init += [f"{ind}(oAt b{k} p{p})", f"{ind}(isBox b{k})"]
    init += [f"{ind}(posEmpty p{i})" for i in range(n) if i not in wall and i not in box_at]
    for i in range(n):
        if i in wall:
            continue
        for d, j in _neighbours(i, w):
            if j not in wall:
                init += [f"{ind}({d}To p{j} p{i})", f"{ind}({_OPPOSITE[d]}To p{i} p{j})"]
    goals = [f"          (oAt b{k} p{p})" for k, p in grid.goals]
    return ("(define (problem sokomindplus_problem)\n  (:domain sokomindplus)\n  (:objects\n"
            + "\n".join(objs) + "\n  )\n  (:init\n" + "\n".join(init)
            + "\n  )\n  (:goal\n        (and\n" + "\n".join(goals) + "\n        )\n  )\n)")


def soko_from_pddl(text: str) -> SokoGrid:
    """Read a problem in the shipped form back (for checks and statistics)."""
    n = len(re.findall(r"\bp\d+ - pos\b", text))
    size = round(n ** 0.5)
    if size * size != n:
        raise ProblemGenerationError(f"{n} cells is not a square grid")
    init, _, goal = text.partition("(:goal")
    boxes = {int(k): int(p) for k, p in re.findall(r"\(oAt b(\d+) p(\d+)\)", init)}
    if sorted(boxes) != list(range(len(boxes))):
        raise ProblemGenerationError("boxes are not numbered b0 .. b{k-1}")
    empty = {int(p) for p in re.findall(r"\(posEmpty p(\d+)\)", init)}
    walls = tuple(i for i in range(n) if i not in empty and i not in boxes.values())
    robot = int(re.search(r"\(rAt r p(\d+)\)", init).group(1))
    goals = tuple((int(k), int(p)) for k, p in re.findall(r"\(oAt b(\d+) p(\d+)\)", goal))
    return SokoGrid(size, walls, tuple(boxes[k] for k in range(len(boxes))), robot, goals)


def box_range(size: int, boxes: tuple[float, float]) -> tuple[int, int]:
    n = size * size
    return int(boxes[0] * n), int(boxes[1] * n)


def _check_params(size: int, walls: float, boxes, goal_weights) -> tuple[tuple[float, float], tuple[float, ...]]:
    if size < 3:
        raise ProblemGenerationError(f"size must be at least 3, got {size}")
    check_probability("walls", walls, below_one=True)
    try:
        lo, hi = (float(x) for x in boxes)
    except (TypeError, ValueError):
        raise ProblemGenerationError(f"boxes must be a pair MIN,MAX of cell fractions, got {boxes!r}") from None
    if not 0.0 <= lo <= hi <= 1.0:
        raise ProblemGenerationError(f"boxes must satisfy 0 <= MIN <= MAX <= 1, got {lo:g},{hi:g}")
    weights = tuple(float(x) for x in goal_weights)
    if not weights or any(x < 0 for x in weights) or sum(weights) <= 0:
        raise ProblemGenerationError(f"goal_weights must be non-negative with a positive sum, got {goal_weights!r}")
    max_goals = max(g + 1 for g, x in enumerate(weights) if x > 0)
    bmin, bmax = box_range(size, (lo, hi))
    if bmax < max_goals:
        raise ProblemGenerationError(f"boxes MAX {hi:g} gives at most {bmax} boxes on {size}x{size}, "
                              f"fewer than the {max_goals} goal boxes goal_weights asks for")
    free = size * size * (1.0 - walls)
    need = max(bmin, max_goals) + 1 + max_goals
    if free < need:
        raise ProblemGenerationError(f"walls {walls:g} leaves about {free:.0f} free cells on {size}x{size}, "
                              f"fewer than the {need} that boxes, robot and goal cells need")
    return (lo, hi), weights


def random_soko(size: int, seed: int, walls: float = 0.19, boxes: tuple[float, float] = (0.06, 0.2),
                goal_weights: tuple[float, ...] = (0.6, 0.4)) -> SokoGrid:
    """One random grid; a pure function of its arguments.  ``goal_weights[g]`` is the weight of
    ``g + 1`` goal boxes.  Raises :class:`CandidateRejected` when the walls leave too few cells."""
    boxes, goal_weights = _check_params(size, walls, boxes, goal_weights)
    rng = random.Random(seed)
    n = size * size
    wall = [rng.random() < walls for _ in range(n)]
    ngoals = rng.choices(range(1, len(goal_weights) + 1), weights=goal_weights)[0]
    bmin, bmax = box_range(size, boxes)
    k = rng.randint(max(bmin, ngoals), max(bmax, ngoals))
    free = [i for i in range(n) if not wall[i]]
    if len(free) < k + 1 + ngoals:
        raise CandidateRejected("too few free cells")
    placed = rng.sample(free, k + 1)
    robot, box_cells = placed[0], tuple(placed[1:])
    taken = set(placed)
    empty = [i for i in free if i not in taken]
    goal_boxes = rng.sample(range(k), ngoals)
    goal_cells = rng.sample(empty, ngoals)
    return SokoGrid(size, tuple(i for i in range(n) if wall[i]), box_cells, robot,
                    tuple(zip(goal_boxes, goal_cells)))


def _manhattan(a: int, b: int, w: int) -> int:
    return abs(a // w - b // w) + abs(a % w - b % w)


def _free_neighbours(w: int, taken: set):
    """The neighbours function of the grid's cells outside ``taken``, for :func:`bfs`."""
    return lambda i: [j for _, j in _neighbours(i, w) if j not in taken]


def _beyond(i: int, d: str, w: int) -> int | None:
    """The cell next to ``i`` in direction ``d``, None at the grid's edge."""
    return next((j for e, j in _neighbours(i, w) if e == d), None)


def _walk(w: int, taken: set, start: int, end: int) -> list[int]:
    """A shortest path of cells from ``start`` to ``end`` through cells outside ``taken`` (the end
    must be reachable)."""
    dist = bfs(_free_neighbours(w, taken), [end])
    path = [start]
    while path[-1] != end:
        here = path[-1]
        path.append(next(j for _, j in _neighbours(here, w) if dist.get(j) == dist[here] - 1))
    return path


def _pull_route(w: int, taken: set, robot: int, box: int, home: int, banned: set) -> list[tuple[int, int]]:
    """The pulls that bring the box on cell ``box`` as near to ``home`` as pulls can (Manhattan
    distance; the fewest pulls among the nearest), the other boxes standing still: a list of
    (box cell, robot's cell after) per pull.  ``taken``: walls and the other boxes; no pull puts
    the box or the robot on a cell of ``banned``.  A breadth-first search over (box cell, the
    robot's side of it)."""
    def sides(b: int, r: int) -> list[int]:
        """The box's neighbours the robot reaches from ``r``."""
        seen = bfs(_free_neighbours(w, taken | {b}), [r])
        return [j for _, j in _neighbours(b, w) if j in seen]

    start = sides(box, robot)
    if not start:
        return []
    seen = {(box, r) for r in start}
    parent: dict[tuple[int, int], tuple[int, int] | None] = {(box, start[0]): None}
    queue = deque([((box, start[0]), start)])  # a state with the sides the robot reaches from it
    best = (box, start[0])
    while queue:
        (b, r), reached = queue.popleft()
        for s in reached:
            t = _beyond(s, _direction(b, s, w), w)
            if t is None or t in taken or s in banned or t in banned:
                continue
            nxt = (s, t)
            if nxt in seen:
                continue
            nxt_sides = sides(s, t)
            seen.update((s, r2) for r2 in nxt_sides)
            parent[nxt] = (b, r)
            queue.append((nxt, nxt_sides))
            if _manhattan(s, home, w) < _manhattan(best[0], home, w):
                best = nxt
    route = []
    while parent[best] is not None:
        route.append(best)
        best = parent[best]
    return route[::-1]


def reverse_soko(size: int, seed: int, pulls: int, walls: float = 0.19, boxes: tuple[float, float] = (0.06, 0.2),
                 goal_weights: tuple[float, ...] = (0.6, 0.4), block: float = 0.8) -> SokoGrid:
    """A grid solvable by construction, with the plan that solves it (``SokoGrid.plan``).

    It starts from :func:`random_soko`'s grid (its walls, box count, robot and goal) with the goal
    boxes moved onto their goal cells, and plays backwards: the robot walks to a box and steps
    back, drawing the box after it (a pull).  Each goal box in turn is pulled as near as pulls can
    bring it to the cell the draw gave it (so the goal boxes start about as far from their goal
    cells as in the shipped form, where that cell is where they start), then ``pulls`` random
    pulls move the other boxes, which the plan then has to push back out of the way: with
    probability ``block`` (when there is one) a pull that puts a box on a cell of a goal box's way.  Each pull
    undone is a push, so the pushes in the opposite order, with the walks between them reversed,
    solve the grid.  No pull leaves a box or the robot on a goal cell, so the goal cells are empty
    at the start, as in the shipped form; a random pull keeps at least 0.9 of the cells the robot
    reaches (without that the pulls soon shut it in a pocket).  A pure function of its arguments.
    Raises :class:`CandidateRejected` when a goal box cannot be pulled off its goal cell.
    """
    grid = random_soko(size, seed, walls, boxes, goal_weights)
    rng = random.Random(derive_seed(seed, pulls, "sokomindplus-pulls"))
    w, wall = size, set(grid.walls)
    at = list(grid.boxes)
    goal_cells = {cell for _, cell in grid.goals}
    for k, cell in grid.goals:
        at[k] = cell
    robot = grid.robot
    undone = []  # per pull: the robot's walk to the box, the box, its cell, the robot's cell after

    def pull(k: int, s: int, t: int) -> None:
        nonlocal robot
        taken = wall | set(at)
        undone.append((_walk(w, taken, robot, s), k, at[k], s, t))
        at[k], robot = s, t

    for k, cell in grid.goals:
        others = wall | {c for j, c in enumerate(at) if j != k}
        route = _pull_route(w, others, robot, cell, grid.boxes[k], goal_cells)
        if not route:
            raise CandidateRejected("a goal box cannot be pulled off its goal cell")
        for s, t in route:
            pull(k, s, t)
    goal_boxes = {k for k, _ in grid.goals}
    way = {c for _, _, c, s, t in undone} | {s for _, _, c, s, t in undone}  # the goal boxes' cells on their way
    way -= set(at)
    for _ in range(pulls):
        taken = wall | set(at)
        reach = bfs(_free_neighbours(w, taken), [robot])
        moves = []
        for k, c in enumerate(at):
            if k in goal_boxes:
                continue
            for d, s in _neighbours(c, w):
                t = _beyond(s, d, w)
                if s in reach and t is not None and t not in taken and not {s, t} & goal_cells:
                    moves.append((k, s, t))
        roomy = [m for m in moves
                 if len(bfs(_free_neighbours(w, (taken - {at[m[0]]}) | {m[1]}), [m[2]])) >= 0.9 * len(reach)]
        if not (roomy or moves):
            break
        moves = roomy or moves
        onto = [m for m in moves if m[1] in way]
        pull(*rng.choice(onto if onto and rng.random() < block else moves))
    plan = []
    for path, k, c, s, t in reversed(undone):
        plan.append((f"pushboxwhen{_direction(t, s, w)}", "r", f"b{k}", f"p{t}", f"p{s}", f"p{c}"))
        back = path[::-1]
        plan += [(f"moveforwardwhen{_direction(a, b, w)}", "r", f"p{a}", f"p{b}") for a, b in zip(back, back[1:])]
    return SokoGrid(size, grid.walls, tuple(at), robot, grid.goals, tuple(plan))


def unsolvable_reason(grid: SokoGrid) -> str:
    """A cheap certain reason why the grid cannot be solved, or ''.

    Walls never move: the robot, every goal box and its goal cell must be in one wall-free
    component; and a goal box off its goal cell with walls (or the edge) on two perpendicular
    sides can never be pushed."""
    w, wall = grid.size, set(grid.walls)
    seen = bfs(_free_neighbours(w, wall), [grid.robot])
    for k, cell in grid.goals:
        if grid.boxes[k] not in seen or cell not in seen:
            return "goal walled off"
    for k, cell in grid.goals:
        b = grid.boxes[k]
        free = {d for d, j in _neighbours(b, w) if j not in wall}
        if b != cell and not ({"up", "down"} <= free or {"left", "right"} <= free):
            return "goal box stuck"
    return ""


def default_thresholds(size: int) -> tuple[float, float, float]:
    """(easy, medium, hard) FD seconds: 10x10 1 / 3 / 10 s, scaled with (size/10)^3 (15x15
    about 3.4 / 10 / 34 s), never below half the 10x10 values.  A first guess from a few FD runs
    on a 2-core machine; the labels depend on the machine, pass your own."""
    return scaled(BASE_THRESHOLDS, max(0.5, (size / 10.0) ** 3))


class SokomindPlusFamily(ProblemFamily):
    name = "sokomindplus"
    FLAGS = ("size", "walls", "boxes", "goal_weights", "pulls")

    def __init__(self, size: int, walls: float = 0.19, boxes: tuple[float, float] = (0.06, 0.2),
                 goal_weights: tuple[float, ...] = (0.6, 0.4), pulls: int = 0):
        self.boxes, self.goal_weights = _check_params(size, walls, boxes, goal_weights)
        self.size, self.walls, self.pulls = size, walls, check_at_least("pulls", pulls, 0)

    def parameters(self) -> dict:
        head = {"size": self.size, "walls": self.walls, "boxes": list(self.boxes),
                "goal_weights": list(self.goal_weights)}
        return {**head, "pulls": self.pulls} if self.pulls else head

    def draw(self, seed: int) -> SokoGrid:
        if self.pulls:
            return reverse_soko(self.size, seed, self.pulls, self.walls, self.boxes, self.goal_weights)
        return random_soko(self.size, seed, self.walls, self.boxes, self.goal_weights)

    def known_plan(self, grid: SokoGrid):
        return grid.plan or None

    def prefilter(self, grid: SokoGrid) -> str:
        return unsolvable_reason(grid)

    def to_pddl(self, grid: SokoGrid) -> str:
        return soko_to_pddl(grid)

    def describe(self, grid: SokoGrid) -> dict:
        return {"robot": f"p{grid.robot}", "goals": [f"b{k} p{p}" for k, p in grid.goals],
                "objects": grid.counts()}

    def default_thresholds(self) -> tuple[float, float, float]:
        return default_thresholds(self.size)

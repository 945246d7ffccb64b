"""MazeNamo problems in the shipped form (``benchmarks/mazenamo``):

* a ``size`` x ``size`` grid of cells ``p0 .. p{size*size-1}``, row-major, row 0 at the top;
* the outer ring of cells is wall, like the shipped files (a 10x10 problem has an 8x8 interior);
* every box or wall on cell ``p{i}`` is the obstacle ``o{i+1}`` with ``(oAt o{i+1} p{i})``;
  a **wall** is an obstacle with no other facts (no ``isMoveable``/``onGround``/``clear``, so no
  action can touch it); a heavy box has ``isHeavy isMoveable onGround clear``, a light box
  ``isLight isMoveable onGround clear``; a cell without obstacle has ``(posEmpty p{i})``;
* adjacency is complete (walls are obstacles, not missing edges): ``(upTo p{i} p{i+size})``
  (``p{i}`` is above ``p{i+size}``), ``(downTo p{i} p{i-size})``, ``(leftTo p{i} p{i+1})``,
  ``(rightTo p{i} p{i-1})``, for the neighbours inside the grid;
* the robot ``r`` starts on an empty interior cell facing one of four directions, hand empty;
  the goal is ``(rAt r p{g})`` for another empty interior cell.

Interior cells other than the robot's and the goal's are drawn independently: wall with
probability ``walls`` (Flax's generator: 0.2), else heavy box with ``heavy`` (0.1), else light
box with ``light`` (0.15), else empty.
"""

from __future__ import annotations

import random
import re
from collections import Counter
from dataclasses import dataclass

from ..errors import ProblemGenerationError
from ..task.graph import bfs
from .common import ProblemFamily, check_probability, scaled

WALL, HEAVY, LIGHT = "wall", "heavy", "light"
DIRECTIONS = ("Up", "Down", "Left", "Right")
#: thresholds (seconds of plain FD) for 10x10: easy < 1.5, medium < 4, hard < 10, else expert
BASE_THRESHOLDS = (1.5, 4.0, 10.0)


@dataclass(frozen=True)
class Grid:
    size: int
    cells: tuple[str | None, ...]  # per cell index: WALL, HEAVY, LIGHT or None (empty)
    robot: int
    goal: int
    direction: str  # one of DIRECTIONS

    def counts(self) -> dict[str, int]:
        c = Counter(self.cells)
        return {"pos": len(self.cells), "obstacle": sum(1 for x in self.cells if x is not None),
                "walls": c[WALL], "heavy": c[HEAVY], "light": c[LIGHT],
                "total": 1 + len(self.cells) + sum(1 for x in self.cells if x is not None)}


def _check_params(size: int, walls: float, heavy: float, light: float) -> None:
    if size < 4:
        raise ProblemGenerationError(f"size must be at least 4 (the border is wall), got {size}")
    for name, v in (("walls", walls), ("heavy", heavy), ("light", light)):
        check_probability(name, v)
    if walls + heavy + light > 1.0 + 1e-9:
        raise ProblemGenerationError(f"walls + heavy + light must be at most 1, got {walls + heavy + light:g}")


def interior(size: int) -> list[int]:
    return [r * size + c for r in range(1, size - 1) for c in range(1, size - 1)]


def random_grid(size: int, seed: int, walls: float = 0.2, heavy: float = 0.1,
                light: float = 0.15) -> Grid:
    """One random grid; a pure function of its arguments."""
    _check_params(size, walls, heavy, light)
    rng = random.Random(seed)
    inner = interior(size)
    robot, goal = rng.sample(inner, 2)
    direction = DIRECTIONS[rng.randrange(4)]
    cells: list[str | None] = [WALL] * (size * size)
    for i in inner:
        u = rng.random()  # drawn for every interior cell, so the stream does not depend on r/g
        if i in (robot, goal):
            cells[i] = None
        elif u < walls:
            cells[i] = WALL
        elif u < walls + heavy:
            cells[i] = HEAVY
        elif u < walls + heavy + light:
            cells[i] = LIGHT
        else:
            cells[i] = None
    return Grid(size, tuple(cells), robot, goal, direction)


def grid_to_pddl(grid: Grid) -> str:
    """The problem text, in the shipped benchmarks' exact layout (tabs, order, no final newline)."""
    n, w = grid.size * grid.size, grid.size
    objs = ["\t\tr - robot"]
    for i, kind in enumerate(grid.cells):
        objs.append(f"\t\tp{i} - pos")
        if kind is not None:
            objs.append(f"\t\to{i + 1} - obstacle")
    init = [f"\t\t(rAt r p{grid.robot})", "\t\t(handempty)", f"\t\t(dirIs{grid.direction} r)"]
    for i, kind in enumerate(grid.cells):
        row, col = divmod(i, w)
        if kind is None:
            init.append(f"\t\t(posEmpty p{i})")
        else:
            o = f"o{i + 1}"
            init.append(f"\t\t(oAt {o} p{i})")
            if kind in (HEAVY, LIGHT):
                init.append(f"\t\t({'isHeavy' if kind == HEAVY else 'isLight'} {o})")
                init += [f"\t\t(isMoveable {o})", f"\t\t(onGround {o})", f"\t\t(clear {o})"]
        if row < w - 1:
            init.append(f"\t\t(upTo p{i} p{i + w})")
        if row > 0:
            init.append(f"\t\t(downTo p{i} p{i - w})")
        if col < w - 1:
            init.append(f"\t\t(leftTo p{i} p{i + 1})")
        if col > 0:
            init.append(f"\t\t(rightTo p{i} p{i - 1})")
    assert len(grid.cells) == n
    return ("(define (problem mazenamo_problem)\n    (:domain mazenamo)\n    (:objects\n"
            + "\n".join(objs) + "\n    )\n    (:init\n" + "\n".join(init)
            + f"\n    )\n    (:goal\n\t\t(rAt r p{grid.goal})\n    )\n    )")


def grid_from_pddl(text: str) -> Grid:
    """Read a grid back from a problem in the shipped form (for checks and statistics)."""
    n = len(re.findall(r"\bp\d+ - pos\b", text))
    size = round(n ** 0.5)
    if size * size != n:
        raise ProblemGenerationError(f"{n} cells is not a square grid")
    cells: list[str | None] = [None] * n
    kinds = {o: HEAVY for o in re.findall(r"\(isHeavy (o\d+)\)", text)}
    kinds.update({o: LIGHT for o in re.findall(r"\(isLight (o\d+)\)", text)})
    for o, p in re.findall(r"\(oAt (o\d+) p(\d+)\)", text):
        cells[int(p)] = kinds.get(o, WALL)
    robot = int(re.search(r"\(rAt r p(\d+)\)", text).group(1))
    goal = int(re.search(r"\(:goal\s*\(rAt r p(\d+)\)", text).group(1))
    direction = re.search(r"\(dirIs(Up|Down|Left|Right) r\)", text).group(1)
    return Grid(size, tuple(cells), robot, goal, direction)


def goal_reachable(grid: Grid) -> bool:
    """Whether the goal is connected to the robot through non-wall cells (necessary, not
    sufficient: walls never move, boxes may or may not)."""
    w = grid.size

    def open_neighbours(i: int):
        row, col = divmod(i, w)
        return [j for j, ok in ((i - w, row > 0), (i + w, row < w - 1), (i - 1, col > 0), (i + 1, col < w - 1))
                if ok and grid.cells[j] != WALL]

    return grid.goal in bfs(open_neighbours, [grid.robot])


def default_thresholds(size: int) -> tuple[float, float, float]:
    """(easy, medium, hard) upper bounds in FD seconds for a ``size`` grid.

    10x10: 1.5 / 4 / 10 s; other sizes scale with the cube of the interior width (12x12:
    about 2.9 / 7.8 / 19.5 s, 15x15: 6.4 / 17 / 43 s), never below half the 10x10 values.
    Measured on a 2-core machine: on another machine the labels shift, pass your own."""
    return scaled(BASE_THRESHOLDS, max(0.5, ((size - 2) / 8.0) ** 3))


class MazeNamoFamily(ProblemFamily):
    name = "mazenamo"
    FLAGS = ("size", "walls", "heavy", "light")

    def __init__(self, size: int, walls: float = 0.2, heavy: float = 0.1, light: float = 0.15):
        _check_params(size, walls, heavy, light)
        self.size, self.walls, self.heavy, self.light = size, walls, heavy, light

    def parameters(self) -> dict:
        return {"size": self.size, "walls": self.walls, "heavy": self.heavy, "light": self.light}

    def draw(self, seed: int) -> Grid:
        return random_grid(self.size, seed, self.walls, self.heavy, self.light)

    def prefilter(self, grid: Grid) -> str:
        return "" if goal_reachable(grid) else "goal walled off"

    def to_pddl(self, grid: Grid) -> str:
        return grid_to_pddl(grid)

    def describe(self, grid: Grid) -> dict:
        return {"robot": f"p{grid.robot}", "goal": f"p{grid.goal}", "objects": grid.counts()}

    def default_thresholds(self) -> tuple[float, float, float]:
        return default_thresholds(self.size)

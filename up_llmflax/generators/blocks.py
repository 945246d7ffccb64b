"""Object-rich Blocks World problems for the IPC 4-operator domain (``domains/blocks``).

The form follows the IPC tasks (``(define (problem BLOCKS-n-k) (:domain BLOCKS) ...)``), with
lowercase names and many more blocks:

* blocks ``b1 .. bN`` on one ``(:objects ... - block)`` list (lines wrapped at 79 characters);
* the init: ``(clear x)`` for the top of every tower, ``(ontable x)`` for every bottom, ``(on x
  y)`` for each tower bottom to top (towers in random order), then ``(handempty)``;
* the goal ``(and ...)`` of a few atoms ``(on x y)`` or ``(ontable x)``, in the order drawn.

Parameters: ``blocks`` (count, or a range MIN,MAX drawn uniformly; default 150), ``max_height``
(each tower's height is drawn uniformly in 1..max_height from a random order of the blocks;
default 10), ``goals`` (atoms, MIN,MAX; default 2,5), ``ontable`` (probability that an atom is
``(ontable x)``; default 0.2) and ``buried`` (probability that a goal atom's block, and the
block it is to be put on, is drawn among the blocks with another block on them, so that the
plan has to unstack those first; default 0.75; otherwise among all blocks).

The goal atoms are consistent and none is true initially: each block is placed once, at most
one block is put on any block, no ``on`` chain is a cycle and ``(ontable x)`` only names a block
that is not on the table.  Such a goal is always reachable (put everything on the table, then
build the chains bottom up), so no cheap filter is needed.  Plans may be short (two goal atoms
on clear blocks take four steps), hence ``min_plan_length`` 4.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

from ..errors import ProblemGenerationError
from .common import CandidateRejected, ProblemFamily, check_at_least, check_count, check_probability, fill, scaled

#: thresholds (seconds of plain FD) for 150 blocks; other counts scale with (blocks / 150)^2
BASE_THRESHOLDS = (12.0, 20.0, 40.0)
BASE_BLOCKS = 150
#: tries to draw one goal atom that fits the ones drawn before
GOAL_TRIES = 200


@dataclass(frozen=True)
class BlocksWorld:
    towers: tuple[tuple[str, ...], ...]  # each bottom to top, as listed
    goals: tuple[tuple[str, ...], ...]  # ("on", x, y) or ("ontable", x), as listed

    def blocks(self) -> list[str]:
        return sorted((x for t in self.towers for x in t), key=lambda x: int(x[1:]))

    def counts(self) -> dict[str, int]:
        return {"blocks": sum(len(t) for t in self.towers), "towers": len(self.towers),
                "goals": len(self.goals), "blocks_above_goal_blocks": len(self.above_goal_blocks())}

    def above_goal_blocks(self) -> set[str]:
        """The blocks initially above a block the goal names (they have to move)."""
        named = {x for g in self.goals for x in g[1:]}
        return {t[j] for t in self.towers for i, x in enumerate(t) if x in named for j in range(i + 1, len(t))}


@dataclass(frozen=True)
class BlocksParams:
    blocks: tuple[int, int] | int = 150
    max_height: int = 10
    goals: tuple[int, int] | int = (2, 5)
    ontable: float = 0.2
    buried: float = 0.75

    def checked(self) -> BlocksParams:
        blocks = check_count("blocks", self.blocks, 2)
        check_at_least("max_height", self.max_height, 1)
        goals = check_count("goals", self.goals, 1)
        if goals[1] >= blocks[0]:
            raise ProblemGenerationError(f"goals MAX {goals[1]} needs more blocks than blocks MIN {blocks[0]}")
        check_probability("ontable", self.ontable)
        check_probability("buried", self.buried)
        return BlocksParams(blocks, self.max_height, goals, self.ontable, self.buried)


def random_blocks(params: BlocksParams, seed: int) -> BlocksWorld:
    """One random problem; a pure function of ``params`` and ``seed``."""
    q = params.checked()
    rng = random.Random(seed)
    order = [f"b{i}" for i in range(1, rng.randint(*q.blocks) + 1)]
    rng.shuffle(order)
    towers = []
    while order:
        h = rng.randint(1, q.max_height)
        towers.append(tuple(order[:h]))
        order = order[h:]
    return BlocksWorld(tuple(towers), _goals(rng, q, towers))


def _goals(rng: random.Random, q: BlocksParams, towers) -> tuple[tuple[str, ...], ...]:
    below = {x: (t[i - 1] if i else None) for t in towers for i, x in enumerate(t)}
    names = sorted(below, key=lambda x: int(x[1:]))
    covered = sorted({t[i] for t in towers for i in range(len(t) - 1)}, key=lambda x: int(x[1:]))
    target: dict[str, str | None] = {}  # goal block -> the block it goes on (None: the table)
    goals: list[tuple[str, ...]] = []

    def pick() -> str:
        return rng.choice(covered if covered and rng.random() < q.buried else names)

    for _ in range(rng.randint(*q.goals)):
        for _ in range(GOAL_TRIES):
            x = pick()
            if x in target:
                continue
            if rng.random() < q.ontable:
                if below[x] is not None:
                    target[x] = None
                    goals.append(("ontable", x))
                    break
                continue
            y = pick()
            if y == x or y in target.values() or below[x] == y or _reaches(target, y, x):
                continue
            target[x] = y
            goals.append(("on", x, y))
            break
        else:
            raise CandidateRejected("no consistent goal atom")
    return tuple(goals)


def _reaches(target: dict[str, str | None], start: str, x: str) -> bool:
    """Whether the goal's ``on`` chain from ``start`` downwards passes ``x`` (a cycle if x goes on start)."""
    z: str | None = start
    while z is not None:
        if z == x:
            return True
        z = target.get(z)
    return False


def blocks_to_pddl(p: BlocksWorld) -> str:
    """The problem text in the IPC layout (lowercase, lines wrapped at 79 characters)."""
    init = [f"(clear {t[-1]})" for t in p.towers] + [f"(ontable {t[0]})" for t in p.towers]
    init += [f"(on {t[i]} {t[i - 1]})" for t in p.towers for i in range(1, len(t))] + ["(handempty)"]
    goal = [f"({' '.join(g)})" for g in p.goals]
    n = sum(len(t) for t in p.towers)
    lines = [f"(define (problem blocks-{n})", "(:domain blocks)"]
    lines += fill([*p.blocks(), "- block)"], "(:objects")
    lines += fill(init, "(:init")
    lines[-1] += ")"
    lines += fill(goal, "(:goal (and", "            ")
    lines[-1] += "))"
    return "\n".join(lines + [")", ""])


def default_thresholds(blocks: tuple[int, int]) -> tuple[float, float, float]:
    """(easy, medium, hard) FD seconds: 150 blocks 12 / 20 / 40 s (plain FD took 10 to 14 s on
    them, about 85 % translation), scaled with (blocks / 150)^2 (the ground stack/unstack
    operators grow with its square), never below a tenth.  Measured on a 2-core machine shared
    with other work: on another machine the labels shift, pass your own."""
    mean = sum(blocks) / 2
    return scaled(BASE_THRESHOLDS, max(0.1, (mean / BASE_BLOCKS) ** 2))


class BlocksFamily(ProblemFamily):
    name = "blocks"
    size_key = "blocks"
    min_plan_length = 4
    FLAGS = ("blocks", "max_height", "goals", "ontable", "buried")

    def __init__(self, params: BlocksParams | None = None, **kwargs):
        self.params = (params or BlocksParams(**kwargs)).checked()

    def parameters(self) -> dict:
        q = self.params
        return {"blocks": list(q.blocks), "max_height": q.max_height, "goals": list(q.goals),
                "ontable": q.ontable, "buried": q.buried}

    def draw(self, seed: int) -> BlocksWorld:
        return random_blocks(self.params, seed)

    def to_pddl(self, problem: BlocksWorld) -> str:
        return blocks_to_pddl(problem)

    def describe(self, problem: BlocksWorld) -> dict:
        return {"goals": [" ".join(g) for g in problem.goals], "objects": problem.counts()}

    def default_thresholds(self) -> tuple[float, float, float]:
        return default_thresholds(self.params.blocks)

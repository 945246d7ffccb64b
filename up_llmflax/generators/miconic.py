"""Object-rich problems for the STRIPS miconic domain (``domains/miconic``).

The form follows the IPC tasks (``(define (problem mixed-f10-p5-...) (:domain miconic) ...)``),
with many more floors and passengers:

* objects ``p0 .. p{P-1} - passenger`` and ``f0 .. f{F-1} - floor`` (lines wrapped at 79
  characters);
* the init: ``(above fi fj)`` for every ``i < j`` (the complete order: ``fj`` is above ``fi``),
  a block of lines per ``fi`` followed by a blank line; ``(origin p f)`` and ``(destin p f)`` for
  every passenger, a pair of lines each followed by a blank line; then ``(lift-at f0)``, where
  every IPC task starts the lift;
* the goal ``(and (served p) ...)`` for a few passengers, one a line, in the order drawn.

Like the IPC tasks, the init has no ``boarded``, ``not-boarded`` or ``not-served`` facts (the
domain declares the last two; no action uses them).  Each passenger's origin and destination are
two different floors drawn uniformly, so every goal is reachable (the lift goes between any two
floors) and none holds initially.

Parameters: ``floors`` (default 150), ``passengers`` (a count or MIN,MAX; default 600) and
``goals`` (goal passengers, MIN,MAX; default 2,5).  The IPC tasks go up to 60 floors and 30
passengers.  Plain Fast Downward's time here is almost all translation and grows with the floors
squared (the ``above`` facts and the ``up``/``down`` operators); the passengers add little (each
has one ``board`` and one ``depart`` operator).  30 floors and 200 passengers take about 0.3 s,
100 floors and 1000 passengers about 1.5 s, so the defaults are 150 floors (3 to 4 s).
"""

from __future__ import annotations

import random
from dataclasses import dataclass

from ..errors import ProblemGenerationError
from .common import ProblemFamily, check_at_least, check_count, fill, scaled

#: thresholds (seconds of plain FD) at the defaults; other sizes scale with floors^2 + 2 passengers
BASE_THRESHOLDS = (3.5, 7.0, 14.0)
BASE_FLOORS, BASE_PASSENGERS = 150, 600


@dataclass(frozen=True)
class Elevator:
    floors: int
    trips: tuple[tuple[int, int], ...]  # per passenger p{i}: (origin floor, destination floor)
    goals: tuple[int, ...]  # the served passengers, as listed

    def counts(self) -> dict[str, int]:
        return {"floors": self.floors, "passengers": len(self.trips), "goals": len(self.goals),
                "total": self.floors + len(self.trips)}


@dataclass(frozen=True)
class MiconicParams:
    floors: int = 150
    passengers: tuple[int, int] | int = 600
    goals: tuple[int, int] | int = (2, 5)

    def checked(self) -> MiconicParams:
        check_at_least("floors", self.floors, 2)
        passengers = check_count("passengers", self.passengers, 1)
        goals = check_count("goals", self.goals, 1)
        if goals[1] > passengers[0]:
            raise ProblemGenerationError(f"goals MAX {goals[1]} exceeds passengers MIN {passengers[0]}")
        return MiconicParams(self.floors, passengers, goals)


def random_elevator(params: MiconicParams, seed: int) -> Elevator:
    """One random problem; a pure function of ``params`` and ``seed``."""
    q = params.checked()
    rng = random.Random(seed)
    trips = tuple(tuple(rng.sample(range(q.floors), 2)) for _ in range(rng.randint(*q.passengers)))
    goals = tuple(rng.sample(range(len(trips)), rng.randint(*q.goals)))
    return Elevator(q.floors, trips, goals)  # type: ignore[arg-type]


def miconic_to_pddl(p: Elevator) -> str:
    """The problem text in the IPC layout (blank lines between the blocks of facts)."""
    n = len(p.trips)
    lines = [f"(define (problem mixed-f{p.floors}-p{n})", "   (:domain miconic)"]
    objects = fill([*(f"p{i}" for i in range(n)), "- passenger"], "   (:objects", " " * 13)
    objects += fill([*(f"f{i}" for i in range(p.floors)), "- floor)"], " " * 13, " " * 13)
    lines += objects + ["", "", "(:init"]
    for i in range(p.floors - 1):
        lines += [f"(above f{i} f{j})" for j in range(i + 1, p.floors)] + [""]
    lines += ["", ""]
    for i, (a, b) in enumerate(p.trips):
        lines += [f"(origin p{i} f{a})", f"(destin p{i} f{b})", ""]
    lines += ["", "", "", "", "", "(lift-at f0)", ")", "", "", "(:goal (and "]
    lines += [f"(served p{i})" for i in p.goals]
    return "\n".join(lines + ["))", ")", ""])


def default_thresholds(q: MiconicParams) -> tuple[float, float, float]:
    """(easy, medium, hard) FD seconds: at the defaults 3.5 / 7 / 14 s (plain FD took 2.6 to
    4.3 s on them, almost all translation), scaled with floors^2 + 2 passengers relative to the
    defaults, never below a tenth.  Measured on a 2-core machine shared with other work: on
    another machine the labels shift, pass your own."""
    q = q.checked()
    size = q.floors ** 2 + sum(q.passengers)
    return scaled(BASE_THRESHOLDS, max(0.1, size / (BASE_FLOORS ** 2 + 2 * BASE_PASSENGERS)))


class MiconicFamily(ProblemFamily):
    name = "miconic"
    size_key = "floors"
    min_plan_length = 4
    FLAGS = ("floors", "passengers", "goals")

    def __init__(self, params: MiconicParams | None = None, **kwargs):
        self.params = (params or MiconicParams(**kwargs)).checked()

    def parameters(self) -> dict:
        q = self.params
        return {"floors": q.floors, "passengers": list(q.passengers), "goals": list(q.goals)}

    def draw(self, seed: int) -> Elevator:
        return random_elevator(self.params, seed)

    def to_pddl(self, problem: Elevator) -> str:
        return miconic_to_pddl(problem)

    def describe(self, problem: Elevator) -> dict:
        return {"goals": [f"served p{i}" for i in problem.goals], "objects": problem.counts()}

    def default_thresholds(self) -> tuple[float, float, float]:
        return default_thresholds(self.params)

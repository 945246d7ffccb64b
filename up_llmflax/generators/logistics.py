"""Object-rich problems for the typed IPC logistics domain (``domains/logistics``).

The form follows the IPC tasks (``(define (problem logistics-a-b) (:domain logistics) ...)``),
with many more objects and names that tell the city apart:

* objects one type a line, like the IPC files: airplanes ``apn{j}``, airports ``apt{c}`` (one
  per city), locations ``pos{c}_{i}`` (numbered from 1 per city), cities ``cit{c}``, trucks
  ``tru{c}`` (one per city) and packages ``obj{c}_{i}`` (city ``c`` of its initial place,
  numbered from 1 per city); long lines wrapped at 79 characters;
* the init: ``(at apn{j} apt)`` for the airplanes, then per city its truck's ``at`` and its
  packages' ``at``, then ``(in-city place cit{c})`` for every location and airport;
* the goal ``(and (at obj place) ...)`` for a few packages, in the order drawn.

Parameters: ``cities`` (default 20), ``locations`` (non-airport locations per city, MIN,MAX
drawn uniformly per city; default 2,4), ``planes`` (default 3), ``packages`` (in all, a count or
MIN,MAX; default 150; each in a uniformly drawn city and place of it, airports included),
``goals`` (goal packages, MIN,MAX; default 2,5) and ``cross_city`` (probability that a goal
package has to go to another city; default 0.5).  Trucks and airplanes start on uniformly drawn
places of their city and on airports.

A goal never holds initially (the goal place differs from the package's place), and every goal
is reachable: each city has a truck that drives between all its places, and the airplanes fly
between all airports (so ``planes`` must be at least 1 with more than one city).
"""

from __future__ import annotations

import random
from dataclasses import dataclass

from ..errors import ProblemGenerationError
from .common import ProblemFamily, check_at_least, check_count, check_probability, check_range, fill, scaled

#: thresholds (seconds of plain FD) at the defaults (20 cities, 150 packages); other sizes scale
#: with the ground load/unload operators, about packages x places
BASE_THRESHOLDS = (5.5, 11.0, 22.0)
BASE_LOAD = 150 * 20 * 4


@dataclass(frozen=True)
class LogisticsTask:
    locations: tuple[int, ...]  # per city: its non-airport locations
    planes: tuple[str, ...]  # the airport of apn{j}
    trucks: tuple[str, ...]  # the place of tru{c}
    packages: tuple[tuple[str, ...], ...]  # per city: the place of obj{c}_{i}
    goals: tuple[tuple[str, str], ...]  # (package, place), as listed

    def places(self, c: int) -> list[str]:
        """The places of city ``c`` (from 1): its locations, then its airport."""
        return [f"pos{c}_{i}" for i in range(1, self.locations[c - 1] + 1)] + [f"apt{c}"]

    def counts(self) -> dict[str, int]:
        nc = len(self.locations)
        return {"cities": nc, "airports": nc, "locations": sum(self.locations), "trucks": nc,
                "airplanes": len(self.planes), "packages": sum(len(p) for p in self.packages),
                "goals": len(self.goals), "cross_city_goals": sum(_city(x) != _city(y) for x, y in self.goals),
                "total": 3 * nc + sum(self.locations) + len(self.planes) + sum(len(p) for p in self.packages)}


def _city(name: str) -> int:
    """The city of ``obj{c}_{i}``, ``pos{c}_{i}`` or ``apt{c}``."""
    return int(name[3:].split("_")[0])


@dataclass(frozen=True)
class LogisticsParams:
    cities: int = 20
    locations: tuple[int, int] = (2, 4)
    planes: int = 3
    packages: tuple[int, int] | int = 150
    goals: tuple[int, int] | int = (2, 5)
    cross_city: float = 0.5

    def checked(self) -> LogisticsParams:
        check_at_least("cities", self.cities, 1)
        locations = check_range("locations", self.locations, 0)
        packages = check_count("packages", self.packages, 1)
        goals = check_count("goals", self.goals, 1)
        check_probability("cross_city", self.cross_city)
        check_at_least("planes", self.planes, 1 if self.cities > 1 else 0)
        if goals[1] > packages[0]:
            raise ProblemGenerationError(f"goals MAX {goals[1]} exceeds packages MIN {packages[0]}")
        if self.cities == 1 and locations[0] == 0:
            raise ProblemGenerationError("locations MIN must be at least 1 with 1 city (a goal needs a "
                                         "second place)")
        return LogisticsParams(self.cities, locations, self.planes, packages, goals, self.cross_city)


def random_logistics(params: LogisticsParams, seed: int) -> LogisticsTask:
    """One random problem; a pure function of ``params`` and ``seed``."""
    q = params.checked()
    rng = random.Random(seed)
    nc = q.cities
    locations = tuple(rng.randint(*q.locations) for _ in range(nc))
    shape = LogisticsTask(locations, (), (), (), ())
    planes = tuple(f"apt{rng.randint(1, nc)}" for _ in range(q.planes))
    trucks = tuple(rng.choice(shape.places(c)) for c in range(1, nc + 1))
    homes: list[list[str]] = [[] for _ in range(nc)]
    for _ in range(rng.randint(*q.packages)):
        c = rng.randint(1, nc)
        homes[c - 1].append(rng.choice(shape.places(c)))
    packages = tuple(tuple(h) for h in homes)
    names = [(f"obj{c}_{i}", place) for c, h in enumerate(packages, 1) for i, place in enumerate(h, 1)]
    goals = []
    for name, home in rng.sample(names, rng.randint(*q.goals)):
        c = _city(name)
        local = [p for p in shape.places(c) if p != home]
        if nc > 1 and (not local or rng.random() < q.cross_city):  # an airport alone: leave the city
            local = shape.places(rng.choice([d for d in range(1, nc + 1) if d != c]))
        goals.append((name, rng.choice(local)))
    return LogisticsTask(locations, planes, trucks, packages, tuple(goals))


def logistics_to_pddl(p: LogisticsTask) -> str:
    """The problem text in the IPC layout (one object type a line, long lines wrapped)."""
    nc = len(p.locations)
    cities = range(1, nc + 1)
    objs = [([f"apn{j}" for j in range(1, len(p.planes) + 1)], "airplane"),
            ([f"apt{c}" for c in cities], "airport"),
            ([f"pos{c}_{i}" for c in cities for i in range(1, p.locations[c - 1] + 1)], "location"),
            ([f"cit{c}" for c in cities], "city"), ([f"tru{c}" for c in cities], "truck"),
            ([f"obj{c}_{i}" for c in cities for i in range(1, len(p.packages[c - 1]) + 1)], "package")]
    init = [f"(at apn{j} {a})" for j, a in enumerate(p.planes, 1)]
    for c in cities:
        init.append(f"(at tru{c} {p.trucks[c - 1]})")
        init += [f"(at obj{c}_{i} {place})" for i, place in enumerate(p.packages[c - 1], 1)]
    init += [f"(in-city {place} cit{c})" for c in cities for place in p.places(c)]
    n = sum(len(h) for h in p.packages)
    lines = [f"(define (problem logistics-{n}-{nc})", "(:domain logistics)", "(:objects"]
    for names, kind in objs:
        if names:
            lines += fill([*names, f"- {kind}"], " ", "  ")
    lines[-1] += ")"
    lines += [""] + fill(init, "(:init")
    lines[-1] += ")"
    lines += [""] + fill([f"(at {x} {y})" for x, y in p.goals], "(:goal (and", "            ")
    lines[-1] += "))"
    return "\n".join(lines + [")", ""])


def default_thresholds(q: LogisticsParams) -> tuple[float, float, float]:
    """(easy, medium, hard) FD seconds: at the defaults 5.5 / 11 / 22 s (plain FD took 4.2 to
    6.4 s on them, almost all translation), scaled with packages x places per city x cities (the
    ground load/unload operators), never below a tenth.  Measured on a 2-core machine shared with
    other work: on another machine the labels shift, pass your own."""
    q = q.checked()
    load = sum(q.packages) / 2 * (sum(q.locations) / 2 + 1) * q.cities
    return scaled(BASE_THRESHOLDS, max(0.1, load / BASE_LOAD))


class LogisticsFamily(ProblemFamily):
    name = "logistics"
    size_key = "packages"
    min_plan_length = 4
    FLAGS = ("cities", "locations", "planes", "packages", "goals", "cross_city")

    def __init__(self, params: LogisticsParams | None = None, **kwargs):
        self.params = (params or LogisticsParams(**kwargs)).checked()

    def parameters(self) -> dict:
        q = self.params
        return {"cities": q.cities, "locations": list(q.locations), "planes": q.planes,
                "packages": list(q.packages), "goals": list(q.goals), "cross_city": q.cross_city}

    def draw(self, seed: int) -> LogisticsTask:
        return random_logistics(self.params, seed)

    def to_pddl(self, problem: LogisticsTask) -> str:
        return logistics_to_pddl(problem)

    def describe(self, problem: LogisticsTask) -> dict:
        return {"goals": [f"{x} {y}" for x, y in problem.goals], "objects": problem.counts()}

    def default_thresholds(self) -> tuple[float, float, float]:
        return default_thresholds(self.params)

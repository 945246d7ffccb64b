"""DifficultLogistics problems in the shipped form (``benchmarks/difficultlogistics``).

The form, as read from all 300 shipped problems (``dev``: 5 cities, ``train``: 2 cities):

* objects on five lines, each ending in a comment: packages ``pkg{c}_{i}`` (city ``c``, numbered
  from 1 per city), trucks ``truck{c}_1`` (one per city), airplanes ``plane{j}``, locations
  ``l{c}_{i}``, cities ``city{c}``; no types, the domain's type predicates instead;
* the init in this order: ``OBJ`` / ``TRUCK`` / ``AIRPLANE`` / ``LOCATION`` / ``CITY`` for every
  object in object order; ``AIRPORT`` for one location per city (city order); ``key-package``
  for two packages (random order); ``ground-free`` for every location without a stack (location
  order); ``locked`` locations (random order, at most one per city) and then ``switch-for
  panel locked`` in the same order, the panel a road neighbour of the locked location; ``in-city``
  per location; ``road`` both ways along a random tree per city plus a few extra edges, all
  directed roads in one random order; ``air-link`` both ways along a connected random graph over
  the airports, in random order; ``at`` for the trucks, then the planes, then the packages stack
  by stack (cities in order, stacks of a city in random order, each bottom to top); per stack
  ``(on-ground bottom)`` then ``(on upper lower)`` upwards; ``clear`` for every top package in
  package order; ``slot-free`` for the trucks and the planes;
* a stack holds packages of its own city only, on any location of that city (locked ones and
  airports included; several stacks may share a location, unlike what ``ground-free`` allows
  later); trucks start on unlocked locations of their city, planes on airports;
* the goal ``(and (at pkg loc) ...)`` in random order, never on a locked location.

Measured proportions (dev / train): locations per city 8..12 / 3..5 and packages per city
6..10 / 2..4, both about uniform; stack heights 1..3 / 1..2; 2 planes, 2 key packages (any
packages); locked locations 0.50 / 0.24 per city (never a leaf of the road tree); extra road
edges per city 0..2, about Binomial(2, 0.5) where room allows; airport pairs beyond a spanning
tree linked with probability about 0.5; goals 3..5 / 1..2; a goal's location in another city in
34 / 35 % of goals; goal packages are the bottom of their stack in 66 / 90 % of goals (bottoms
are 55 / 73 % of all packages).  Quirk not reproduced: 39 shipped goals (21 dev, 18 train) are
already true initially (the package's stack is on its goal location); generated goals never are.
"""

from __future__ import annotations

import random
import re
from dataclasses import dataclass

from ..errors import ProblemGenerationError
from .common import (
    CandidateRejected,
    ProblemFamily,
    check_probability,
    check_range,
    scaled,
)

#: thresholds (seconds of plain FD) for 2 cities; more cities scale with (cities / 2)^2
BASE_THRESHOLDS = (1.0, 3.0, 10.0)


@dataclass(frozen=True)
class Logistics:
    locations: tuple[int, ...]  # per city: its number of locations
    packages: tuple[int, ...]  # per city: its number of packages
    planes: int
    airports: tuple[str, ...]  # one per city, in city order
    keys: tuple[str, ...]  # key packages, as listed
    locks: tuple[tuple[str, str], ...]  # (locked location, its panel), as listed
    roads: tuple[tuple[str, str], ...]  # directed, as listed
    air_links: tuple[tuple[str, str], ...]
    trucks: tuple[str, ...]  # the location of truck{c}_1
    plane_at: tuple[str, ...]  # the location of plane{j}
    stacks: tuple[tuple[str, tuple[str, ...]], ...]  # (location, packages bottom to top), as listed
    goals: tuple[tuple[str, str], ...]  # (package, location), as listed

    def package_names(self) -> list[str]:
        return [f"pkg{c}_{i}" for c, n in enumerate(self.packages, 1) for i in range(1, n + 1)]

    def location_names(self) -> list[str]:
        return [f"l{c}_{i}" for c, n in enumerate(self.locations, 1) for i in range(1, n + 1)]

    def counts(self) -> dict[str, int]:
        return {"cities": len(self.locations), "locations": sum(self.locations),
                "packages": sum(self.packages), "planes": self.planes, "stacks": len(self.stacks),
                "locked": len(self.locks), "goals": len(self.goals)}


def logistics_to_pddl(p: Logistics) -> str:
    """The problem text in the shipped layout (2/4/6-space indents, final newline)."""
    pkgs, locs = p.package_names(), p.location_names()
    nc = len(p.locations)
    trucks = [f"truck{c}_1" for c in range(1, nc + 1)]
    planes = [f"plane{j}" for j in range(1, p.planes + 1)]
    cities = [f"city{c}" for c in range(1, nc + 1)]
    used = {loc for loc, _ in p.stacks}
    tops = {s[-1] for _, s in p.stacks}
    init = [f"(OBJ {x})" for x in pkgs] + [f"(TRUCK {x})" for x in trucks]
    init += [f"(AIRPLANE {x})" for x in planes] + [f"(LOCATION {x})" for x in locs]
    init += [f"(CITY {x})" for x in cities] + [f"(AIRPORT {x})" for x in p.airports]
    init += [f"(key-package {x})" for x in p.keys]
    init += [f"(ground-free {x})" for x in locs if x not in used]
    init += [f"(locked {lk})" for lk, _ in p.locks] + [f"(switch-for {pa} {lk})" for lk, pa in p.locks]
    init += [f"(in-city {x} city{x[1:].split('_')[0]})" for x in locs]
    init += [f"(road {a} {b})" for a, b in p.roads] + [f"(air-link {a} {b})" for a, b in p.air_links]
    init += [f"(at {v} {x})" for v, x in zip(trucks + planes, p.trucks + p.plane_at)]
    init += [f"(at {x} {loc})" for loc, s in p.stacks for x in s]
    for _, s in p.stacks:
        init.append(f"(on-ground {s[0]})")
        init += [f"(on {s[i]} {s[i - 1]})" for i in range(1, len(s))]
    init += [f"(clear {x})" for x in pkgs if x in tops]
    init += [f"(slot-free {x})" for x in trucks + planes]
    lines = ["(define (problem difficultlogistics_problem)", "  (:domain difficultlogistics)",
             "  (:objects", f"  {' '.join(pkgs)} ; packages", f"  {' '.join(trucks)} ; trucks",
             f"  {' '.join(planes)} ; airplanes", f"  {' '.join(locs)} ; locations",
             f"  {' '.join(cities)} ; cities", "  )", "  (:init"]
    lines += [f"  {f}" for f in init]
    lines += ["  )", "  (:goal", "    (and"] + [f"      (at {x} {loc})" for x, loc in p.goals]
    return "\n".join(lines + ["    )", "  )", ")", ""])


def logistics_from_pddl(text: str) -> Logistics:
    """Read a problem in the shipped form back (for checks and statistics)."""
    objects = {kind: names.split() for names, kind in
                   re.findall(r"^\s*([^;\n]*?)\s*; (\w+)\s*$", text, flags=re.MULTILINE)}
    init, _, goal = text.partition("(:goal")
    facts = [tuple(m.split()) for m in re.findall(r"^\s*\(([^()]+)\)\s*$", init, flags=re.MULTILINE)]
    by: dict[str, list[tuple[str, ...]]] = {}
    for f in facts:
        by.setdefault(f[0], []).append(f[1:])
    cities = len(objects["cities"])

    def per_city(names: list[str], prefix: str) -> tuple[int, ...]:
        return tuple(sum(1 for x in names if x.startswith(f"{prefix}{c}_")) for c in range(1, cities + 1))

    packages, locations = per_city(objects["packages"], "pkg"), per_city(objects["locations"], "l")
    expected = [f"pkg{c}_{i}" for c, n in enumerate(packages, 1) for i in range(1, n + 1)]
    if objects["packages"] != expected or objects["trucks"] != [f"truck{c}_1" for c in range(1, cities + 1)]:
        raise ProblemGenerationError("packages or trucks are not named pkg{c}_{i} / truck{c}_1 in order")
    at = by.get("at", [])
    where = dict(at)
    below = {a: b for a, b in by.get("on", [])}
    stacks: list[tuple[str, list[str]]] = []
    for x, loc in at:
        if not x.startswith("pkg"):
            continue
        if x in below:
            if not stacks or stacks[-1][1][-1] != below[x]:
                raise ProblemGenerationError(f"package {x} is not listed right after the package it is on")
            stacks[-1][1].append(x)
        else:
            stacks.append((loc, [x]))
    switch = {lk: pa for pa, lk in by.get("switch-for", [])}
    return Logistics(
        locations, packages, len(objects["airplanes"]), tuple(a for (a,) in by.get("AIRPORT", [])),
        tuple(k for (k,) in by.get("key-package", [])),
        tuple((lk, switch[lk]) for (lk,) in by.get("locked", [])),
        tuple(by.get("road", [])), tuple(by.get("air-link", [])),
        tuple(where[t] for t in objects["trucks"]), tuple(where[a] for a in objects["airplanes"]),
        tuple((loc, tuple(s)) for loc, s in stacks),
        tuple(tuple(m.split()) for m in re.findall(r"\(at (\S+ \S+)\)", goal)))


def _random_tree(rng: random.Random, nodes: list[str]) -> set[frozenset]:
    """A random recursive tree over ``nodes`` in a random order."""
    order = list(nodes)
    rng.shuffle(order)
    return {frozenset((order[j], order[rng.randrange(j)])) for j in range(1, len(order))}


def _directed(edges: set[frozenset], rng: random.Random) -> tuple[tuple[str, str], ...]:
    pairs = [tuple(sorted(e, key=_name_key)) for e in edges]
    out = [d for a, b in sorted(pairs, key=lambda e: (_name_key(e[0]), _name_key(e[1])))
           for d in ((a, b), (b, a))]
    rng.shuffle(out)
    return tuple(out)


def _name_key(name: str) -> tuple[int, ...]:
    return tuple(int(x) for x in re.findall(r"\d+", name))


@dataclass(frozen=True)
class LogisticsParams:
    cities: int = 5
    locations: tuple[int, int] = (8, 12)
    packages: tuple[int, int] = (6, 10)
    max_height: int = 3
    planes: int = 2
    keys: int = 2
    lock_prob: float = 0.5
    goals: tuple[int, int] = (3, 5)
    cross_city: float = 0.34
    goal_bottom: float = 0.66
    extra_roads: int = 2
    extra_road_prob: float = 0.5
    extra_air_prob: float = 0.5

    def checked(self) -> LogisticsParams:
        if self.cities < 1:
            raise ProblemGenerationError(f"cities must be at least 1, got {self.cities}")
        locations = check_range("locations", self.locations, 2)
        packages = check_range("packages", self.packages, 1)
        goals = check_range("goals", self.goals, 1)
        for name in ("max_height", "planes"):
            if getattr(self, name) < 1:
                raise ProblemGenerationError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.extra_roads < 0:
            raise ProblemGenerationError(f"extra_roads must be at least 0, got {self.extra_roads}")
        for name in ("lock_prob", "cross_city", "goal_bottom", "extra_road_prob", "extra_air_prob"):
            check_probability(name, getattr(self, name))
        least = self.cities * packages[0]
        if not 0 <= self.keys <= least:
            raise ProblemGenerationError(f"keys must be between 0 and the fewest packages "
                                  f"({self.cities} cities x {packages[0]}), got {self.keys}")
        if goals[1] > least:
            raise ProblemGenerationError(f"goals MAX {goals[1]} exceeds the fewest packages "
                                  f"({self.cities} cities x {packages[0]} = {least})")
        return LogisticsParams(self.cities, locations, packages, self.max_height, self.planes,
                               self.keys, self.lock_prob, goals, self.cross_city, self.goal_bottom,
                               self.extra_roads, self.extra_road_prob, self.extra_air_prob)


def random_logistics(params: LogisticsParams, seed: int) -> Logistics:
    """One random problem; a pure function of ``params`` and ``seed`` (the helpers draw from one
    generator in a fixed order, so the same seed gives the same problem)."""
    q = params.checked()
    rng = random.Random(seed)
    nc = q.cities
    nloc = [rng.randint(*q.locations) for _ in range(nc)]
    npkg = [rng.randint(*q.packages) for _ in range(nc)]
    city_locs = [[f"l{c}_{i}" for i in range(1, nloc[c - 1] + 1)] for c in range(1, nc + 1)]
    airports = [rng.choice(locs) for locs in city_locs]
    road_edges, locks = _roads_and_locks(rng, q, city_locs)
    roads = _directed(road_edges, rng)
    air = _random_tree(rng, airports)
    for i, a in enumerate(airports):
        for b in airports[i + 1:]:
            if frozenset((a, b)) not in air and rng.random() < q.extra_air_prob:
                air.add(frozenset((a, b)))
    air_links = _directed(air, rng)
    locked = {lk for lk, _ in locks}
    trucks = []
    for locs in city_locs:
        open_locs = [x for x in locs if x not in locked]
        if not open_locs:
            raise CandidateRejected("no unlocked location for a truck")
        trucks.append(rng.choice(open_locs))
    planes = [rng.choice(airports) for _ in range(q.planes)]
    stacks: list[tuple[str, tuple[str, ...]]] = []
    for c in range(1, nc + 1):
        order = [f"pkg{c}_{i}" for i in range(1, npkg[c - 1] + 1)]
        rng.shuffle(order)
        while order:
            h = rng.randint(1, q.max_height)
            stacks.append((rng.choice(city_locs[c - 1]), tuple(order[:h])))
            order = order[h:]
    all_pkgs = [f"pkg{c}_{i}" for c in range(1, nc + 1) for i in range(1, npkg[c - 1] + 1)]
    keys = rng.sample(all_pkgs, q.keys)
    goals = _goals(rng, q, city_locs, stacks, locked)
    return Logistics(tuple(nloc), tuple(npkg), q.planes, tuple(airports), tuple(keys), tuple(locks),
                     roads, air_links, tuple(trucks), tuple(planes), tuple(stacks), tuple(goals))


def _roads_and_locks(rng: random.Random, q: LogisticsParams, city_locs: list[list[str]]):
    """Each city's road tree plus extra roads, and its locked location with the panel beside it."""
    road_edges: set[frozenset] = set()
    locks: list[tuple[str, str]] = []
    for locs in city_locs:
        edges = _random_tree(rng, locs)
        for _ in range(q.extra_roads):
            if rng.random() < q.extra_road_prob:
                missing = [frozenset((a, b)) for i, a in enumerate(locs) for b in locs[i + 1:]
                           if frozenset((a, b)) not in edges]
                if missing:
                    edges.add(rng.choice(missing))
        road_edges |= edges
        if rng.random() < q.lock_prob:
            neighbours = {x: sorted((y for e in edges if x in e for y in e if y != x), key=_name_key)
                          for x in locs}
            inner = [x for x in locs if len(neighbours[x]) >= 2]
            if inner:
                locked = rng.choice(inner)
                locks.append((locked, rng.choice(neighbours[locked])))
    rng.shuffle(locks)
    return road_edges, locks


def _goals(rng: random.Random, q: LogisticsParams, city_locs, stacks, locked) -> list[tuple[str, str]]:
    """Goal packages (bottoms of stacks with probability goal_bottom) and their target locations."""
    nc = q.cities
    home = {x: loc for loc, s in stacks for x in s}
    bottoms = sorted((s[0] for _, s in stacks), key=_name_key)
    uppers = sorted((x for _, s in stacks for x in s[1:]), key=_name_key)
    goals: list[tuple[str, str]] = []
    for _ in range(rng.randint(*q.goals)):
        first, second = (bottoms, uppers) if rng.random() < q.goal_bottom else (uppers, bottoms)
        pool = first or second
        x = pool.pop(rng.randrange(len(pool)))
        c = int(x[3:].split("_")[0])
        if nc > 1 and rng.random() < q.cross_city:
            c = rng.choice([d for d in range(1, nc + 1) if d != c])
        targets = [y for y in city_locs[c - 1] if y not in locked and y != home[x]]
        if not targets:
            raise CandidateRejected("no goal location")
        goals.append((x, rng.choice(targets)))
    return goals


def default_thresholds(cities: int) -> tuple[float, float, float]:
    """(easy, medium, hard) FD seconds: 2 cities 1 / 3 / 10 s, scaled with (cities/2)^2 (5
    cities: 6.25 / 19 / 62 s), never below half the 2-city values.  A first guess from a few FD
    runs on a 2-core machine; the labels depend on the machine, pass your own."""
    return scaled(BASE_THRESHOLDS, max(0.5, (cities / 2.0) ** 2))


class DifficultLogisticsFamily(ProblemFamily):
    name = "difficultlogistics"
    FLAGS = ("cities", "locations", "packages", "max_height", "planes", "keys", "lock_prob", "goals",
             "cross_city", "goal_bottom", "extra_roads", "extra_road_prob", "extra_air_prob")

    def __init__(self, params: LogisticsParams | None = None, **kwargs):
        self.params = (params or LogisticsParams(**kwargs)).checked()

    def parameters(self) -> dict:
        q = self.params
        return {"cities": q.cities, "locations": list(q.locations), "packages": list(q.packages),
                "max_height": q.max_height, "planes": q.planes, "keys": q.keys,
                "lock_prob": q.lock_prob, "goals": list(q.goals), "cross_city": q.cross_city,
                "goal_bottom": q.goal_bottom, "extra_roads": q.extra_roads,
                "extra_road_prob": q.extra_road_prob, "extra_air_prob": q.extra_air_prob}

    def draw(self, seed: int) -> Logistics:
        return random_logistics(self.params, seed)

    def to_pddl(self, problem: Logistics) -> str:
        return logistics_to_pddl(problem)

    def describe(self, problem: Logistics) -> dict:
        return {"goals": [f"{x} {loc}" for x, loc in problem.goals], "objects": problem.counts()}

    def default_thresholds(self) -> tuple[float, float, float]:
        return default_thresholds(self.params.cities)

"""Reproducible problem generators for the three benchmark domains (``tools/gen_problems``).

Each domain writes problems in exactly the form of its shipped benchmarks (``benchmarks/<domain>``);
the forms and the proportions measured in the shipped files are described in
:mod:`up_llmflax.generators.sokomindplus` and :mod:`up_llmflax.generators.difficultlogistics`,
and for MazeNamo here:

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

Parameters per domain (CLI flags; ``--family`` picks the domain, default mazenamo; ``--domain FILE``
overrides the shipped domain file):

* ``mazenamo``: ``--size W`` (grid width incl. the wall border), ``--walls 0.2 --heavy 0.1
  --light 0.15`` (per interior cell);
* ``sokomindplus``: ``--size W`` (grid width; the shipped sets use 10, 15, 18, 20),
  ``--walls 0.19`` (per cell), ``--boxes 0.06,0.2`` (box count drawn evenly between these
  fractions of the cells), ``--goal-weights 0.6,0.4`` (weights of 1, 2, ... goal boxes);
* ``difficultlogistics``: ``--cities 5`` and ``--locations 8,12 --packages 6,10`` (per city),
  ``--max-height 3`` (stack height), ``--planes 2 --keys 2``, ``--lock-prob 0.5`` (per city),
  ``--goals 3,5``, ``--cross-city 0.34`` (goal in another city), ``--goal-bottom 0.66`` (goal
  package at the bottom of its stack), ``--extra-roads 2 --extra-road-prob 0.5`` (tries per
  city to add a road beyond the spanning tree), ``--extra-air-prob 0.5``.  The defaults are
  the shipped ``dev`` set; the ``train`` set is ``--cities 2 --locations 3,5 --packages 2,4
  --max-height 2 --lock-prob 0.24 --goals 1,2 --goal-bottom 0.9``.

Candidate ``k`` of a run is drawn from ``random.Random(derive_seed(seed, k, domain))``, so the
same seed and parameters give byte-identical PDDL, and problem N of a run does not depend on
``--count``.  A candidate is kept when a cheap check finds no certain dead end (MazeNamo: the
goal is not walled off; SokomindPlus: every goal box and goal cell is in the robot's wall-free
component and no goal box is stuck against two perpendicular walls), plain Fast Downward
(lama-first) solves it within the time limit, its plan validates on the full task and is at
least ``min_plan_length`` steps long.  Its difficulty comes from FD's wall-clock time
(:func:`classify`) with per-domain, per-size thresholds (``default_thresholds`` of each domain;
``--thresholds`` overrides).  **The thresholds and so the labels depend on the machine and its
load**; the PDDL does not.  With ``difficulty`` set, candidates of other classes are skipped, so
which candidates are kept can also depend on timing.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from .generators.common import (
    DIFFICULTIES,
    CandidateRejected,
    GenerationError,
    ProblemFamily,
    classify,
    derive_seed,
)
from .generators.difficultlogistics import DifficultLogisticsFamily, LogisticsParams
from .generators.mazenamo import (
    BASE_THRESHOLDS,
    DIRECTIONS,
    HEAVY,
    LIGHT,
    WALL,
    Grid,
    MazeNamoFamily,
    default_thresholds,
    goal_reachable,
    grid_from_pddl,
    grid_to_pddl,
    interior,
    random_grid,
)
from .generators.sokomindplus import SokomindPlusFamily

__all__ = [
    "BASE_THRESHOLDS",
    "DIFFICULTIES",
    "DIRECTIONS",
    "DOMAINS",
    "FORMAT_VERSION",
    "HEAVY",
    "LIGHT",
    "WALL",
    "CandidateRejected",
    "DifficultLogisticsFamily",
    "GenerationError",
    "Grid",
    "LogisticsParams",
    "MazeNamoFamily",
    "ProblemFamily",
    "Result",
    "SokomindPlusFamily",
    "classify",
    "default_domain",
    "default_thresholds",
    "derive_seed",
    "family_from_args",
    "generate",
    "generate_family",
    "goal_reachable",
    "grid_from_pddl",
    "grid_to_pddl",
    "interior",
    "main",
    "random_grid",
]

log = logging.getLogger(__name__)

FORMAT_VERSION = 1
DOMAINS = ("mazenamo", "sokomindplus", "difficultlogistics")


def default_domain() -> Path:
    return MazeNamoFamily(10).domain_file()


@dataclass
class Result:
    kept: list[dict]
    attempts: int
    rejected: Counter
    solved_by_class: Counter
    bound_hit: bool
    message: str
    seconds: float


def _validate(domain_file: Path, problem_text: str, plan) -> str:
    """'' when the plan is valid on the full task, else the reason."""
    from .from_pddl import task_from_pddl
    from .validate import check_plan

    with tempfile.TemporaryDirectory(prefix="llmflax-gen-") as tmp:
        p = Path(tmp) / "problem.pddl"
        p.write_text(problem_text)
        check = check_plan(task_from_pddl(domain_file, p), plan)
    return "" if check.valid else check.message


def generate(out_dir: str | Path, size: int, count: int, seed: int = 0, *,
             walls: float = 0.2, heavy: float = 0.1, light: float = 0.15,
             difficulty: str | None = None, fd_time_limit: float | None = None,
             min_plan_length: int = 10, thresholds: Sequence[float] | None = None,
             max_attempts: int | None = None, domain_file: str | Path | None = None,
             planner=None, validate: Callable[[Path, str, object], str] | None = None) -> Result:
    """MazeNamo problems: :func:`generate_family` with a :class:`MazeNamoFamily`."""
    return generate_family(MazeNamoFamily(size, walls, heavy, light), out_dir, count, seed,
                           difficulty=difficulty, fd_time_limit=fd_time_limit,
                           min_plan_length=min_plan_length, thresholds=thresholds,
                           max_attempts=max_attempts, domain_file=domain_file, planner=planner,
                           validate=validate)


def generate_family(family: ProblemFamily, out_dir: str | Path, count: int, seed: int = 0, *,
                    difficulty: str | None = None, fd_time_limit: float | None = None,
                    min_plan_length: int = 10, thresholds: Sequence[float] | None = None,
                    max_attempts: int | None = None, domain_file: str | Path | None = None,
                    planner=None, validate: Callable[[Path, str, object], str] | None = None) -> Result:
    """Draw candidates 0, 1, ... of ``family`` until ``count`` are kept or ``max_attempts`` are
    drawn; write ``out_dir/problem_N.pddl`` and ``out_dir/index.json``.

    ``planner`` (default ``FastDownward()``) needs ``plan(domain_text, problem_text, limit)``
    returning an outcome with ``status``, ``plan``, ``seconds``; ``validate`` defaults to
    :func:`up_llmflax.validate.check_plan` on the parsed problem (both are injectable for tests).
    """
    if count < 1:
        raise GenerationError(f"count must be at least 1, got {count}")
    if difficulty is not None and difficulty not in DIFFICULTIES:
        raise GenerationError(f"difficulty must be one of {', '.join(DIFFICULTIES)}, got {difficulty!r}")
    if min_plan_length < 0:
        raise GenerationError(f"min_plan_length must be at least 0, got {min_plan_length}")
    thresholds = tuple(float(t) for t in (thresholds or family.default_thresholds()))
    if len(thresholds) != 3:
        raise GenerationError(f"thresholds must be three seconds EASY,MEDIUM,HARD, got {thresholds}")
    classify(0.0, thresholds)  # checks the order
    if fd_time_limit is None:
        fd_time_limit = max(30.0, 3 * thresholds[2])
    if fd_time_limit <= 0:
        raise GenerationError(f"fd_time_limit must be positive, got {fd_time_limit:g}")
    if difficulty == "expert" and fd_time_limit <= thresholds[2]:
        raise GenerationError(f"--difficulty expert needs --fd-time-limit above the hard threshold "
                              f"({thresholds[2]:g} s), got {fd_time_limit:g}")
    if max_attempts is None:
        max_attempts = 20 * count + 20 if difficulty else 5 * count + 20
    domain_file = Path(domain_file) if domain_file else family.domain_file()
    domain_text = domain_file.read_text()
    if planner is None:
        from .fast_downward import FastDownward

        planner = FastDownward()
    validate = validate or _validate
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stale = sorted(out.glob("problem_*.pddl"))
    if stale:
        log.warning("%s already holds %d problem files; problem_N.pddl files are overwritten", out, len(stale))

    params = {**family.parameters(), "difficulty": difficulty, "fd_time_limit": fd_time_limit,
              "min_plan_length": min_plan_length, "thresholds": list(thresholds),
              "max_attempts": max_attempts, "planner": "fast-downward lama-first"}
    # MazeNamo's index has no "domain" key (its format predates the other domains)
    head = {} if family.name == "mazenamo" else {"domain": family.name}
    kept: list[dict] = []
    rejected: Counter = Counter()
    solved_by_class: Counter = Counter()
    start = time.monotonic()
    attempts = 0

    def write_index(final: bool) -> None:
        index = {"generator": "up_llmflax.generate_problems", **head, "format": FORMAT_VERSION,
                 "seed": seed, "parameters": params, "complete": final and len(kept) == count,
                 "attempts": attempts, "rejected": dict(sorted(rejected.items())),
                 "solved_by_difficulty": {d: solved_by_class[d] for d in DIFFICULTIES},
                 "note": "difficulty and fd_seconds depend on the machine; the PDDL is a pure "
                         "function of seed, candidate and parameters",
                 "problems": kept}
        (out / "index.json").write_text(json.dumps(index, indent=2) + "\n")

    while len(kept) < count and attempts < max_attempts:
        k = attempts
        attempts += 1
        cand_seed = derive_seed(seed, k, family.name)
        try:
            instance = family.draw(cand_seed)
            why = family.prefilter(instance)
        except CandidateRejected as exc:
            why = str(exc)
        if why:
            rejected[why] += 1
            log.debug("candidate %d: %s", k, why)
            continue
        text = family.to_pddl(instance)
        outcome = planner.plan(domain_text, text, fd_time_limit)
        if outcome.status != "found":
            rejected[f"fd {outcome.status}"] += 1
            log.info("candidate %d: FD %s after %.1fs", k, outcome.status, outcome.seconds)
            continue
        plan = tuple(tuple(s) for s in outcome.plan)
        label = classify(outcome.seconds, thresholds)
        if len(plan) < min_plan_length:
            rejected["plan too short"] += 1
            log.info("candidate %d: plan of %d steps < %d", k, len(plan), min_plan_length)
            continue
        solved_by_class[label] += 1
        if difficulty and label != difficulty:
            rejected[f"difficulty {label}"] += 1
            log.info("candidate %d: %s (%.2fs), want %s", k, label, outcome.seconds, difficulty)
            continue
        why = validate(domain_file, text, plan)
        if why:
            rejected["invalid plan"] += 1
            log.error("candidate %d: FD's plan does not validate: %s", k, why)
            continue
        n = len(kept)
        name = f"problem_{n}.pddl"
        (out / name).write_text(text)
        kept.append({"file": name, "candidate": k, "seed": cand_seed, "difficulty": label,
                     "fd_seconds": round(outcome.seconds, 3), "plan_length": len(plan),
                     **family.describe(instance),
                     "sha256": hashlib.sha256(text.encode()).hexdigest()})
        log.info("problem_%d <- candidate %d: %s, FD %.2fs, plan %d steps (%d/%d)",
                 n, k, label, outcome.seconds, len(plan), n + 1, count)
        write_index(False)

    bound_hit = len(kept) < count
    want = f"{difficulty} " if difficulty else ""
    if bound_hit:
        drawn = ", ".join(f"{d} {solved_by_class[d]}" for d in DIFFICULTIES)
        reasons = ", ".join(f"{r} {c}" for r, c in sorted(rejected.items())) or "none"
        message = (f"gave up after {attempts} attempts (--max-attempts {max_attempts}): kept "
                   f"{len(kept)} of {count} {want}problems; solved candidates by difficulty: "
                   f"{drawn}; rejected: {reasons}. Raise --max-attempts, or change --difficulty "
                   f"or the thresholds (they depend on this machine's speed)")
        log.warning(message)
    else:
        message = f"kept {count} {want}problems from {attempts} candidates"
    write_index(True)
    return Result(kept, attempts, rejected, solved_by_class, bound_hit, message,
                  time.monotonic() - start)


def _floats(count: int | None, what: str):
    def parse(text: str) -> tuple[float, ...]:
        try:
            vals = tuple(float(x) for x in text.split(","))
        except ValueError:
            vals = ()
        if not vals or (count is not None and len(vals) != count):
            raise argparse.ArgumentTypeError(f"give {what}")
        return vals
    return parse


def _ints2(text: str) -> tuple[int, int]:
    try:
        a, b = (int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError("give two comma-separated integers MIN,MAX") from None
    return a, b


_floats3 = _floats(3, "three comma-separated seconds: EASY,MEDIUM,HARD")

#: per-domain flags: dest -> the domains it applies to
_DOMAIN_FLAGS = {
    "size": ("mazenamo", "sokomindplus"), "walls": ("mazenamo", "sokomindplus"),
    "heavy": ("mazenamo",), "light": ("mazenamo",),
    "boxes": ("sokomindplus",), "goal_weights": ("sokomindplus",),
    **{k: ("difficultlogistics",) for k in (
        "cities", "locations", "packages", "max_height", "planes", "keys", "lock_prob", "goals",
        "cross_city", "goal_bottom", "extra_roads", "extra_road_prob", "extra_air_prob")},
}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="gen_problems",
        description="Generate MazeNamo, SokomindPlus or DifficultLogistics problems that plain "
                    "Fast Downward solves, in the shipped benchmarks' PDDL form, with an "
                    "index.json. Same seed and parameters give the same PDDL; difficulty labels "
                    "come from FD's time on this machine.")
    ap.add_argument("--family", default="mazenamo", metavar="|".join(DOMAINS),
                    help="which benchmark domain's problems to generate (default mazenamo)")
    ap.add_argument("--count", type=int, default=5, help="problems to keep (default 5)")
    ap.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    ap.add_argument("-o", "--out", required=True, help="output folder")
    ap.add_argument("--difficulty", choices=DIFFICULTIES, help="keep only problems of this class")
    ap.add_argument("--fd-time-limit", type=float, help="seconds per FD call (default max(30, 3 x hard threshold))")
    ap.add_argument("--min-plan-length", type=int, default=10, help="shortest accepted FD plan (10)")
    ap.add_argument("--thresholds", type=_floats3, metavar="E,M,H",
                    help="FD seconds bounding easy/medium/hard (default: per domain and size, "
                         "e.g. MazeNamo 10x10 1.5,4,10; they depend on the machine)")
    ap.add_argument("--max-attempts", type=int,
                    help="candidates to draw at most (default 20*count+20 with --difficulty, else 5*count+20)")
    ap.add_argument("--domain", dest="domain_file",
                    help="domain file (default: the shipped domains/<family>/domain.pddl)")
    ap.add_argument("-v", "--verbose", action="store_true", help="log every candidate")
    ap.add_argument("-q", "--quiet", action="store_true", help="warnings only")
    g = ap.add_argument_group("mazenamo and sokomindplus")
    g.add_argument("--size", type=int, help="grid width (MazeNamo: incl. the wall border; 10 = 10x10)")
    g.add_argument("--walls", type=float, help="wall probability per (interior) cell (mazenamo 0.2, sokomindplus 0.19)")
    g = ap.add_argument_group("mazenamo")
    g.add_argument("--heavy", type=float, help="heavy-box probability (0.1)")
    g.add_argument("--light", type=float, help="light-box probability (0.15)")
    g = ap.add_argument_group("sokomindplus")
    g.add_argument("--boxes", type=_floats(2, "two comma-separated cell fractions MIN,MAX"),
                   metavar="MIN,MAX", help="box count between these fractions of the cells (0.06,0.2)")
    g.add_argument("--goal-weights", type=_floats(None, "comma-separated weights"), metavar="W1,W2,..",
                   help="weights of 1, 2, ... goal boxes (0.6,0.4)")
    g = ap.add_argument_group("difficultlogistics (defaults: the shipped dev set)")
    g.add_argument("--cities", type=int, help="cities (5)")
    g.add_argument("--locations", type=_ints2, metavar="MIN,MAX", help="locations per city (8,12)")
    g.add_argument("--packages", type=_ints2, metavar="MIN,MAX", help="packages per city (6,10)")
    g.add_argument("--max-height", type=int, help="highest initial stack (3)")
    g.add_argument("--planes", type=int, help="airplanes (2)")
    g.add_argument("--keys", type=int, help="key packages (2)")
    g.add_argument("--lock-prob", type=float, help="probability that a city has a locked location (0.5)")
    g.add_argument("--goals", type=_ints2, metavar="MIN,MAX", help="goal packages (3,5)")
    g.add_argument("--cross-city", type=float, help="probability that a goal is in another city (0.34)")
    g.add_argument("--goal-bottom", type=float, help="probability that a goal package is a stack's bottom (0.66)")
    g.add_argument("--extra-roads", type=int, help="tries per city to add a road beyond the tree (2)")
    g.add_argument("--extra-road-prob", type=float, help="success probability of each try (0.5)")
    g.add_argument("--extra-air-prob", type=float, help="probability of each air link beyond a spanning tree (0.5)")
    return ap


def family_from_args(args: argparse.Namespace) -> ProblemFamily:
    """The problem family the CLI arguments describe; GenerationError for a bad combination."""
    domain = args.family
    if domain not in DOMAINS:
        hint = " (a domain file goes to --domain)" if domain.endswith(".pddl") else ""
        raise GenerationError(f"--family must be one of {', '.join(DOMAINS)}, got {domain!r}{hint}")
    given = {k: getattr(args, k) for k in _DOMAIN_FLAGS if getattr(args, k) is not None}
    for k in given:
        if domain not in _DOMAIN_FLAGS[k]:
            raise GenerationError(f"--{k.replace('_', '-')} does not apply to --family {domain} "
                                  f"(only to {', '.join(_DOMAIN_FLAGS[k])})")
    if domain == "difficultlogistics":
        return DifficultLogisticsFamily(**given)
    if "size" not in given:
        raise GenerationError(f"--family {domain} needs --size")
    if domain == "mazenamo":
        return MazeNamoFamily(**given)
    return SokomindPlusFamily(**given)


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: 0 all problems written, 1 bad input, 2 the attempt bound was hit first."""
    args = build_parser().parse_args(argv)
    level = logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        family = family_from_args(args)
        res = generate_family(family, args.out, args.count, args.seed, difficulty=args.difficulty,
                              fd_time_limit=args.fd_time_limit, min_plan_length=args.min_plan_length,
                              thresholds=args.thresholds, max_attempts=args.max_attempts,
                              domain_file=args.domain_file)
    except (GenerationError, OSError) as exc:
        log.error("%s", exc)
        return 1
    by = Counter(p["difficulty"] for p in res.kept)
    summary = ", ".join(f"{d} {by[d]}" for d in DIFFICULTIES if by[d])
    sys.stdout.write(f"wrote {len(res.kept)} problems to {args.out} ({summary or 'none'}) from "
                     f"{res.attempts} candidates in {res.seconds:.0f}s\n")
    return 2 if res.bound_hit else 0

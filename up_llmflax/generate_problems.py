"""Reproducible MazeNamo problem generator (``tools/gen_problems``).

Writes problems in exactly the form of the shipped benchmarks (``benchmarks/mazenamo``):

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
box with ``light`` (0.15), else empty.  Candidate ``k`` of a run is drawn from
``random.Random(derive_seed(seed, k))``, so the same seed and parameters give byte-identical
PDDL, and problem N of a run does not depend on ``--count``.

A candidate is kept when the goal is not walled off (a cheap check: walls never move), plain
Fast Downward (lama-first) solves it within the time limit, its plan validates on the full task
and is at least ``min_plan_length`` steps long.  Its difficulty comes from FD's wall-clock time
(:func:`classify`) with per-size thresholds (:func:`default_thresholds`).  **The label depends
on the machine and its load**; the PDDL does not.  With ``difficulty`` set, candidates of other
classes are skipped, so which candidates are kept can also depend on timing.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import random
import sys
import tempfile
import time
from collections import Counter, deque
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from .errors import LLMFlaxError

log = logging.getLogger(__name__)

WALL, HEAVY, LIGHT = "wall", "heavy", "light"
DIRECTIONS = ("Up", "Down", "Left", "Right")
DIFFICULTIES = ("easy", "medium", "hard", "expert")
#: thresholds (seconds of plain FD) for 10x10: easy < 1.5, medium < 4, hard < 10, else expert
BASE_THRESHOLDS = (1.5, 4.0, 10.0)
FORMAT_VERSION = 1


class GenerationError(LLMFlaxError):
    """Bad parameters or a grid that cannot hold a robot and a goal."""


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


def derive_seed(run_seed: int, index: int) -> int:
    """The seed of candidate ``index`` of a run: stable across Python versions and platforms."""
    digest = hashlib.sha256(f"mazenamo:{int(run_seed)}:{int(index)}".encode()).digest()
    return int.from_bytes(digest[:8], "big")


def _check_params(size: int, walls: float, heavy: float, light: float) -> None:
    if size < 4:
        raise GenerationError(f"size must be at least 4 (the border is wall), got {size}")
    for name, v in (("walls", walls), ("heavy", heavy), ("light", light)):
        if not 0.0 <= v <= 1.0:
            raise GenerationError(f"{name} must be in [0, 1], got {v}")
    if walls + heavy + light > 1.0 + 1e-9:
        raise GenerationError(f"walls + heavy + light must be at most 1, got {walls + heavy + light:g}")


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
    import re

    n = len(re.findall(r"\bp\d+ - pos\b", text))
    size = int(round(n ** 0.5))
    if size * size != n:
        raise GenerationError(f"{n} cells is not a square grid")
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
    w, seen, todo = grid.size, {grid.robot}, deque([grid.robot])
    while todo:
        i = todo.popleft()
        if i == grid.goal:
            return True
        row, col = divmod(i, w)
        for j, ok in ((i - w, row > 0), (i + w, row < w - 1), (i - 1, col > 0), (i + 1, col < w - 1)):
            if ok and j not in seen and grid.cells[j] != WALL:
                seen.add(j)
                todo.append(j)
    return False


def default_thresholds(size: int) -> tuple[float, float, float]:
    """(easy, medium, hard) upper bounds in FD seconds for a ``size`` grid.

    10x10: 1.5 / 4 / 10 s; other sizes scale with the cube of the interior width (12x12:
    about 2.9 / 7.8 / 19.5 s, 15x15: 6.4 / 17 / 43 s), never below half the 10x10 values.
    Measured on a 2-core machine: on another machine the labels shift, pass your own."""
    scale = max(0.5, ((size - 2) / 8.0) ** 3)
    return tuple(round(t * scale, 2) for t in BASE_THRESHOLDS)  # type: ignore[return-value]


def classify(seconds: float, thresholds: Sequence[float]) -> str:
    """easy / medium / hard / expert for a plain-FD time; pure."""
    easy, medium, hard = thresholds
    if not easy <= medium <= hard:
        raise GenerationError(f"thresholds must be increasing, got {tuple(thresholds)}")
    if seconds < easy:
        return "easy"
    if seconds < medium:
        return "medium"
    if seconds < hard:
        return "hard"
    return "expert"


def default_domain() -> Path:
    import domains

    return Path(domains.__file__).parent / "mazenamo" / "domain.pddl"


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
    """Draw candidates 0, 1, ... until ``count`` are kept or ``max_attempts`` are drawn; write
    ``out_dir/problem_N.pddl`` and ``out_dir/index.json``.

    ``planner`` (default ``FastDownward()``) needs ``plan(domain_text, problem_text, limit)``
    returning an outcome with ``status``, ``plan``, ``seconds``; ``validate`` defaults to
    :func:`up_llmflax.validate.check_plan` on the parsed problem (both are injectable for tests).
    """
    _check_params(size, walls, heavy, light)
    if count < 1:
        raise GenerationError(f"count must be at least 1, got {count}")
    if difficulty is not None and difficulty not in DIFFICULTIES:
        raise GenerationError(f"difficulty must be one of {', '.join(DIFFICULTIES)}, got {difficulty!r}")
    thresholds = tuple(float(t) for t in (thresholds or default_thresholds(size)))
    classify(0.0, thresholds)  # checks the order
    if fd_time_limit is None:
        fd_time_limit = max(30.0, 3 * thresholds[2])
    if difficulty == "expert" and fd_time_limit <= thresholds[2]:
        raise GenerationError(f"--difficulty expert needs --fd-time-limit above the hard threshold "
                              f"({thresholds[2]:g} s), got {fd_time_limit:g}")
    if max_attempts is None:
        max_attempts = 20 * count + 20 if difficulty else 5 * count + 20
    domain_file = Path(domain_file) if domain_file else default_domain()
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

    params = {"size": size, "walls": walls, "heavy": heavy, "light": light,
              "difficulty": difficulty, "fd_time_limit": fd_time_limit,
              "min_plan_length": min_plan_length, "thresholds": list(thresholds),
              "max_attempts": max_attempts, "planner": "fast-downward lama-first"}
    kept: list[dict] = []
    rejected: Counter = Counter()
    solved_by_class: Counter = Counter()
    start = time.monotonic()
    attempts = 0

    def write_index(final: bool) -> None:
        index = {"generator": "up_llmflax.generate_problems", "format": FORMAT_VERSION,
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
        cand_seed = derive_seed(seed, k)
        grid = random_grid(size, cand_seed, walls, heavy, light)
        if not goal_reachable(grid):
            rejected["goal walled off"] += 1
            log.debug("candidate %d: goal walled off", k)
            continue
        text = grid_to_pddl(grid)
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
                     "robot": f"p{grid.robot}", "goal": f"p{grid.goal}",
                     "objects": grid.counts(),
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


def _floats3(text: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(x) for x in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3:
        raise argparse.ArgumentTypeError("give three comma-separated seconds: EASY,MEDIUM,HARD")
    return vals  # type: ignore[return-value]


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="gen_problems",
        description="Generate MazeNamo problems that plain Fast Downward solves, in the shipped "
                    "benchmarks' PDDL form, with an index.json. Same seed and parameters give "
                    "the same PDDL; difficulty labels come from FD's time on this machine.")
    ap.add_argument("--size", type=int, required=True, help="grid width incl. the wall border (10 = 10x10)")
    ap.add_argument("--count", type=int, default=5, help="problems to keep (default 5)")
    ap.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    ap.add_argument("-o", "--out", required=True, help="output folder")
    ap.add_argument("--difficulty", choices=DIFFICULTIES, help="keep only problems of this class")
    ap.add_argument("--fd-time-limit", type=float, help="seconds per FD call (default max(30, 3 x hard threshold))")
    ap.add_argument("--walls", type=float, default=0.2, help="wall probability per interior cell (0.2)")
    ap.add_argument("--heavy", type=float, default=0.1, help="heavy-box probability (0.1)")
    ap.add_argument("--light", type=float, default=0.15, help="light-box probability (0.15)")
    ap.add_argument("--min-plan-length", type=int, default=10, help="shortest accepted FD plan (10)")
    ap.add_argument("--thresholds", type=_floats3, metavar="E,M,H",
                    help="FD seconds bounding easy/medium/hard (default: per size, 10x10 1.5,4,10)")
    ap.add_argument("--max-attempts", type=int,
                    help="candidates to draw at most (default 20*count+20 with --difficulty, else 5*count+20)")
    ap.add_argument("--domain", help="domain file (default: the shipped domains/mazenamo/domain.pddl)")
    ap.add_argument("-v", "--verbose", action="store_true", help="log every candidate")
    ap.add_argument("-q", "--quiet", action="store_true", help="warnings only")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: 0 all problems written, 1 bad input, 2 the attempt bound was hit first."""
    args = build_parser().parse_args(argv)
    level = logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        res = generate(args.out, args.size, args.count, args.seed, walls=args.walls,
                       heavy=args.heavy, light=args.light, difficulty=args.difficulty,
                       fd_time_limit=args.fd_time_limit, min_plan_length=args.min_plan_length,
                       thresholds=args.thresholds, max_attempts=args.max_attempts,
                       domain_file=args.domain)
    except (GenerationError, OSError) as exc:
        log.error("%s", exc)
        return 1
    by = Counter(p["difficulty"] for p in res.kept)
    summary = ", ".join(f"{d} {by[d]}" for d in DIFFICULTIES if by[d])
    sys.stdout.write(f"wrote {len(res.kept)} problems to {args.out} ({summary or 'none'}) from "
                     f"{res.attempts} candidates in {res.seconds:.0f}s\n")
    return 2 if res.bound_hit else 0

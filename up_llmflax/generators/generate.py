"""The shared generation loop of the problem families (``llmflax gen-problems``).

Each domain writes problems in exactly the form of its shipped benchmarks (``benchmarks/<domain>``);
the forms and the proportions measured in the shipped files are described in
:mod:`.sokomindplus` and :mod:`.difficultlogistics`,
and for MazeNamo in
:mod:`.mazenamo`.  The object-rich variants of classic IPC domains (hundreds of objects, a goal
naming a few) follow the layout of the IPC tasks; see :mod:`.blocks`, :mod:`.logistics` and
:mod:`.miconic`.

Parameters per domain (CLI flags; ``--family`` picks the domain, default mazenamo; ``--domain FILE``
overrides the shipped domain file):

* ``mazenamo``: ``--size W`` (grid width incl. the wall border), ``--walls 0.2 --heavy 0.1
  --light 0.15`` (per interior cell);
* ``sokomindplus``: ``--size W`` (grid width; the shipped sets use 10, 15, 18, 20),
  ``--walls 0.19`` (per cell), ``--boxes 0.06,0.2`` (box count drawn evenly between these
  fractions of the cells), ``--goal-weights 0.6,0.4`` (weights of 1, 2, ... goal boxes),
  ``--pulls 0`` (N > 0: each problem built backwards from its goal by N pulls, with its plan);
* ``difficultlogistics``: ``--cities 5`` and ``--locations 8,12 --packages 6,10`` (per city),
  ``--max-height 3`` (stack height), ``--planes 2 --keys 2``, ``--lock-prob 0.5`` (per city),
  ``--goals 3,5``, ``--cross-city 0.34`` (goal in another city), ``--goal-bottom 0.66`` (goal
  package at the bottom of its stack), ``--extra-roads 2 --extra-road-prob 0.5`` (tries per
  city to add a road beyond the spanning tree), ``--extra-air-prob 0.5``.  The defaults are
  the shipped ``dev`` set; the ``train`` set is ``--cities 2 --locations 3,5 --packages 2,4
  --max-height 2 --lock-prob 0.24 --goals 1,2 --goal-bottom 0.9``;
* ``blocks`` (IPC 4-operator blocks world): ``--blocks 150`` (a count or MIN,MAX),
  ``--max-height 10`` (towers of 1..10 blocks), ``--goals 2,5`` (atoms), ``--ontable 0.2`` (an
  atom is ``(ontable x)``), ``--buried 0.75`` (a goal block is drawn among those under another);
* ``logistics`` (typed IPC logistics): ``--cities 20``, ``--locations 2,4`` (per city, besides
  its airport), ``--planes 3``, ``--packages 150`` (in all), ``--goals 2,5``, ``--cross-city 0.5``;
* ``miconic`` (IPC STRIPS miconic): ``--floors 150``, ``--passengers 600``, ``--goals 2,5``.

The minimum plan length is the family's (``--min-plan-length`` overrides): 10, but 4 for the
three IPC variants, whose few-atom goals can be reached in a handful of steps.

Candidate ``k`` of a run is drawn from ``random.Random(derive_seed(seed, k, domain))``, so the
same seed and parameters give byte-identical PDDL, and problem N of a run does not depend on
``--count``.  A candidate is kept when a cheap check finds no certain dead end (MazeNamo: the
goal is not walled off; SokomindPlus: every goal box and goal cell is in the robot's wall-free
component and no goal box is stuck against two perpendicular walls; the IPC variants need none,
their goals are reachable by construction), plain Fast Downward
(lama-first) solves it within the time limit, its plan validates on the full task and is at
least ``min_plan_length`` steps long.  ``difficulty="beyond"`` keeps the opposite: candidates
plain FD does *not* finish within the time limit (it neither solved them nor proved them
unsolvable), with no FD plan, so no length check and no guarantee they are solvable: problems
for tuning a pruning planner on what plain FD cannot do.  A family that builds its problems with a
plan (SokomindPlus ``--pulls``: :meth:`ProblemFamily.known_plan`) gives the guarantee: the plan
is validated on the full task, written as ``problem_N.plan`` and its length recorded in the index
(``known_plan_length``); a candidate whose known plan does not validate is rejected.  Its difficulty comes from FD's wall-clock time
(:func:`classify`) with per-domain, per-size thresholds (``default_thresholds`` of each domain;
``--thresholds`` overrides).  **The thresholds and so the labels depend on the machine and its
load**; the PDDL does not.  With ``difficulty`` set, candidates of other classes are skipped, so
which candidates are kept can also depend on timing.

``loop_hard=T`` adds a filter by the difficulty for *our* planner rather than for plain FD: a
candidate is kept only when the default :class:`~up_llmflax.planner.LLMFlaxPlanner`, with a
timeout of T seconds, does not solve it in its first stages (plain FD on a task predicted cheap,
Step 1's threshold decay: :data:`EASY_STAGES`).  It runs before FD, so the many candidates Step 1
solves in a second are rejected without FD's call.  Generated MazeNamo problems of the dev suites'
make-up are nearly all solved by Step 1 (85 of 93 15x15 ones), where six of the ten dev 15x15
hard ones are not: the filter selects by what separates configurations of the loop.  Like FD's
time, the loop's stage can depend on the machine's speed and load.
"""

from __future__ import annotations

import hashlib
import json
import logging
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ProblemGenerationError
from ..planners.fast_downward import FastDownward
from ..results import Status
from ..task.from_pddl import task_from_pddl
from ..task.validate import check_plan
from .common import BEYOND, DIFFICULTIES, CandidateRejected, ProblemFamily, classify, derive_seed

log = logging.getLogger(__name__)

FORMAT_VERSION = 1

#: the stages of a plan that makes a candidate "easy for the loop" (``loop_hard``)
EASY_STAGES = ("pure", "step1")


@dataclass
class Result:
    kept: list[dict]
    attempts: int
    rejected: Counter
    solved_by_class: Counter
    bound_hit: bool
    message: str
    seconds: float


def _parse(domain_file: Path, problem_text: str):
    """The task of a problem given as text."""
    with tempfile.TemporaryDirectory(prefix="llmflax-gen-") as tmp:
        p = Path(tmp) / "problem.pddl"
        p.write_text(problem_text)
        return task_from_pddl(domain_file, p)


class _LoopCheck:
    """The default planner on a candidate (``loop_hard``): the stage of its plan (None: no plan)
    and its seconds.  The planner is made once, on first use."""

    def __init__(self):
        self.planner = None

    def __call__(self, domain_file: Path, problem_text: str, timeout: float) -> tuple[str | None, float]:
        if self.planner is None:
            from ..planner import LLMFlaxPlanner  # floor 3, loaded only by a run that filters by it

            self.planner = LLMFlaxPlanner()
        task = _parse(domain_file, problem_text)
        t0 = time.monotonic()
        result = self.planner.solve_task(task, timeout=timeout)
        return (result.stage if result.plan is not None else None), time.monotonic() - t0


def _validate(domain_file: Path, problem_text: str, plan) -> str:
    """'' when the plan is valid on the full task, else the reason."""
    check = check_plan(_parse(domain_file, problem_text), plan)
    return "" if check.valid else check.message


@dataclass
class _Settings:
    """The checked settings of one run."""

    count: int
    seed: int
    difficulty: str | None
    fd_time_limit: float
    min_plan_length: int
    thresholds: tuple[float, float, float]
    max_attempts: int
    max_seconds: float | None = None
    loop_hard: float | None = None

    @classmethod
    def check(cls, family: ProblemFamily, count: int, seed: int, difficulty, fd_time_limit, min_plan_length,
              thresholds, max_attempts, max_seconds=None, loop_hard=None) -> _Settings:
        if count < 1:
            raise ProblemGenerationError(f"count must be at least 1, got {count}")
        if difficulty is not None and difficulty not in (*DIFFICULTIES, BEYOND):
            raise ProblemGenerationError(f"difficulty must be one of {', '.join((*DIFFICULTIES, BEYOND))}, "
                                         f"got {difficulty!r}")
        if min_plan_length is None:
            min_plan_length = family.min_plan_length
        if min_plan_length < 0:
            raise ProblemGenerationError(f"min_plan_length must be at least 0, got {min_plan_length}")
        thresholds = tuple(float(t) for t in (thresholds or family.default_thresholds()))
        if len(thresholds) != 3:
            raise ProblemGenerationError(f"thresholds must be three seconds EASY,MEDIUM,HARD, got {thresholds}")
        classify(0.0, thresholds)  # checks the order
        if fd_time_limit is None:
            fd_time_limit = max(30.0, 3 * thresholds[2])
        if fd_time_limit <= 0:
            raise ProblemGenerationError(f"fd_time_limit must be positive, got {fd_time_limit:g}")
        if difficulty == "expert" and fd_time_limit <= thresholds[2]:
            raise ProblemGenerationError(f"--difficulty expert needs --fd-time-limit above the hard threshold "
                                         f"({thresholds[2]:g} s), got {fd_time_limit:g}")
        if max_attempts is None:
            max_attempts = 20 * count + 20 if difficulty or loop_hard else 5 * count + 20
        if max_seconds is not None and not (isinstance(max_seconds, (int, float)) and max_seconds > 0):
            raise ProblemGenerationError(f"max_seconds must be a positive number of seconds, got {max_seconds!r}")
        if loop_hard is not None and not (isinstance(loop_hard, (int, float)) and not isinstance(loop_hard, bool)
                                          and loop_hard > 0):
            raise ProblemGenerationError(f"loop_hard must be a positive timeout in seconds, got {loop_hard!r}")
        return cls(count, seed, difficulty, float(fd_time_limit), min_plan_length, thresholds, max_attempts,
                   None if max_seconds is None else float(max_seconds),
                   None if loop_hard is None else float(loop_hard))


@dataclass
class _Run:
    """One run's bookkeeping: the problems kept, the rejections, index.json."""

    family: ProblemFamily
    settings: _Settings
    out: Path
    kept: list[dict] = field(default_factory=list)
    rejected: Counter = field(default_factory=Counter)
    solved_by_class: Counter = field(default_factory=Counter)
    attempts: int = 0
    #: True when the run stopped at ``max_seconds`` rather than at ``max_attempts``
    out_of_time: bool = False

    def write_index(self, final: bool) -> None:
        s = self.settings
        params = {**self.family.parameters(), "difficulty": s.difficulty, "fd_time_limit": s.fd_time_limit,
                  "min_plan_length": s.min_plan_length, "thresholds": list(s.thresholds),
                  "max_attempts": s.max_attempts, "max_seconds": s.max_seconds, "loop_hard": s.loop_hard,
                  "planner": "fast-downward lama-first"}
        # MazeNamo's index has no "domain" key (its format predates the other domains)
        head = {} if self.family.name == "mazenamo" else {"domain": self.family.name}
        index = {"generator": "up_llmflax.generators", **head, "format": FORMAT_VERSION,
                 "seed": s.seed, "parameters": params, "complete": final and len(self.kept) == s.count,
                 "attempts": self.attempts, "rejected": dict(sorted(self.rejected.items())),
                 "solved_by_difficulty": {d: self.solved_by_class[d] for d in DIFFICULTIES},
                 "note": "difficulty and fd_seconds depend on the machine; the PDDL is a pure "
                         "function of seed, candidate and parameters",
                 "problems": self.kept}
        (self.out / "index.json").write_text(json.dumps(index, indent=2) + "\n")

    def reject(self, k: int, why: str, level: int = logging.INFO, detail: str = "") -> None:
        self.rejected[why] += 1
        log.log(level, "candidate %d: %s", k, detail or why)

    def candidate(self, k: int, planner, domain_text: str, domain_file: Path, validate, loop_check) -> None:
        """Draw, filter, plan, label and validate candidate ``k``; keep it or count why not."""
        family, s = self.family, self.settings
        cand_seed = derive_seed(s.seed, k, family.name)
        try:
            instance = family.draw(cand_seed)
            why = family.prefilter(instance)
        except CandidateRejected as exc:
            why = str(exc)
        if why:
            return self.reject(k, why, logging.DEBUG)
        text = family.to_pddl(instance)
        loop = {}
        if s.loop_hard is not None:
            stage, seconds = loop_check(domain_file, text, s.loop_hard)
            if stage in EASY_STAGES:
                return self.reject(k, f"loop solves in {stage}",
                                   detail=f"the default planner solves it in {stage} in {seconds:.2f}s, want harder")
            loop = {"loop_stage": stage, "loop_seconds": round(seconds, 3)}
        outcome = planner.plan(domain_text, text, s.fd_time_limit)
        known = family.known_plan(instance)

        def known_fails() -> bool:
            """Whether the family's plan (validated only for a candidate about to be kept, or one
            FD proves unsolvable) refuses the candidate; counted and logged when it does."""
            if known is None:
                return False
            why = validate(domain_file, text, known)
            if why:
                self.reject(k, "invalid known plan", logging.ERROR, f"the plan built with it does not validate: {why}")
            elif outcome.status == Status.UNSOLVABLE_PROVEN:
                self.reject(k, "fd unsolvable despite a known plan", logging.ERROR,
                            f"FD proved unsolvable a problem whose plan validates ({len(known)} steps)")
            return bool(why) or outcome.status == Status.UNSOLVABLE_PROVEN

        if outcome.status == Status.UNSOLVABLE_PROVEN and known_fails():
            return None
        if s.difficulty == BEYOND:
            if outcome.status != Status.TIMEOUT:
                label = classify(outcome.seconds, s.thresholds) if outcome.status == Status.SOLVED else None
                if label:
                    self.solved_by_class[label] += 1
                return self.reject(k, f"difficulty {label}" if label else f"fd {outcome.status}",
                                   detail=f"FD {outcome.status} after {outcome.seconds:.1f}s, want beyond")
            if known_fails():
                return None
            return self.keep(k, text, cand_seed, instance, BEYOND, None, None, loop, known)
        if outcome.status != Status.SOLVED:
            return self.reject(k, f"fd {outcome.status}", detail=f"FD {outcome.status} after {outcome.seconds:.1f}s")
        plan = tuple(tuple(step) for step in outcome.plan)
        label = classify(outcome.seconds, s.thresholds)
        if len(plan) < s.min_plan_length:
            return self.reject(k, "plan too short", detail=f"plan of {len(plan)} steps < {s.min_plan_length}")
        self.solved_by_class[label] += 1
        if s.difficulty and label != s.difficulty:
            return self.reject(k, f"difficulty {label}", detail=f"{label} ({outcome.seconds:.2f}s), want {s.difficulty}")
        why = validate(domain_file, text, plan)
        if why:
            return self.reject(k, "invalid plan", logging.ERROR, f"FD's plan does not validate: {why}")
        if known_fails():
            return None
        self.keep(k, text, cand_seed, instance, label, outcome.seconds, len(plan), loop, known)

    def keep(self, k: int, text: str, cand_seed: int, instance, label: str, fd_seconds: float | None,
             plan_length: int | None, loop: dict, known=None) -> None:
        """Write candidate ``k`` as the next problem and add it to the index (``fd_seconds`` and
        ``plan_length`` are None for a ``beyond`` problem: FD gave no plan; ``loop``: the loop's
        stage and seconds when the run filters by them; ``known``: the family's validated plan,
        written as ``problem_N.plan``, its length recorded as ``known_plan_length``)."""
        n = len(self.kept)
        name = f"problem_{n}.pddl"
        (self.out / name).write_text(text)
        if known is not None:
            (self.out / f"problem_{n}.plan").write_text("".join(f"({' '.join(step)})\n" for step in known))
            loop = {**loop, "known_plan_length": len(known)}
        self.kept.append({"file": name, "candidate": k, "seed": cand_seed, "difficulty": label,
                          "fd_seconds": None if fd_seconds is None else round(fd_seconds, 3),
                          "plan_length": plan_length, **loop, **self.family.describe(instance),
                          "sha256": hashlib.sha256(text.encode()).hexdigest()})
        fd = (f"FD {fd_seconds:.2f}s, plan {plan_length} steps" if fd_seconds is not None
              else f"FD did not finish in {self.settings.fd_time_limit:g}s")
        log.info("problem_%d <- candidate %d: %s, %s (%d/%d)", n, k, label, fd, n + 1, self.settings.count)
        self.write_index(False)

    def message(self) -> str:
        s = self.settings
        want = f"{s.difficulty} " if s.difficulty else ""
        if len(self.kept) >= s.count:
            return f"kept {s.count} {want}problems from {self.attempts} candidates"
        drawn = ", ".join(f"{d} {self.solved_by_class[d]}" for d in DIFFICULTIES)
        reasons = ", ".join(f"{r} {c}" for r, c in sorted(self.rejected.items())) or "none"
        bound, flag = ((f"{s.max_seconds:g}s (--max-seconds)", "--max-seconds") if self.out_of_time
                       else (f"{self.attempts} attempts (--max-attempts {s.max_attempts})", "--max-attempts"))
        return (f"gave up after {bound}: kept {len(self.kept)} of {s.count} {want}problems from "
                f"{self.attempts} candidates; solved candidates by difficulty: {drawn}; rejected: {reasons}. "
                f"Raise {flag}, or change --difficulty or the thresholds (they depend on this machine's speed)")


def generate_family(family: ProblemFamily, out_dir: str | Path, count: int, seed: int = 0, *,
                    difficulty: str | None = None, fd_time_limit: float | None = None,
                    min_plan_length: int | None = None, thresholds: Sequence[float] | None = None,
                    max_attempts: int | None = None, domain_file: str | Path | None = None,
                    planner=None, validate: Callable[[Path, str, object], str] | None = None,
                    max_seconds: float | None = None, loop_hard: float | None = None,
                    loop_check: Callable[[Path, str, float], tuple[str | None, float]] | None = None) -> Result:
    """Draw candidates 0, 1, ... of ``family`` until ``count`` are kept, ``max_attempts`` are
    drawn or ``max_seconds`` have passed; write ``out_dir/problem_N.pddl`` and ``out_dir/index.json``.

    ``max_seconds`` is looked at between candidates: a candidate started in time is planned to its
    end (at most ``fd_time_limit``), so a run may end up to that much later.

    ``min_plan_length`` defaults to the family's (``ProblemFamily.min_plan_length``).

    ``planner`` (default ``FastDownward()``) needs ``plan(domain_text, problem_text, limit)``
    returning an outcome with ``status``, ``plan``, ``seconds``; ``validate`` defaults to
    :func:`up_llmflax.task.validate.check_plan` on the parsed problem (both are injectable for tests).
    ``loop_hard`` (seconds) keeps only candidates the default planner does not solve in
    :data:`EASY_STAGES` within that timeout; ``loop_check(domain_file, problem_text, timeout)``
    returns the stage of its plan (None: no plan) and its seconds (default: the planner's run).
    """
    settings = _Settings.check(family, count, seed, difficulty, fd_time_limit, min_plan_length, thresholds,
                               max_attempts, max_seconds, loop_hard)
    domain_file = Path(domain_file) if domain_file else family.domain_file()
    domain_text = domain_file.read_text()
    planner = planner or FastDownward()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stale = sorted(out.glob("problem_*.pddl"))
    if stale:
        log.warning("%s already holds %d problem files; problem_N.pddl files are overwritten", out, len(stale))
    run = _Run(family, settings, out)
    loop_check = loop_check or _LoopCheck()
    start = time.monotonic()
    while len(run.kept) < count and run.attempts < settings.max_attempts:
        if settings.max_seconds is not None and time.monotonic() - start >= settings.max_seconds:
            run.out_of_time = True
            break
        run.attempts += 1
        run.candidate(run.attempts - 1, planner, domain_text, domain_file, validate or _validate,
                      loop_check)
    bound_hit = len(run.kept) < count
    message = run.message()
    if bound_hit:
        log.warning(message)
    run.write_index(True)
    return Result(run.kept, run.attempts, run.rejected, run.solved_by_class, bound_hit, message,
                  time.monotonic() - start)

"""``llmflax gen-problems``: problems of a registered family that plain Fast Downward solves (or,
with ``--difficulty beyond``, does not finish).

The families and their parameters are described in :mod:`up_llmflax.generators` (``--family``
picks one of :data:`~up_llmflax.generators.GENERATORS`; ``--domain FILE`` overrides its domain
file).  Writes ``DIR/problem_N.pddl`` and ``DIR/index.json``.  Exit codes: 0 all problems
written, 1 bad input, 2 the attempt bound was hit first.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections import Counter

from ..errors import ProblemGenerationError
from ..generators import GENERATORS
from ..generators.common import BEYOND, DIFFICULTIES
from ..generators.generate import generate_family
from .common import EXIT_NO_RESULT, EXIT_OK, add_output, key_value

log = logging.getLogger("llmflax.gen_problems")

#: the flags of the built-in families' parameters (a family lists the ones it takes in FLAGS)
FAMILY_FLAGS = ("size", "walls", "heavy", "light", "boxes", "goal_weights", "cities", "locations", "packages",
                "pulls", "max_height", "planes", "keys", "lock_prob", "goals", "cross_city", "goal_bottom", "extra_roads",
                "extra_road_prob", "extra_air_prob", "blocks", "ontable", "buried", "floors", "passengers")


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
    """MIN,MAX; a single N stands for N,N."""
    try:
        vals = [int(x) for x in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) not in (1, 2):
        raise argparse.ArgumentTypeError("give two comma-separated integers MIN,MAX (or one integer N)")
    return vals[0], vals[-1]


_floats3 = _floats(3, "three comma-separated seconds: EASY,MEDIUM,HARD")

def add_parser(sub) -> None:
    """The ``gen-problems`` options (declarations only: long because the command has many)."""
    ap = sub.add_parser(
        "gen-problems", help="generate benchmark problems that plain Fast Downward solves",
        description="Generate MazeNamo, SokomindPlus or DifficultLogistics problems that plain "
                    "Fast Downward solves, in the shipped benchmarks' PDDL form, or object-rich "
                    "Blocks, Logistics or Miconic problems in the IPC form, with an "
                    "index.json. Same seed and parameters give the same PDDL; difficulty labels "
                    "come from FD's time on this machine. --difficulty beyond keeps the problems plain "
                    "FD does not finish instead.")
    ap.add_argument("--family", default="mazenamo", metavar="|".join(GENERATORS.names()),
                    help="which benchmark domain's problems to generate (default mazenamo)")
    ap.add_argument("--count", type=int, default=5, help="problems to keep (default 5)")
    ap.add_argument("--seed", type=int, default=0, help="run seed (default 0)")
    add_output(ap, "output folder", required=True, old=("--out",))
    ap.add_argument("--difficulty", choices=(*DIFFICULTIES, BEYOND),
                    help="keep only problems of this class; beyond: plain FD does not finish within "
                         "--fd-time-limit (no plan, so they may be unsolvable)")
    ap.add_argument("--fd-time-limit", type=float, help="seconds per FD call (default max(30, 3 x hard threshold))")
    ap.add_argument("--min-plan-length", type=int,
                    help="shortest accepted FD plan (default: the family's; 10, blocks/logistics/miconic 4)")
    ap.add_argument("--thresholds", type=_floats3, metavar="E,M,H",
                    help="FD seconds bounding easy/medium/hard (default: per domain and size, "
                         "e.g. MazeNamo 10x10 1.5,4,10; they depend on the machine)")
    ap.add_argument("--max-attempts", type=int,
                    help="candidates to draw at most (default 20*count+20 with --difficulty or --loop-hard, "
                         "else 5*count+20)")
    ap.add_argument("--max-seconds", type=float,
                    help="stop drawing candidates after this many seconds (looked at between candidates: "
                         "the last one may run up to --fd-time-limit longer)")
    ap.add_argument("--loop-hard", type=float, metavar="SECONDS",
                    help="keep only problems our default planner, given SECONDS, does not solve in Step 1 "
                         "(or by plain FD first): checked before FD's call; the index records its stage")
    ap.add_argument("--domain", dest="domain_file",
                    help="domain file (default: the shipped domains/<family>/domain.pddl)")
    ap.add_argument("-v", "--verbose", action="count", default=0, help="-v: every kept problem; -vv: every candidate")
    ap.add_argument("-q", "--quiet", action="store_true", help="warnings only")
    ap.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                    help="a parameter of a family from another package (VALUE read as JSON, else as text)")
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
    g.add_argument("--pulls", type=int, metavar="N",
                   help="build each problem backwards from its goal by N random pulls: solvable by "
                        "construction, its plan written as problem_N.plan (0: drawn at random, the shipped form)")
    g = ap.add_argument_group("difficultlogistics (defaults: the shipped dev set) and logistics")
    g.add_argument("--cities", type=int, help="cities (5; logistics 20)")
    g.add_argument("--locations", type=_ints2, metavar="MIN,MAX",
                   help="locations per city (8,12; logistics: besides the airport, 2,4)")
    g.add_argument("--packages", type=_ints2, metavar="MIN,MAX", help="packages per city (6,10; logistics: in all, 150)")
    g.add_argument("--planes", type=int, help="airplanes (2; logistics 3)")
    g.add_argument("--cross-city", type=float, help="probability that a goal is in another city (0.34; logistics 0.5)")
    g = ap.add_argument_group("difficultlogistics")
    g.add_argument("--keys", type=int, help="key packages (2)")
    g.add_argument("--lock-prob", type=float, help="probability that a city has a locked location (0.5)")
    g.add_argument("--goal-bottom", type=float, help="probability that a goal package is a stack's bottom (0.66)")
    g.add_argument("--extra-roads", type=int, help="tries per city to add a road beyond the tree (2)")
    g.add_argument("--extra-road-prob", type=float, help="success probability of each try (0.5)")
    g.add_argument("--extra-air-prob", type=float, help="probability of each air link beyond a spanning tree (0.5)")
    g = ap.add_argument_group("difficultlogistics, blocks, logistics and miconic")
    g.add_argument("--goals", type=_ints2, metavar="MIN,MAX",
                   help="goal packages, atoms or passengers (3,5; blocks, logistics, miconic 2,5)")
    g = ap.add_argument_group("difficultlogistics and blocks")
    g.add_argument("--max-height", type=int, help="highest initial stack (3; blocks: tower, 10)")
    g = ap.add_argument_group("blocks (the IPC 4-operator domain)")
    g.add_argument("--blocks", type=_ints2, metavar="MIN,MAX", help="blocks, a count or a range (150)")
    g.add_argument("--ontable", type=float, help="probability that a goal atom is (ontable x) (0.2)")
    g.add_argument("--buried", type=float,
                   help="probability that a goal block is drawn among the blocks under another (0.75)")
    g = ap.add_argument_group("miconic (the IPC STRIPS domain)")
    g.add_argument("--floors", type=int, help="floors (150)")
    g.add_argument("--passengers", type=_ints2, metavar="MIN,MAX", help="passengers, a count or a range (600)")
    ap.set_defaults(func=cmd_gen_problems)


def family_from_args(args: argparse.Namespace):
    """The problem family the arguments describe; ProblemGenerationError for a bad combination."""
    name = args.family
    if name not in GENERATORS:
        hint = " (a domain file goes to --domain)" if name.endswith(".pddl") else ""
        raise ProblemGenerationError(f"--family must be one of {', '.join(GENERATORS.names())}, got {name!r}{hint}")
    cls = GENERATORS.get(name)
    given = {k: getattr(args, k) for k in FAMILY_FLAGS if getattr(args, k) is not None}
    for k in given:
        if k not in cls.FLAGS:
            takes = [n for n in GENERATORS.names() if k in getattr(GENERATORS.get(n), "FLAGS", ())]
            raise ProblemGenerationError(f"--{k.replace('_', '-')} does not apply to --family {name} "
                                         f"(only to {', '.join(takes)})")
    given.update(key_value(p, ProblemGenerationError) for p in args.param)
    if "size" in cls.FLAGS and "size" not in given:
        raise ProblemGenerationError(f"--family {name} needs --size")
    try:
        return cls(**given)
    except TypeError as exc:
        raise ProblemGenerationError(f"--family {name}: {exc}") from exc


def cmd_gen_problems(args: argparse.Namespace) -> int:
    level = logging.WARNING if args.quiet else logging.DEBUG if args.verbose > 1 else logging.INFO
    logging.getLogger("up_llmflax.generators").setLevel(level)  # progress shows by default: it is a long job
    family = family_from_args(args)
    try:
        res = generate_family(family, args.output, args.count, args.seed, difficulty=args.difficulty,
                              fd_time_limit=args.fd_time_limit, min_plan_length=args.min_plan_length,
                              thresholds=args.thresholds, max_attempts=args.max_attempts, domain_file=args.domain_file,
                              max_seconds=args.max_seconds, loop_hard=args.loop_hard)
    except OSError as exc:
        raise ProblemGenerationError(f"{args.output}: {exc.strerror or exc}") from exc
    by = Counter(p["difficulty"] for p in res.kept)
    summary = ", ".join(f"{d} {by[d]}" for d in (*DIFFICULTIES, BEYOND) if by[d])
    sys.stdout.write(f"wrote {len(res.kept)} problems to {args.output} ({summary or 'none'}) from "
                     f"{res.attempts} candidates in {res.seconds:.0f}s\n")
    return EXIT_NO_RESULT if res.bound_hit else EXIT_OK

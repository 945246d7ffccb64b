"""``llmflax train-gnn DOMAIN PROBLEMS... -o MODEL.npz``: train the GNN object scorer.

Solves the problems with Fast Downward (plans cached in ``--cache``, default ``MODEL.plans.json``,
so retraining is fast), trains, writes the model (``.npz``: weights and a JSON header), its
``MODEL.meta.json`` and ``MODEL.report.json`` (loss curve, validation recall at Step 1's
thresholds), and prints a summary.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from scorers.features import feature_width
from scorers.gnn import ModelConfig
from scorers.training import TrainReport, solve_dataset, train

from ..errors import ScorerError
from .common import EXIT_OK, add_output, add_verbose


def add_parser(sub) -> None:
    ap = sub.add_parser("train-gnn", help="train the GNN object scorer from solved problems", description=__doc__,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("domain")
    ap.add_argument("problems", nargs="+", help="problem files or directories of *.pddl")
    add_output(ap, "the model file to write (MODEL.npz)", required=True)
    ap.add_argument("--epochs", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hidden", type=int, default=64)
    ap.add_argument("--steps", type=int, default=3, help="message-passing rounds")
    ap.add_argument("--features", default="", metavar="NAME,...",
                    help="extra node features to train with (relaxed: the relaxed scorer's score and level)")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--pos-weight", type=float, default=10.0)
    ap.add_argument("--val-fraction", type=float, default=0.1)
    ap.add_argument("--time-limit", type=float, default=60.0, help="Fast Downward seconds per problem")
    ap.add_argument("--workers", type=int, default=2, help="problems solved at once")
    ap.add_argument("--cache", help="plan cache (default: MODEL.plans.json)")
    ap.add_argument("--limit", type=int, help="use only the first N problems")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    add_verbose(ap)
    ap.set_defaults(func=cmd_train)


def problem_files(specs) -> list[Path]:
    files: list[Path] = []
    for p in map(Path, specs):
        files += sorted(p.glob("*.pddl"), key=lambda f: (len(f.stem), f.stem)) if p.is_dir() else [p]
    return files


def cmd_train(args: argparse.Namespace) -> int:
    files = problem_files(args.problems)[: args.limit] if args.limit else problem_files(args.problems)
    if not files:
        raise ScorerError("train-gnn: no problem files given")
    features = tuple(f for f in args.features.split(",") if f)
    feature_width(features)  # an unknown name fails here, before any solving
    out = Path(args.output)
    cache = Path(args.cache) if args.cache else out.with_suffix(".plans.json")
    solved, secs = solve_dataset(Path(args.domain), files, time_limit=args.time_limit, workers=args.workers,
                                 cache=cache, progress=not args.quiet)
    report = TrainReport(solved=sum(p is not None for _, p in solved), skipped=sum(p is None for _, p in solved),
                         solve_seconds=secs)
    print(f"solved {report.solved}/{len(files)} problems in {secs:.0f}s ({report.skipped} skipped); "
          f"plans cached in {cache}")
    scorer, report = train(Path(args.domain), solved, epochs=args.epochs, lr=args.lr, pos_weight=args.pos_weight,
                           val_fraction=args.val_fraction, seed=args.seed,
                           config=ModelConfig(hidden=args.hidden, steps=args.steps), progress=not args.quiet,
                           report=report, data_description=", ".join(map(str, args.problems)),
                           features=features)
    out.parent.mkdir(parents=True, exist_ok=True)
    scorer.save(out)
    out.with_suffix(".report.json").write_text(json.dumps(report.to_json(), indent=1) + "\n")
    first, last = report.epochs[0], report.epochs[-1]
    print(f"trained {args.epochs} epochs in {report.train_seconds:.0f}s: train loss {first['train_loss']:.3f} -> "
          f"{last['train_loss']:.3f}, val loss {first['val_loss']:.3f} -> {last['val_loss']:.3f}")
    print("validation (mean over held-out problems):\n  threshold  recall  covered  kept")
    for q, row in report.validation.items():
        print(f"  {float(q):9.3f}  {row['recall']:6.3f}  {row['covered']:7.3f}  {row['kept']:5.3f}")
    print(f"wrote {out} and {out.with_suffix('.report.json')}")
    return EXIT_OK

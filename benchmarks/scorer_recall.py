"""How well object scorers rank a plan's objects: recall and kept share at Step 1's thresholds.

    .venv/bin/python benchmarks/scorer_recall.py ../shared/benchmarks/sokomindplus/domain.pddl \\
        gen/soko15 --plans gen/soko15.plans.json --scorer relaxed \\
        --scorer gnn=domains/sokomindplus/models/gnn.npz --scorer combined=domains/sokomindplus/models/gnn.npz

Each problem is solved once with Fast Downward (plans cached in ``--plans``, as ``llmflax
train-gnn`` caches them; ``--time-limit`` seconds each); unsolved problems are left out.  A plan's
objects (with the goal's) are the positives.  For every scorer and every threshold Step 1 uses
(0.81 * 0.9^k), the table gives the mean recall of plan objects, the share of problems whose set
holds the whole plan ("covered") and the mean share of objects kept.  ``cover`` is the share of
objects kept by the highest threshold that holds the whole plan, per problem (its median and
quartiles): the size of the first Step-1 set that contains a known plan.  The plan is one plan,
not the only one, so a set may solve before it is covered.

A scorer is ``NAME`` or ``NAME=MODEL`` (``gnn``, ``combined``: the GNN model file), built as the
planner builds it for ``scorer=NAME`` (``auto``: what the planner uses by default for the domain).  Dev sets
(folders named ``dev_*``) are refused: measure on training sets and generated problems.
The tables go to stdout; ``-o FILE`` writes the per-problem figures as JSON lines.
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from scorers.training import THRESHOLDS, solve_dataset, threshold_row
from up_llmflax.cli.train import problem_files
from up_llmflax.errors import ConfigError
from up_llmflax.planner import LLMFlaxPlanner
from up_llmflax.task.from_pddl import task_from_pddl


def make_scorer(spec: str, task):
    """The scorer the planner builds for ``scorer=NAME`` (and ``scorer_model=MODEL``) on ``task``'s domain."""
    name, _, model = spec.partition("=")
    return LLMFlaxPlanner(scorer=name, **({"scorer_model": model} if model else {})).scorer_for(task)


def problem_row(scores: dict, objects, positives: set) -> dict:
    values = np.asarray([scores[o] for o in objects])
    pos = np.asarray([o in positives for o in objects])
    row = {"objects": len(objects), "plan_objects": int(pos.sum()), **threshold_row(values, pos)}
    low = values[pos].min() if pos.any() else 1.0
    row["cover"] = float((values >= low).mean())  # the smallest score cut that holds the whole plan
    return row


def table(name: str, rows: list[dict], seconds: list[float]) -> list[str]:
    out = [f"{name}  ({len(rows)} problems, median {statistics.median(seconds):.2f} s to score)",
           "  threshold  recall  covered  kept"]
    for q in THRESHOLDS:
        rec, cov, kept = zip(*(r[str(q)] for r in rows))
        out.append(f"  {q:9.3f}  {np.mean(rec):6.3f}  {np.mean(cov):7.3f}  {np.mean(kept):5.3f}")
    cover = sorted(r["cover"] for r in rows)
    q1, q2, q3 = np.percentile(cover, [25, 50, 75])
    out.append(f"  cover: median {q2:.3f} (quartiles {q1:.3f}, {q3:.3f}) of the objects")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("domain")
    ap.add_argument("problems", nargs="+", help="problem files or folders of *.pddl")
    ap.add_argument("--plans", required=True, help="plan cache (JSON; made if missing)")
    ap.add_argument("--scorer", action="append", required=True, metavar="NAME[=MODEL]")
    ap.add_argument("--time-limit", type=float, default=60.0, help="Fast Downward seconds per problem")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("-o", "--output", help="per-problem rows as JSON lines")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    for p in args.problems:
        if any(part.startswith("dev_") for part in Path(p).resolve().parts):
            raise ConfigError(f"{p}: a dev set; measure scorers on training sets or generated problems")
    files = problem_files(args.problems)
    solved, _ = solve_dataset(Path(args.domain), files, time_limit=args.time_limit, workers=args.workers,
                              cache=Path(args.plans), progress=False)
    solved = [(p, plan) for p, plan in solved if plan is not None]
    print(f"{len(solved)} of {len(files)} problems have a plan")
    if not solved:
        return 1
    out = open(args.output, "w") if args.output else None
    tasks = [task_from_pddl(args.domain, path) for path, _ in solved]
    for spec in args.scorer:
        scorer = make_scorer(spec, tasks[0])
        rows, seconds = [], []
        for (path, plan), task in zip(solved, tasks):
            t0 = time.monotonic()
            scores = scorer.score(task).values
            seconds.append(time.monotonic() - t0)
            positives = {a for step in plan for a in step[1:]} | set(task.goal_objects)
            rows.append(problem_row(scores, sorted(task.objects), positives & task.objects.keys()))
            if out:
                out.write(json.dumps({"scorer": spec, "problem": str(path), **rows[-1]}) + "\n")
        print("\n".join(table(spec, rows, seconds)))
    if out:
        out.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

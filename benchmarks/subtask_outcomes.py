"""What became of the loop's sub-tasks, and what they were: every call the loop makes, rerun with time.

    .venv/bin/python benchmarks/subtask_outcomes.py --domain ../shared/benchmarks/mazenamo/domain.pddl \\
        --problems ../shared/benchmarks/mazenamo/train_10x10 --limit 10 --timeout 10 --rerun-limit 20

The loop (``LLMFlaxPlanner()`` as it ships, or with ``--param KEY=VALUE``) plans each problem;
every call it hands its sub-task planner is recorded (the task, the limit it got, the outcome).
Then each recorded sub-task is planned again by the same sub-task planner with
``--rerun-limit`` seconds.  The question it answers: when a call ran out of time, was the set
solvable and needed more search, provably unsolvable, or undecided even with the longer limit?
And how long did the solvable ones search?  The cost model's time caps and ``search_bound_run``
are tuned on such figures.

Dev sets (folders named ``dev_*``) are refused: tune on training sets and generated problems.
``-o FILE`` writes every call as a JSON line; the table goes to stdout.
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from up_llmflax.cli.common import key_value
from up_llmflax.errors import ConfigError
from up_llmflax.planner import LLMFlaxPlanner
from up_llmflax.planners import PlanOutcome
from up_llmflax.results import Status
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.model import Task

log = logging.getLogger("subtask_outcomes")


@dataclass
class Call:
    task: Task
    limit: float
    outcome: PlanOutcome


class Recorder:
    """A sub-task planner that records every call and hands it to ``inner``."""

    def __init__(self, inner):
        self.inner = inner
        self.calls: list[Call] = []

    def solve(self, task, time_limit, *args, **kwargs):
        out = self.inner.solve(task, time_limit, *args, **kwargs)
        self.calls.append(Call(task, time_limit, out))
        return out

    def __getattr__(self, name):  # everything else (name, cost priors, prepare, ...) is the inner planner's
        return getattr(self.inner, name)


def verdict(loop: PlanOutcome, rerun: PlanOutcome) -> str:
    """What a call's set was, judged by the longer rerun."""
    if rerun.status == Status.SOLVED:
        return "solvable"
    if rerun.status == Status.UNSOLVABLE_PROVEN or loop.status == Status.UNSOLVABLE_PROVEN:
        return "unsolvable"
    return "undecided"


def rows_for(problem: Path, domain: Path, timeout: float, rerun_limit: float, params: dict) -> list[dict]:
    task = task_from_pddl(domain, problem)
    planner = LLMFlaxPlanner(**params)
    recorder = Recorder(planner.subtask_planner)
    planner.subtask_planner = recorder
    result = planner.solve_task(task, timeout)
    rows = []
    for i, call in enumerate(recorder.calls):
        t0 = time.monotonic()
        again = recorder.inner.solve(call.task, rerun_limit)
        rows.append({"problem": problem.stem, "call": i, "objects": len(call.task.objects),
                     "of": len(task.objects), "ground_operators": call.outcome.ground_operators,
                     "limit": round(call.limit, 3), "loop_status": str(call.outcome.status),
                     "loop_search_seconds": call.outcome.search_seconds,
                     "rerun_status": str(again.status), "rerun_seconds": round(time.monotonic() - t0, 3),
                     "rerun_search_seconds": again.search_seconds, "verdict": verdict(call.outcome, again),
                     "problem_solved": result.plan is not None})
    return rows


def summary(rows: list[dict]) -> list[str]:
    solvable = [r["rerun_search_seconds"] for r in rows if r["verdict"] == "solvable" and r["rerun_search_seconds"] is not None]
    timed_out = [r for r in rows if r["loop_status"] == str(Status.TIMEOUT)]
    counts = {v: sum(r["verdict"] == v for r in timed_out) for v in ("solvable", "unsolvable", "undecided")}
    lines = [f"{len(rows)} calls on {len({r['problem'] for r in rows})} problems; "
             f"{sum(r['verdict'] == 'solvable' for r in rows)} solvable, "
             f"{sum(r['verdict'] == 'unsolvable' for r in rows)} unsolvable, "
             f"{sum(r['verdict'] == 'undecided' for r in rows)} undecided"]
    if solvable:
        lines.append(f"search seconds of the solvable ones: max {max(solvable):.3f}, "
                     f"median {statistics.median(solvable):.3f}")
    lines.append(f"calls that timed out in the loop: {len(timed_out)} ({counts['solvable']} solvable, "
                 f"{counts['unsolvable']} unsolvable, {counts['undecided']} undecided)")
    lines += [f"  solvable after a time-out: {r['problem']} call {r['call']}, {r['objects']}/{r['of']} objects, "
              f"limit {r['limit']:.2f} s, search {r['rerun_search_seconds']:.2f} s with more time"
              for r in timed_out if r["verdict"] == "solvable" and r["rerun_search_seconds"] is not None]
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--domain", required=True, type=Path)
    ap.add_argument("--problems", required=True, type=Path, help="a folder of problem_*.pddl (not a dev set)")
    ap.add_argument("--limit", type=int, default=10, help="first N problems (default 10)")
    ap.add_argument("--timeout", type=float, default=10.0, help="the loop's timeout per problem (default 10)")
    ap.add_argument("--rerun-limit", type=float, default=20.0, help="seconds for each rerun (default 20)")
    ap.add_argument("--param", type=lambda text: key_value(text, ConfigError), action="append", default=[], help="an engine parameter KEY=VALUE")
    ap.add_argument("-o", "--output", type=Path, help="write every call as a JSON line here")
    ap.add_argument("-v", "--verbose", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(message)s")
    if args.problems.name.startswith("dev_"):
        raise SystemExit(f"{args.problems}: a dev set; tune on training sets and generated problems")
    files = sorted(args.problems.glob("problem_*.pddl"),
                   key=lambda p: (len(p.stem), p.stem))[:args.limit]
    if not files:
        raise SystemExit(f"{args.problems}: no problem_*.pddl files")
    rows: list[dict] = []
    for f in files:
        mine = rows_for(f, args.domain, args.timeout, args.rerun_limit, dict(args.param))
        rows += mine
        log.info("%s: %d calls", f.stem, len(mine))
    if args.output:
        args.output.write_text("".join(json.dumps(r) + "\n" for r in rows))
    head = ("problem", "call", "objects", "ground_operators", "limit", "loop_status", "loop_search_seconds",
            "rerun_status", "rerun_search_seconds", "verdict")
    print(" | ".join(head))
    for r in rows:
        print(" | ".join("-" if r[k] is None else (f"{r[k]:.3f}" if isinstance(r[k], float) else str(r[k]))
                         for k in head))
    print("\n".join(summary(rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

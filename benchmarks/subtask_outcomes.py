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

Each call is named by the loop's stage that made it (``step3``, ``room``, ``fallback``, ...).
``--full`` also plans each full task alone with ``--rerun-limit`` (call ``full``): a set that
solves alone faster than the full task is one the schedule could have bet on.  Together with
``--param room_share=0.25`` that is the comparison of Step 3's room and the full task, each alone.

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


def call_stages(calls: list[Call], attempts) -> list[str]:
    """The stage of each call: the loop's attempts that name a planned set, in order, matched to the
    calls by their objects (the room's attempt says so in its detail); '?' where none matches."""
    stages, pending = [], [a for a in attempts if a.kept is not None]
    for call in calls:
        objects = frozenset(call.task.objects)
        match = next((a for a in pending if a.kept == objects), None)
        if match is None:
            stages.append("?")
            continue
        pending = pending[pending.index(match) + 1:]
        stages.append("room" if "relaxation's room" in match.detail else match.stage)
    return stages


def rows_for(problem: Path, domain: Path, timeout: float, rerun_limit: float, params: dict,
             full: bool = False) -> list[dict]:
    task = task_from_pddl(domain, problem)
    planner = LLMFlaxPlanner(**params)
    recorder = Recorder(planner.subtask_planner)
    planner.subtask_planner = recorder
    result = planner.solve_task(task, timeout)
    calls = list(recorder.calls)
    stages = call_stages(calls, result.attempts)
    if full:
        calls.append(None)
        stages.append("full")
    rows = []
    for i, (call, stage) in enumerate(zip(calls, stages)):
        t0 = time.monotonic()
        again = recorder.inner.solve(call.task if call else task, rerun_limit)
        if call is None:  # the full task alone: no loop call to compare with
            call = Call(task, rerun_limit, PlanOutcome(Status.SKIPPED, None, 0.0, None, ""))
        rows.append({"problem": problem.stem, "call": i, "stage": stage, "objects": len(call.task.objects),
                     "of": len(task.objects), "ground_operators": call.outcome.ground_operators,
                     "limit": round(call.limit, 3), "loop_status": str(call.outcome.status),
                     "loop_search_seconds": call.outcome.search_seconds,
                     "rerun_status": str(again.status), "rerun_seconds": round(time.monotonic() - t0, 3),
                     "rerun_search_seconds": again.search_seconds, "verdict": verdict(call.outcome, again),
                     "problem_solved": result.plan is not None})
    return rows


def full_task_lines(rows: list[dict]) -> list[str]:
    """Per problem planned with ``--full``: the full task alone, and the sets that solved alone sooner."""
    lines = []
    for full in (r for r in rows if r["stage"] == "full"):
        # Step 2 plans the relaxed task, not a set of the full task: its plan is no plan of it
        sets = [r for r in rows if r["problem"] == full["problem"] and r["stage"] not in ("full", "step2")]
        solved = full["rerun_status"] == str(Status.SOLVED)
        faster = [r for r in sets if r["verdict"] == "solvable"
                  and (not solved or r["rerun_seconds"] < full["rerun_seconds"])]
        lines.append(f"  {full['problem']}: full task alone {full['rerun_status']} in {full['rerun_seconds']:.2f} s; "
                     + (", ".join(f"{r['stage']} ({r['objects']} objects) {r['rerun_seconds']:.2f} s" for r in faster)
                        or "no set") + " solved alone " + ("sooner" if solved else "where it did not"))
    return lines


def summary(rows: list[dict]) -> list[str]:
    lines_full = full_task_lines(rows)
    rows = [r for r in rows if r["stage"] != "full"]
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
    return lines + (["full tasks alone:"] + lines_full if lines_full else [])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--domain", required=True, type=Path)
    ap.add_argument("--problems", required=True, type=Path, help="a folder of problem_*.pddl (not a dev set)")
    ap.add_argument("--limit", type=int, default=10, help="first N problems (default 10)")
    ap.add_argument("--timeout", type=float, default=10.0, help="the loop's timeout per problem (default 10)")
    ap.add_argument("--rerun-limit", type=float, default=20.0, help="seconds for each rerun (default 20)")
    ap.add_argument("--param", type=lambda text: key_value(text, ConfigError), action="append", default=[], help="an engine parameter KEY=VALUE")
    ap.add_argument("--full", action="store_true", help="also plan each full task alone with --rerun-limit")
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
        mine = rows_for(f, args.domain, args.timeout, args.rerun_limit, dict(args.param), args.full)
        rows += mine
        log.info("%s: %d calls", f.stem, len(mine))
    if args.output:
        args.output.write_text("".join(json.dumps(r) + "\n" for r in rows))
    head = ("problem", "call", "stage", "objects", "ground_operators", "limit", "loop_status", "loop_search_seconds",
            "rerun_status", "rerun_search_seconds", "verdict")
    print(" | ".join(head))
    for r in rows:
        print(" | ".join("-" if r[k] is None else (f"{r[k]:.3f}" if isinstance(r[k], float) else str(r[k]))
                         for k in head))
    print("\n".join(summary(rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

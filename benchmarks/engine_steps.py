"""Seconds of the Python steps around Fast Downward, per problem, for one or more code trees side by side.

    python benchmarks/engine_steps.py --domain DOMAIN.pddl --problems P1.pddl P2.pddl ... \
        [--trees OLD_CHECKOUT,NEW_CHECKOUT] [--repeat 5] [-o OUT.json]

On an object-rich task our loop's own time is these steps, not Fast Downward's (a 10-object
sub-task plans in 0.05 s): UP's ``problem.kind`` (the engine's support check), the UP problem
read into our task model, the relaxed scorer's exploration to the goal, the ground-action
estimate of the full task (the cost model's first prediction), the object graph and a
restriction to a twentieth of the objects.  Each step runs ``--repeat`` times on a fresh copy of
the task (no memoised indexes), and the median is reported.

With ``--trees`` every tree (a checkout of this repository) is measured in its own process with
``PYTHONPATH`` pointing at it, the trees alternating problem by problem, so old and new code are
compared in one run on the same machine state.  Without it, the code this script imports is
measured.  Results go to stdout as a Markdown table and, with ``-o``, as JSON.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

log = logging.getLogger("engine_steps")

STEPS = ("UP kind", "UP -> Task", "relaxed exploration", "ground-action estimate", "object graph",
         "restrict to 5%")


def _median(fn, repeat: int) -> float:
    # not up_llmflax.bench's helper: the timing code must not come from the tree it measures
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def measure(domain: str, problem: str, repeat: int) -> dict[str, float]:
    """Median seconds of each step on ``problem`` with the code on ``sys.path``."""
    from dataclasses import replace

    from unified_planning.io import PDDLReader

    from up_llmflax.task.from_up import task_from_up
    from up_llmflax.task.graph import object_graph
    from up_llmflax.task.grounding import estimate_ground_actions
    from up_llmflax.task.relaxed import RelaxedExploration, goal_facts

    up_problem = PDDLReader().parse_problem(domain, problem)
    task, _ = task_from_up(up_problem)

    def fresh():
        return replace(task, _memo={})

    def explore():
        t = fresh()
        RelaxedExploration(t, 60.0).run(goal_facts(t))

    keep = sorted(task.objects)[:: 20]
    return {
        "UP kind": _median(lambda: up_problem.kind, repeat),
        "UP -> Task": _median(lambda: task_from_up(up_problem), repeat),
        "relaxed exploration": _median(explore, repeat),
        "ground-action estimate": _median(lambda: estimate_ground_actions(fresh()), repeat),
        "object graph": _median(lambda: object_graph(fresh()), repeat),
        "restrict to 5%": _median(lambda: fresh().restrict(keep), repeat),
    }


def _child(tree: str, domain: str, problem: str, repeat: int) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=tree)
    out = subprocess.run([sys.executable, __file__, "--child", "--domain", domain, "--problems", problem,
                          "--repeat", str(repeat)], env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"{tree}: the measurement of {problem} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def table(results: dict[str, dict[str, dict[str, float]]], trees: list[str]) -> str:
    """Per step and tree: the median over problems of the per-problem medians, and the ratio to
    the first tree."""
    lines = ["| step | " + " | ".join(f"{Path(t).name} (median s)" for t in trees) +
             (" | ratio to the first |" if len(trees) > 1 else " |"),
             "|---|" + "---|" * len(trees) + ("---|" if len(trees) > 1 else "")]
    for step in (*STEPS, "total"):
        meds = []
        for t in trees:
            per = [sum(r.values()) if step == "total" else r[step] for r in results[t].values()]
            meds.append(statistics.median(per))
        ratio = [f"{m / meds[0]:.2f}" if meds[0] else "-" for m in meds[1:]]
        lines.append(f"| {step} | " + " | ".join(f"{m:.3f}" for m in meds) +
                     (f" | {', '.join(ratio)} |" if len(trees) > 1 else " |"))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--domain", required=True)
    ap.add_argument("--problems", nargs="+", required=True)
    ap.add_argument("--trees", help="comma-separated checkouts to compare (default: the code imported here)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("-o", "--output", help="write the per-problem medians here as JSON")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    if args.child:
        print(json.dumps(measure(args.domain, args.problems[0], args.repeat)))
        return 0
    trees = args.trees.split(",") if args.trees else [str(Path(__file__).resolve().parents[1])]
    missing = [t for t in trees if not (Path(t) / "up_llmflax").is_dir()]
    if missing:
        ap.error(f"not a checkout of this repository (no up_llmflax/ in it): {', '.join(missing)}")
    results: dict[str, dict[str, dict[str, float]]] = {t: {} for t in trees}
    for i, problem in enumerate(args.problems):
        order = trees if i % 2 == 0 else trees[::-1]  # alternate which tree goes first
        for tree in order:
            results[tree][problem] = _child(tree, args.domain, problem, args.repeat)
            log.info("%s %s: %.3fs in all", Path(tree).name, Path(problem).name, sum(results[tree][problem].values()))
    print(table(results, trees))
    if args.output:
        Path(args.output).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

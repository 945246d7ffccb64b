"""Named experiments of ``llmflax bench --experiment NAME``: measurements that are not a grid of
configurations × suites.

* ``engine-costs`` — on a 15x15 MazeNamo problem: building the task model (UP problem → Task
  through ``explicit_initial_values``; PDDL files → Task through our own parser) and writing sub-tasks as
  PDDL text, against UP's own ``PDDLWriter`` and ``PDDLReader`` (medians over ``--repeat``); the
  peak memory of a process that parses and solves through the engine; and ``pure`` vs ``flax``
  (the default engine) side by side on the first ``--limit`` problems (default 3) of each
  MazeNamo dev suite in ``--suites``, at the paper's timeouts.
* ``recovery-budget`` — Stage 2's designs (``--designs``, default ``none,gated,capped,shared``)
  against a stand-in model on loopback that answers every recovery call after ``--latency``
  seconds with an unhelpful answer (the first three excluded objects alphabetically), so any
  difference between the designs is the budget's doing, not the model's.  Flax with the GNN and
  the manual rules runs each problem once per design, designs side by side per problem.

Both print a Markdown table and write it (with the rows as JSON) into ``-o/--output``.
unified-planning is imported inside the functions that use it: its engine factory takes seconds to
import, which the rest of the command line never needs.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .. import register
from ..errors import BenchError
from ..planner import LLMFlaxPlanner
from ..results import PlanningResult, Status
from ..task.from_pddl import task_from_pddl
from ..task.to_pddl import domain_text, problem_pddl
from ..task.validate import check_plan
from .standin_llm import StandInLLM
from .suites import preset_suites


@dataclass(frozen=True)
class Experiment:
    description: str
    run: Callable


def _median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _mazenamo(args, default_suites: str):
    """The MazeNamo dev suites the experiment runs on (``--suites``, ``--limit``)."""
    only = (args.suites or default_suites).split(",")
    return preset_suites("mazenamo-paper", args.shared, only, args.limit or 3)


def _write(args, name: str, table: str, rows: list) -> str:
    out = Path(args.output or Path("bench-results") / name)
    out.mkdir(parents=True, exist_ok=True)
    (out / "rows.json").write_text(json.dumps(rows, indent=1, default=str) + "\n")
    (out / "table.md").write_text(table)
    return table


# ----------------------------------------------------------------------------- engine costs
_MEMORY_PROBE = """\
import resource, sys
from unified_planning.environment import get_environment
from unified_planning.io import PDDLReader
from unified_planning.shortcuts import OneshotPlanner
import up_llmflax
get_environment().credits_stream = None
p = PDDLReader().parse_problem(sys.argv[1], sys.argv[2])
parsed = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
with OneshotPlanner(name='llmflax') as planner:
    r = planner.solve(p, timeout=float(sys.argv[3]))
print(f'{parsed:.0f} {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} {r.status.name} '
      f'{r.metrics.get("seconds")}')
"""


def _conversion_rows(domain: Path, big: Path, repeat: int) -> tuple[list[tuple[str, float]], int, int]:
    from unified_planning.io import PDDLReader, PDDLWriter

    from ..task.from_up import task_from_up

    up_problem = PDDLReader().parse_problem(str(domain), str(big))
    task, _ = task_from_up(up_problem)
    sub = task.restrict(sorted(task.objects)[:40])
    rows = [
        ("UP problem -> Task (explicit_initial_values)", _median_time(lambda: task_from_up(up_problem), repeat)),
        ("PDDL files -> Task (own parser)", _median_time(lambda: task_from_pddl(domain, big), repeat)),
        ("restrict to 40 objects", _median_time(lambda: task.restrict(sorted(task.objects)[:40]), repeat)),
        ("write sub-task problem PDDL", _median_time(lambda: problem_pddl(sub), repeat)),
        ("write full problem PDDL", _median_time(lambda: problem_pddl(task), repeat)),
        ("write domain PDDL (not memoised)", _median_time(lambda: domain_text(task), repeat)),
        ("UP PDDLWriter.get_problem() (reference)", _median_time(lambda: PDDLWriter(up_problem).get_problem(), 1)),
        ("UP PDDLReader.parse_problem() (reference)",
         _median_time(lambda: PDDLReader().parse_problem(str(domain), str(big)), 1)),
    ]
    return rows, len(task.objects), len(task.init)


def engine_costs(args) -> int:
    from unified_planning.environment import get_environment

    register()
    get_environment().credits_stream = None
    suites = _mazenamo(args, "10x10_easy,10x10_hard,12x12_medium,12x12_expert,15x15_hard")
    domain = suites[0].domain
    big = domain.parent / "dev_15x15_hard" / "problem_0.pddl"
    if not big.is_file():
        raise BenchError(f"{big}: not found (set --shared to the folder holding benchmarks/)")
    repeat = max(1, args.repeat)
    rows, n_objects, n_facts = _conversion_rows(domain, big, repeat)
    lines = [f"## 1. Conversion and writing, {big.parent.name}/{big.name} (median of {repeat})", "",
             f"objects: {n_objects}, facts: {n_facts}", "", "| operation | median |", "|---|---|"]
    lines += [f"| {name} | {secs * 1000:.2f} ms |" for name, secs in rows]
    lines += ["", "## 2. Engine process memory (Fast Downward not counted)", ""]
    out = subprocess.run([sys.executable, "-c", _MEMORY_PROBE, str(domain), str(big), "40"],
                         capture_output=True, text=True)
    if out.returncode != 0:
        lines.append(f"memory probe failed:\n{out.stderr[-2000:]}")
    else:
        parsed, peak, status, secs = out.stdout.split()
        lines.append(f"peak RSS of a process that parses {big.name} with UP and solves it with llmflax: "
                     f"{parsed} MB after parsing, {peak} MB peak after solving ({status}, {secs} s)")
    lines += ["", f"## 3. pure vs flax (the default engine), first {len(suites[0].problems)} problems per suite", "",
              "| benchmark | timeout | pure SR | pure median s | flax SR | flax median s | flax/pure | flax stages |",
              "|---|---|---|---|---|---|---|---|"]
    per_problem = []
    for suite in suites:
        lines.append(_pure_vs_flax(suite, per_problem))
    table = "\n".join(lines) + "\n"
    print(_write(args, "engine-costs", table, [{"operation": n, "seconds": s} for n, s in rows] + per_problem))
    return 0


def _pure_vs_flax(suite, per_problem: list) -> str:
    times: dict[str, list[float]] = {"pure": [], "flax": []}
    stages = []
    from unified_planning.io import PDDLReader
    from unified_planning.shortcuts import OneshotPlanner

    for path in suite.problems:
        problem = PDDLReader().parse_problem(str(suite.domain), str(path))
        for config in ("pure", "flax"):
            t0 = time.monotonic()
            with OneshotPlanner(name="llmflax", params={"config": config}) as planner:
                r = planner.solve(problem, timeout=suite.timeout)
            secs = time.monotonic() - t0
            solved = r.status.name == "SOLVED_SATISFICING"
            if solved:
                times[config].append(secs)
            per_problem.append({"suite": suite.name, "problem": path.stem, "config": config, "solved": solved,
                                "seconds": round(secs, 3)})
            result = PlanningResult.from_up_metrics(r.metrics or {})
            if config == "flax" and result is not None:
                stages.append(f"{result.stage} " + " ".join(f"{k}={v}" for k, v in result.last_objects().items()))
    med = {c: statistics.median(t) if t else float("nan") for c, t in times.items()}
    ratio = med["flax"] / med["pure"] if times["pure"] and times["flax"] else float("nan")
    n = len(suite.problems)
    return (f"| {suite.name} | {suite.timeout:.0f} s | {len(times['pure'])}/{n} | {med['pure']:.2f} | "
            f"{len(times['flax'])}/{n} | {med['flax']:.2f} | {ratio:.2f} | {'; '.join(stages)} |")


# ----------------------------------------------------------------------------- recovery budget
def _unhelpful(body: dict) -> str:
    """The stand-in model's answer: the first three candidates of the answer schema."""
    items = (((body.get("format") or {}).get("properties") or {}).get("objects") or {}).get("items", {})
    return json.dumps({"objects": items.get("enum", [])[:3]})


def recovery_budget(args) -> int:
    designs = (args.designs or "none,gated,capped,shared").split(",")
    [suite] = _mazenamo(args, "15x15_medium")[:1]
    rows = []
    with StandInLLM("ollama", models=("stand-in",), latency=args.latency, default=_unhelpful) as server:
        planners = {d: LLMFlaxPlanner(config="flax", scorer="gnn", rules="manual", recovery=False if d == "none" else d,
                                      llm={"backend": "ollama", "model": "stand-in", "url": server.url, "timeout": 60})
                    for d in designs}
        for path in suite.problems:
            task = task_from_pddl(suite.domain, path)
            for d in designs:
                rows.append(_recovery_row(planners[d], task, suite, path, d))
    lines = [f"{suite.name}, T = {suite.timeout:.0f} s, stand-in model latency {args.latency:g} s, "
             f"{len(suite.problems)} problems", "",
             "| design | SR | mean time (s, solved) | mean Step 2 time (s) | Step 2 starved (skipped, or out of time "
             "in < 5 s) |", "|---|---|---|---|---|"]
    for d in designs:
        rs = [r for r in rows if r["design"] == d]
        ok = [r for r in rs if r["solved"]]
        mean_t = statistics.mean(r["seconds"] for r in ok) if ok else float("nan")
        starved = sum(1 for r in rs if r["step2_starved"])
        lines.append(f"| {d} | {len(ok) / len(rs):.2f} ({len(ok)}/{len(rs)}) | {mean_t:.2f} | "
                     f"{statistics.mean(r['step2_seconds'] for r in rs):.2f} | {starved}/{len(rs)} |")
    table = "\n".join(lines) + "\n"
    print("\n" + _write(args, "recovery-budget", table, rows))
    return 0


def _recovery_row(planner: LLMFlaxPlanner, task, suite, path: Path, design: str) -> dict:
    t0 = time.monotonic()
    res = planner.solve_task(task, timeout=suite.timeout)
    secs = time.monotonic() - t0
    ok = res.plan is not None and check_plan(task, res.plan).valid
    s2 = [a for a in res.attempts if a.stage == "step2" and a.status != Status.SKIPPED]
    # starved: the loop reached Step 2's turn but Step 2 never ran, or ran out of time in under 5 s
    reached = res.stage not in ("step1", "recovery")
    starved = reached and (not s2 or any(a.status == Status.TIMEOUT and a.seconds < 5.0 for a in s2))
    rec = [a for a in res.attempts if a.stage == "recovery"]
    row = {"problem": path.stem, "design": design, "solved": ok, "seconds": round(secs, 2), "stage": res.stage,
           "step2_seconds": round(sum(a.seconds for a in s2), 2), "step2_starved": starved,
           "recovery": "; ".join(f"{a.status} {a.seconds:.1f}s" for a in rec)}
    print(f"{suite.name} {path.stem} {design}: {'solved' if ok else res.status} in {secs:.1f}s by {res.stage}; "
          f"step2 {row['step2_seconds']:.1f}s; recovery: {row['recovery'] or '-'}", flush=True)
    return row


EXPERIMENTS = {
    "engine-costs": Experiment("conversion and PDDL writing costs, engine memory, pure vs flax side by side",
                               engine_costs),
    "recovery-budget": Experiment("Stage 2's budget designs against a slow stand-in model", recovery_budget),
}

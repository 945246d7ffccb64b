"""The sub-task planners on the same sub-tasks: Fast Downward, Mimir and ``up:fast-downward``.

    .venv/bin/python benchmarks/subtask_planners.py --repeats 3
    .venv/bin/python benchmarks/subtask_planners.py --sets mazenamo/train_8x8 --problems 1 --repeats 1 -v

Sub-tasks are what the loop hands a sub-task planner: pruned tasks.  They come from the
*training* sets only (``<domain>/train*`` under the public benchmarks; a dev set is refused, so
nothing here is tuned on what the paper's tables measure).  For each problem chosen, a known plan
is found first (the LLM-Flax loop with the shipped rules, checked on the full task; not
measured), and the sub-tasks are

* ``oracle``: the plan's objects (with the protected ones: goal objects and constants), the
  smallest set the plan works on;
* ``ring``: the oracle set plus every object sharing an initial fact with one of its members;
* ``full``: the whole task, for the sets named by ``--full-sets`` (the small ones).

Interleaved: for each sub-task, every repeat runs every planner once, the order rotated from one
repeat to the next, so a burst of load on the machine hits all planners alike.  A plan counts
only when :func:`up_llmflax.task.validate.check_plan` accepts it on the sub-task.  The table has,
per sub-task, its objects and each planner's median wall seconds over the repeats (for Fast
Downward and Mimir with the two phases each reports: translator / search, Mimir's parse and
delete-relaxed grounding / search), the status, and the ratios to Fast Downward; then medians
over the sub-tasks every planner solved.  ``-o FILE`` writes every run as a JSON line.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from up_llmflax.planner import LLMFlaxPlanner
from up_llmflax.planners import make_planner
from up_llmflax.results import Status
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.model import Task
from up_llmflax.task.validate import check_plan

log = logging.getLogger("subtask_planners")

REPO = Path(__file__).resolve().parent.parent
DEFAULT_SETS = ("mazenamo/train_8x8", "mazenamo/train_10x10", "sokomindplus/train")
DEFAULT_FULL = ("mazenamo/train_8x8", "sokomindplus/train")
DEFAULT_PLANNERS = ("fast-downward", "mimir", "up:fast-downward")
BASELINE = "fast-downward"


@dataclass(frozen=True)
class SubTask:
    label: str
    task: Task


def shared_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    if os.environ.get("LLMFLAX_SHARED"):
        return Path(os.environ["LLMFLAX_SHARED"])
    for candidate in (Path("shared"), REPO.parent / "shared"):
        if candidate.is_dir():
            return candidate
    raise SystemExit("no public benchmarks found: give --shared or set LLMFLAX_SHARED")


def problems_of(shared: Path, set_name: str, count: int) -> tuple[Path, list[Path]]:
    domain_name, _, folder = set_name.partition("/")
    if not folder.startswith("train"):
        raise SystemExit(f"{set_name}: only training sets (<domain>/train*) are measured here")
    folder_path = shared / "benchmarks" / domain_name / folder
    files = sorted(folder_path.glob("problem_*.pddl"), key=lambda p: int(p.stem.split("_")[-1]))
    if not files:
        raise SystemExit(f"{folder_path}: no problem_*.pddl files")
    return shared / "benchmarks" / domain_name / "domain.pddl", files[:count]


def known_plan(task: Task, timeout: float):
    """A plan of the full task (the loop with the shipped rules), checked on it; None if none came."""
    result = LLMFlaxPlanner(rules="auto").solve_task(task, timeout)
    if result.plan is None or not check_plan(task, result.plan).valid:
        return None
    return result.plan


def sub_tasks(set_name: str, problem: Path, task: Task, plan, full: bool) -> list[SubTask]:
    oracle = {a for step in plan for a in step[1:] if a in task.objects}
    ring = oracle | task.neighbours(oracle | task.protected_objects)
    name = f"{set_name}/{problem.stem}"
    out = [SubTask(f"{name} oracle", task.restrict(oracle, "-oracle")),
           SubTask(f"{name} ring", task.restrict(ring, "-ring"))]
    if full:
        out.append(SubTask(f"{name} full", task))
    return out


def run_one(planner, sub: SubTask, timeout: float, label: str | None = None) -> dict:
    t0 = time.monotonic()
    out = planner.solve(sub.task, timeout)
    seconds = time.monotonic() - t0
    status = str(out.status)
    if out.status == Status.SOLVED:
        status = "ok" if check_plan(sub.task, out.plan).valid else "INVALID"
    return {"subtask": sub.label, "objects": len(sub.task.objects), "planner": label or planner.name, "status": status,
            "seconds": round(seconds, 4), "translate_seconds": out.translate_seconds,
            "search_seconds": out.search_seconds, "ground_operators": out.ground_operators,
            "plan_length": len(out.plan) if out.plan is not None else None}


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def _cell(runs: list[dict]) -> str:
    seconds = _median(r["seconds"] for r in runs)
    phases = (_median(r["translate_seconds"] for r in runs), _median(r["search_seconds"] for r in runs))
    text = f"{seconds:.3f}"
    if phases[0] is not None and phases[1] is not None:
        text += f" ({phases[0]:.3f}/{phases[1]:.3f})"
    return text


def table(rows: list[dict], planners: list[str]) -> str:
    """The per-sub-task table; the ratios are to plain ``fast-downward`` when it ran, else to the
    first planner named."""
    base = BASELINE if BASELINE in planners else planners[0]
    subtasks = list(dict.fromkeys(r["subtask"] for r in rows))
    head = ["sub-task", "objects", *(f"{p} s" for p in planners), "status (each planner)",
            *(f"{p} / {'fd' if base == BASELINE else 'first'}" for p in planners if p != base)]
    lines = [head]
    per_planner: dict[str, list[float]] = {p: [] for p in planners}
    ratios: dict[str, list[float]] = {p: [] for p in planners if p != base}
    for sub in subtasks:
        mine = [r for r in rows if r["subtask"] == sub]
        by = {p: [r for r in mine if r["planner"] == p] for p in planners}
        medians = {p: _median(r["seconds"] for r in by[p]) for p in planners}
        statuses = " ".join("/".join(sorted({r["status"] for r in by[p]})) for p in planners)
        all_ok = all(by[p] and all(r["status"] == "ok" for r in by[p]) for p in planners)
        row = [sub, str(mine[0]["objects"]), *(_cell(by[p]) if by[p] else "-" for p in planners), statuses]
        for p in planners:
            if p == base:
                continue
            if all_ok and medians[base]:
                ratio = medians[p] / medians[base]
                ratios[p].append(ratio)
                row.append(f"{ratio:.2f}")
            else:
                row.append("-")
        if all_ok:
            for p in planners:
                per_planner[p].append(medians[p])
        lines.append(row)
    n = len(per_planner[planners[0]])
    summary = [f"median over the {n} sub-tasks all solved", "",
               *(f"{statistics.median(per_planner[p]):.3f}" if per_planner[p] else "-" for p in planners), "",
               *(f"{statistics.median(ratios[p]):.2f}" if ratios[p] else "-" for p in ratios)]
    lines.append(summary)
    widths = [max(len(line[i]) for line in lines) for i in range(len(head))]
    fmt = [(" | ".join(cell.ljust(w) if i == 0 else cell.rjust(w) for i, (cell, w) in enumerate(zip(line, widths))))
           for line in lines]
    rule = "-+-".join("-" * w for w in widths)
    return "\n".join([fmt[0], rule, *fmt[1:-1], rule, fmt[-1]])


def planner_from_spec(spec: str):
    """``NAME`` or ``NAME@OPTION=VALUE[@...]`` (a value is JSON where it parses, else a string): e.g.
    ``fast-downward@fork_translator=false``, Fast Downward with a fresh Python for its translator."""
    name, *options = spec.split("@")
    kwargs = {}
    for option in options:
        key, sep, value = option.partition("=")
        if not sep:
            raise SystemExit(f"--planners: {spec!r}: expected NAME@OPTION=VALUE")
        try:
            kwargs[key] = json.loads(value)
        except ValueError:
            kwargs[key] = value
    return make_planner(name, **kwargs)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shared", help="the public benchmarks' folder (default: LLMFLAX_SHARED, ./shared or ../shared)")
    ap.add_argument("--sets", default=",".join(DEFAULT_SETS), help="training sets, <domain>/<folder>, comma-separated")
    ap.add_argument("--full-sets", default=",".join(DEFAULT_FULL), help="sets whose full tasks are measured too")
    ap.add_argument("--problems", type=int, default=2, help="problems per set (the first ones by number)")
    ap.add_argument("--repeats", type=int, default=3, help="runs of every planner on every sub-task")
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds per planner call")
    ap.add_argument("--plan-timeout", type=float, default=60.0, help="seconds for finding the known plan")
    ap.add_argument("--planners", default=",".join(DEFAULT_PLANNERS),
                    help="sub-task planners, comma-separated; NAME@OPTION=VALUE sets a planner's option "
                         "(fast-downward@fork_translator=false)")
    ap.add_argument("-o", "--output", help="write every run as a JSON line to this file")
    ap.add_argument("-v", "--verbose", action="store_true", help="progress on standard error")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(message)s")
    logging.getLogger("up_llmflax").setLevel(logging.WARNING)

    shared = shared_dir(args.shared)
    planner_names = [p for p in args.planners.split(",") if p]
    planners = [planner_from_spec(p) for p in planner_names]
    full_sets = {s for s in args.full_sets.split(",") if s}
    subs: list[SubTask] = []
    for set_name in (s for s in args.sets.split(",") if s):
        domain, files = problems_of(shared, set_name, args.problems)
        for problem in files:
            task = task_from_pddl(domain, problem)
            plan = known_plan(task, args.plan_timeout)
            if plan is None:
                log.warning("%s: no known plan within %.0fs; left out", problem, args.plan_timeout)
                continue
            found = sub_tasks(set_name, problem, task, plan, set_name in full_sets)
            log.info("%s: plan of %d steps; sub-tasks of %s objects", problem.name, len(plan),
                     "/".join(str(len(s.task.objects)) for s in found))
            subs.extend(found)

    rows = []
    out_file = open(args.output, "w", encoding="utf-8") if args.output else None
    try:
        for sub in subs:
            for rep in range(args.repeats):
                k = rep % len(planners)
                named = list(zip(planner_names, planners))
                for spec, planner in named[k:] + named[:k]:
                    row = {**run_one(planner, sub, args.timeout, spec), "repeat": rep}
                    rows.append(row)
                    log.info("%-40s %-18s %-10s %.3fs", sub.label, spec, row["status"], row["seconds"])
                    if out_file is not None:
                        out_file.write(json.dumps(row) + "\n")
                        out_file.flush()
    finally:
        if out_file is not None:
            out_file.close()
    print(f"{len(subs)} sub-tasks x {len(planners)} planners x {args.repeats} repeats, timeout {args.timeout:g}s; "
          f"seconds are medians of wall time per call (phases: translate/search)")
    print(table(rows, planner_names))
    return 0


if __name__ == "__main__":
    sys.exit(main())

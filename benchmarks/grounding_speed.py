"""The direct grounding's time (``fd_grounder="direct"``), phase by phase, for one code tree or two.

    .venv/bin/python benchmarks/grounding_speed.py --set mazenamo/train_10x10 --count 5
    .venv/bin/python benchmarks/grounding_speed.py --tree . --tree ../before --problems gen/maze15S \\
        --domain ../shared/benchmarks/mazenamo/domain.pddl --repeats 3

Each measurement runs in a fresh process with one tree's code on ``PYTHONPATH``, which grounds the
full task as the forked grounding child does (the collector frozen and off): the seconds of
``instantiate``, of the mutex groups, of the SAS+ text, then one whole Fast Downward call (our
grounding, then the search: what the loop pays for the task), and the text's digest.  With two
trees, every repeat of every task runs each tree once, the order rotated from one repeat to the
next, so load on the machine hits both alike; the table has per-task medians, the ratio of the
second tree's call to the first's, and whether both wrote the same text (they must, for a change
that only makes the grounding faster).  Problems come from the training sets (``--set``) or from a
folder of generated ones (``--problems``); dev sets are refused.  ``-o FILE`` writes every run as
a JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "benchmarks"))
from subtask_planners import problems_of, shared_dir  # noqa: E402

#: what one measurement runs (in the tree given by PYTHONPATH): prints one JSON line
_MEASURE = r"""
import gc, hashlib, json, sys, tempfile, time
from up_llmflax.planners.fast_downward import FastDownward
from up_llmflax.planners.mutexes import lifted_groups
from up_llmflax.planners.sas import sas_task
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.instantiate import instantiate
task = task_from_pddl(sys.argv[1], sys.argv[2])
timeout = float(sys.argv[3])
gc.freeze(); gc.disable()
t0 = time.monotonic(); g = instantiate(task)
t1 = time.monotonic(); lifted = lifted_groups(task, g, tempfile.mkdtemp())
t2 = time.monotonic(); sas = sas_task(task, g, lifted)
t3 = time.monotonic()
digest = hashlib.sha256((sas.text or "unsolvable").encode()).hexdigest()[:16]
del g, lifted, sas
gc.enable()
out = FastDownward(grounder="direct").solve(task, timeout)
import up_llmflax
print(json.dumps({"code": up_llmflax.__file__, "instantiate": t1 - t0, "mutexes": t2 - t1, "sas": t3 - t2,
                  "call": out.seconds, "translate": out.translate_seconds, "search": out.search_seconds,
                  "status": str(out.status), "operators": out.ground_operators, "digest": digest}))
"""


def measure(tree: Path, domain: Path, problem: Path, timeout: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree.resolve()))
    # run in the tree: ``python -c`` puts its working folder first on the path, before PYTHONPATH
    run = subprocess.run([sys.executable, "-c", _MEASURE, str(domain.resolve()), str(problem.resolve()), str(timeout)],
                         env=env, cwd=tree, capture_output=True, text=True, timeout=timeout * 4 + 120)
    if run.returncode != 0:
        raise SystemExit(f"{tree}: measuring {problem} failed:\n{run.stderr[-2000:]}")
    row = json.loads(run.stdout.strip().splitlines()[-1])
    if not Path(row["code"]).resolve().is_relative_to(tree.resolve()):
        raise SystemExit(f"{tree}: the measurement imported {row['code']}, not this tree's code")
    return row


def _median(runs: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in runs)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tree", action="append", type=Path, help="a checkout whose code is measured (once or twice)")
    ap.add_argument("--set", action="append", default=[], help="a training set, <domain>/train*")
    ap.add_argument("--count", type=int, default=3, help="problems per training set")
    ap.add_argument("--problems", action="append", type=Path, default=[], help="a folder of generated problems")
    ap.add_argument("--domain", type=Path, help="the domain of --problems")
    ap.add_argument("--shared", help="the public benchmarks' folder")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--timeout", type=float, default=120.0, help="the whole call's time limit")
    ap.add_argument("-o", "--output", type=Path, help="every run as a JSON line")
    args = ap.parse_args(argv)
    trees = args.tree or [REPO]
    if len(trees) > 2:
        ap.error("at most two --tree")
    cases: list[tuple[str, Path, Path]] = []
    for name in args.set:
        domain, files = problems_of(shared_dir(args.shared), name, args.count)
        cases += [(f"{name}/{f.stem}", domain, f) for f in files]
    for folder in args.problems:
        if folder.name.startswith("dev"):
            ap.error(f"{folder}: dev sets are not measured here")
        if args.domain is None:
            ap.error("--problems needs --domain")
        files = sorted(folder.glob("problem_*.pddl"), key=lambda p: int(p.stem.split("_")[-1]))
        cases += [(f"{folder.name}/{f.stem}", args.domain, f) for f in files]
    if not cases:
        ap.error("no problems: give --set or --problems")
    sink = args.output.open("w") if args.output else None
    head = ["task", "operators"] + [f"{t} {k}" for t in map(str, trees) for k in ("ground", "call")]
    if len(trees) == 2:
        head += ["call ratio", "same text"]
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    ratios = []
    for label, domain, problem in cases:
        runs: dict[int, list[dict]] = {i: [] for i in range(len(trees))}
        for r in range(args.repeats):
            for k in range(len(trees)):
                i = (k + r) % len(trees)
                row = measure(trees[i], domain, problem, args.timeout)
                runs[i].append(row)
                if sink:
                    sink.write(json.dumps({"task": label, "tree": str(trees[i]), "repeat": r, **row}) + "\n")
        cells = [label, str(runs[0][0]["operators"])]
        for i in range(len(trees)):
            ground = _median(runs[i], "instantiate") + _median(runs[i], "mutexes") + _median(runs[i], "sas")
            cells += [f"{ground:.2f}", f"{_median(runs[i], 'call'):.2f}"]
        if len(trees) == 2:
            ratio = _median(runs[1], "call") / max(_median(runs[0], "call"), 1e-9)
            ratios.append(ratio)
            cells += [f"{ratio:.2f}", "yes" if {r["digest"] for rs in runs.values() for r in rs} == {runs[0][0]["digest"]}
                      else "NO"]
        print("| " + " | ".join(cells) + " |", flush=True)
    if ratios:
        print(f"\nmedian call ratio (second tree / first): {statistics.median(ratios):.2f} over {len(ratios)} tasks")
    if sink:
        sink.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

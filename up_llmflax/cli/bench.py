"""``llmflax bench`` and ``llmflax plot``: configurations × problem suites, one process per run.

    llmflax bench --preset mazenamo-paper --configs pure-fd,ploi,flax-manual,llm-flax [--plot]
    llmflax bench --domain D.pddl --problems DIR [--problems DIR2] --configs pure-fd,flax-manual --timeout 10
    llmflax bench --experiment engine-costs | recovery-budget   # the named experiments
    llmflax bench --list                      # configurations, presets, experiments, installed UP planners

Writes into ``-o/--output`` (default ``bench-results/<preset or folder>`` under the current
folder): ``rows.jsonl`` (appended as runs finish; a second start resumes), ``rows.csv``,
``results.json`` (rows and per-task summaries), ``tables.md`` (Table main, Table baselines,
detail) and, with ``--plot``, the PNG figures.  The public benchmarks are read from ``--shared``
(default: ``LLMFLAX_SHARED``, else ``./shared`` or ``../shared`` beside the current folder).
Exit codes: 0 done, 1 bad input, 130 interrupted (finished rows are kept).
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import os
import platform
import shlex
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

from ..bench.aggregate import report, summarize
from ..bench.configs import CONFIGS, ConfigOptions, load_config_file, resolve
from ..bench.experiments import EXPERIMENTS
from ..bench.plots import pipeline_trace, result_plots
from ..bench.runner import DEFAULT_GRACE, FIELDS, Results, make_jobs, row_key, run_all, usable_cpus
from ..bench.suites import PRESETS, Suite, directory_suite, preset_suites
from ..errors import BenchError
from ..planners import installed_oneshot_planners
from .common import EXIT_OK, add_llm_options, add_output, add_verbose, llm_spec

log = logging.getLogger("llmflax.bench")


def default_shared() -> Path:
    """``LLMFLAX_SHARED``, else ``./shared`` or ``../shared`` (whichever holds ``benchmarks/``)."""
    if os.environ.get("LLMFLAX_SHARED"):
        return Path(os.environ["LLMFLAX_SHARED"])
    for candidate in (Path("shared"), Path("..") / "shared"):
        if (candidate / "benchmarks").is_dir():
            return candidate.resolve()
    return Path("..") / "shared"


def add_parser(sub) -> None:
    ap = sub.add_parser("bench", help="benchmarks: configurations x problem suites, the paper's tables",
                        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = ap.add_argument_group("problems")
    src.add_argument("--preset", choices=sorted(PRESETS), help="named suites with the paper's timeouts")
    src.add_argument("--suites", help="only these suites of the preset, comma-separated (e.g. 10x10_hard,15x15_medium)")
    src.add_argument("--domain", type=Path, help="domain file for --problems")
    src.add_argument("--problems", type=Path, action="append", default=[], help="a folder of problem files")
    src.add_argument("--limit", type=int, help="first N problems of each suite")
    src.add_argument("--shared", type=Path, default=None,
                     help="folder holding benchmarks/ (default: LLMFLAX_SHARED, else ./shared or ../shared)")
    src.add_argument("--experiment", metavar="|".join(EXPERIMENTS),
                     help="a named experiment instead of configurations x suites (see --list)")
    run = ap.add_argument_group("runs")
    run.add_argument("--configs", help=f"comma-separated; named: {', '.join(CONFIGS.names())}, up:<engine>; "
                     "default: pure-fd,ploi,flax-manual (+ llm-flax when the preset has LLM rules)")
    run.add_argument("--config-file", type=Path, help="JSON file defining more configurations")
    run.add_argument("--timeout", type=float, help="seconds per problem (default: the preset's; 30 for --problems)")
    run.add_argument("--workers", type=int, default=1, help="parallel runs on this machine (at most the cores)")
    run.add_argument("--pin", action="store_true", help="bind worker slot i to CPU i")
    run.add_argument("--scheduler", help="run on a Dask cluster at this address (tcp://host:8786) instead")
    run.add_argument("--grace", type=float, default=DEFAULT_GRACE,
                     help=f"seconds past the timeout before a run is killed (default {DEFAULT_GRACE:g})")
    run.add_argument("--seed", type=int, default=0)

    run.add_argument("--report-only", action="store_true", help="no runs: rebuild tables (and plots) from --out")
    run.add_argument("--rerun", default="", metavar="STATUS,...",
                     help="run again the jobs whose last row has one of these statuses (e.g. error,hard-limit)")
    ap.add_argument("--llm-rules", help="rule artifact of llm-flax & co: a tag (paper-gemma3-12b) or a path")
    add_llm_options(ap)
    add_output(ap, "output folder (default bench-results/<preset or folder>)", old=("--out",))
    exp = ap.add_argument_group("experiments (--experiment)")
    exp.add_argument("--repeat", type=int, default=5, help="engine-costs: repetitions of each timing (median)")
    exp.add_argument("--latency", type=float, default=8.0, help="recovery-budget: seconds the stand-in model takes")
    exp.add_argument("--designs", help="recovery-budget: designs to compare (default none,gated,capped,shared)")
    out = ap.add_argument_group("output")
    out.add_argument("--plot", action="store_true", help="also write the PNG figures")
    out.add_argument("--trace-problem", type=Path,
                     help="MazeNamo problem of the pipeline figure (default with --plot: the first of 10x10_hard)")
    out.add_argument("--no-progress", action="store_true")
    out.add_argument("--list", action="store_true", help="list configurations, presets, experiments and UP "
                                                          "planners, then exit")
    add_verbose(ap)
    ap.set_defaults(func=cmd_bench)
    _add_plot_parser(sub)


def _suites(args) -> tuple[list[Suite], str, str | None]:
    """(suites, benchmark name, default LLM rules)."""
    if args.preset and args.problems:
        raise BenchError("give --preset or --problems, not both")
    if args.preset:
        suites = preset_suites(args.preset, args.shared, args.suites.split(",") if args.suites else None, args.limit)
        if args.timeout:
            suites = [Suite(s.name, s.label, s.domain, s.problems, args.timeout, s.group, s.level) for s in suites]
        preset = PRESETS[args.preset]
        return suites, preset.benchmark, preset.llm_rules
    if not args.problems:
        raise BenchError("nothing to run: give --preset NAME or --domain D.pddl --problems DIR")
    if not args.domain:
        raise BenchError("--problems needs --domain D.pddl")
    suites = [directory_suite(args.domain, d, args.timeout or 30.0, args.limit) for d in args.problems]
    return suites, args.domain.parent.name or "problems", None


def _write_outputs(folder: Path, rows: list[dict], order: Sequence[str], header: str) -> str:
    with open(folder / "rows.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS, extrasaction="ignore")
        w.writeheader()
        # a dict column (stage_costs) goes in as JSON, not as Python's repr
        w.writerows({k: json.dumps(v) if isinstance(v, dict) else v for k, v in r.items()} for r in rows)
    (folder / "results.json").write_text(json.dumps(
        {"rows": rows, "summaries": [s.to_json() for s in summarize(rows)]}, indent=1, default=str))
    text = report(rows, order, header)
    (folder / "tables.md").write_text(text)
    return text


def _record_command(folder: Path, argv: Sequence[str]) -> str:
    """Append this invocation to ``commands.jsonl``; its run id goes into every row it writes."""
    run_id = f"{datetime.now(UTC):%Y%m%dT%H%M%S}-{os.getpid()}"
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "commands.jsonl", "a") as f:
        f.write(json.dumps({"run": run_id, "command": "llmflax bench " + shlex.join(argv),
                            "started": datetime.now(UTC).isoformat(timespec="seconds")}) + "\n")
    return run_id


def _commands(folder: Path, rows: Sequence[dict]) -> list[str]:
    """The commands whose runs wrote ``rows`` (from ``commands.jsonl``), oldest first."""
    used = {r.get("run") for r in rows}
    path = folder / "commands.jsonl"
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            entry = json.loads(line)
        except ValueError:
            continue
        if entry.get("run") in used:
            n = sum(1 for r in rows if r.get("run") == entry["run"])
            out.append(f"`{entry['command']}` ({entry['started']}: {n} of these rows)")
    return out


def _header(args, argv: Sequence[str], suites: list[Suite], configs: Sequence[str], folder: Path,
            rows: Sequence[dict], reruns: int) -> str:
    cpus = len(usable_cpus())
    where = f"Dask cluster ({args.scheduler})" if args.scheduler else (
        f"{args.workers} worker(s){' pinned' if args.pin else ''} on {cpus} CPU(s)")
    timeouts = ", ".join(f"{s.label} {s.timeout:g} s" for s in suites)
    made = _commands(folder, rows)
    made_by = ("Rows written by:\n\n" + "\n".join(f"* {c}" for c in made) + "\n\n") if made else ""
    return (f"# Benchmark results\n\n`llmflax bench {shlex.join(argv)}`\n\n{made_by}"
            f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC, Python {platform.python_version()}, {where}. "
            f"Configurations: {', '.join(configs)}. Timeouts: {timeouts}. SR counts valid plans (checked by "
            "unified-planning's validator) within the timeout; times are means over solved problems. "
            f"Reruns (--rerun of error or hard-limit rows): {reruns}.\n")


def cmd_bench(args: argparse.Namespace) -> int:
    argv = getattr(args, "argv", [])
    if args.list:
        print("configurations:", ", ".join(CONFIGS.names()), "+ up:<engine>")
        print("UP OneshotPlanners installed:", ", ".join(installed_oneshot_planners()))
        for p in PRESETS.values():
            print(f"preset {p.name}: {p.description}")
        for name, exp in EXPERIMENTS.items():
            print(f"experiment {name}: {exp.description}")
        return EXIT_OK
    args.shared = args.shared or default_shared()
    if args.experiment:
        if args.experiment not in EXPERIMENTS:
            raise BenchError(f"unknown experiment {args.experiment!r}; choose from {', '.join(EXPERIMENTS)}")
        return EXPERIMENTS[args.experiment].run(args)
    if args.workers < 1:
        raise BenchError(f"--workers must be at least 1, got {args.workers}")
    suites, benchmark, default_rules = _suites(args)
    names = [c for c in (args.configs or "").split(",") if c] or (
        ["pure-fd", "ploi", "flax-manual"] + (["llm-flax"] if (args.llm_rules or default_rules) else []))
    options = ConfigOptions(args.llm_rules or default_rules, llm_spec(args),
                            load_config_file(args.config_file) if args.config_file else {})
    specs = [resolve(n, options) for n in names]
    folder = args.output or Path("bench-results") / (args.preset or suites[0].name)
    folder = Path(folder)
    jobs = make_jobs(specs, suites, benchmark, args.seed)
    if args.report_only:
        results = Results(folder, writer=False)
        rows = results.latest_named(jobs)  # whatever code made them: the provenance section says which
        if not rows:
            raise BenchError(f"{folder / 'rows.jsonl'}: no rows for these configurations and suites")
    else:
        if args.grace < 0:
            raise BenchError(f"--grace must be at least 0, got {args.grace:g}")
        log.info("%d runs (%d configurations × %d problems) into %s", len(jobs), len(specs),
                 sum(len(s.problems) for s in suites), folder)
        with Results(folder) as results:
            run_id = _record_command(folder, argv)
            rows = run_all(jobs, results, workers=args.workers, scheduler=args.scheduler, grace=args.grace,
                           pin=args.pin, progress=not args.no_progress,
                           rerun=[s for s in args.rerun.split(",") if s], run_id=run_id)
    reruns = results.reruns(row_key(r) for r in rows)
    text = _write_outputs(folder, rows, names, _header(args, argv, suites, names, folder, rows, reruns))
    print(text)
    if args.plot:
        _plots(args, rows, suites, specs, folder)
    return EXIT_OK


def _plots(args, rows, suites, specs, folder: Path) -> None:
    paths = result_plots(rows, folder)
    trace = args.trace_problem or next((s.problems[0] for s in suites if s.name == "10x10_hard"), None)
    if trace is not None:
        spec = next((s for s in reversed(specs) if s.engine == "llmflax" and s.params.get("config") != "pure"), None)
        if spec is not None:
            timeout = next((s.timeout for s in suites if trace in s.problems), args.timeout or 10.0)
            paths.append(pipeline_trace(suites[0].domain, trace, spec.params, timeout,
                                        folder / f"pipeline_{trace.parent.name}_{trace.stem}.png"))
    for p in paths:
        print(f"wrote {p}")


PLOT_USAGE = """figures without running anything:

    llmflax plot results DIR                   # sr_heatmap, sr_vs_difficulty, time_distributions from DIR/rows.jsonl
    llmflax plot trace DOMAIN PROBLEM [--config flax-manual] [--llm-rules TAG] [--timeout 10] [-o trace.png]
"""


def _add_plot_parser(sub) -> None:
    ap = sub.add_parser("plot", help="figures of a bench folder, or the pipeline trace of one problem",
                        description=PLOT_USAGE, formatter_class=argparse.RawDescriptionHelpFormatter)
    psub = ap.add_subparsers(dest="what", required=True, parser_class=type(ap))
    res = psub.add_parser("results", help="figures from a bench output folder")
    res.add_argument("folder", type=Path)
    add_verbose(res)
    tr = psub.add_parser("trace", help="solve one MazeNamo problem and draw what each stage kept")
    tr.add_argument("domain", type=Path)
    tr.add_argument("problem", type=Path)
    tr.add_argument("--config", default="flax-manual", help="a named llmflax configuration of llmflax bench")
    tr.add_argument("--llm-rules")
    tr.add_argument("--timeout", type=float, default=10.0)
    add_output(tr, "the PNG to write (default pipeline_PROBLEM.png)", old=("--out",))
    add_verbose(tr)
    ap.set_defaults(func=cmd_plot)


def cmd_plot(args: argparse.Namespace) -> int:
    """The result figures of a results folder, or the pipeline trace of one problem."""
    if args.what == "results":
        results = Results(args.folder, writer=False) if (args.folder / "rows.jsonl").is_file() else None
        if results is None or not results.latest():
            raise BenchError(f"{args.folder}: no rows.jsonl with results in it")
        paths = result_plots(results.latest(), args.folder)
    else:
        spec = resolve(args.config, ConfigOptions(llm_rules=args.llm_rules))
        if spec.engine != "llmflax":
            raise BenchError(f"the trace draws the llmflax loop; {args.config!r} runs {spec.engine}")
        for f in (args.domain, args.problem):
            if not f.is_file():
                raise BenchError(f"{f}: no such file")
        out = Path(args.output) if args.output else Path(f"pipeline_{args.problem.stem}.png")
        paths = [pipeline_trace(args.domain, args.problem, spec.params, args.timeout, out)]
    for p in paths:
        print(f"wrote {p}")
    return EXIT_OK

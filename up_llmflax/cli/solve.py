"""``llmflax solve DOMAIN PROBLEM``: plan for PDDL files; the plan on stdout or in ``-o FILE``."""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from pathlib import Path

import scorers

from ..errors import ConfigError
from ..loop import CONFIGS
from ..planner import DEFAULTS, LLMFlaxPlanner
from ..planners import PLANNERS
from ..recovery import RECOVERY
from ..results import Status
from ..task.from_pddl import task_from_pddl
from .common import (EXIT_NO_RESULT, EXIT_OK, EXIT_UNSOLVABLE, add_llm_options, add_output, add_verbose, key_value,
                     llm_spec)

log = logging.getLogger("llmflax")


def add_parser(sub) -> None:
    s = sub.add_parser("solve", help="plan for a PDDL domain and problem",
                       description="Plan for a PDDL domain and problem with the Flax loop. The plan goes to "
                                   "standard output, one (action arg ...) per line, or to -o FILE.")
    s.add_argument("domain")
    s.add_argument("problem")
    s.add_argument("--timeout", type=float, default=DEFAULTS["timeout"],
                   help=f"wall-clock seconds, parsing included (default {DEFAULTS['timeout']:g}, as the engine's)")
    s.add_argument("--config", choices=CONFIGS, default="flax")
    s.add_argument("--rules", default="auto",
                   help="auto (the best shipped artifact, else rules analysed from the domain's actions), none, "
                        "a shipped tag (manual) or a rule file")
    s.add_argument("--scorer", default="auto", metavar="auto|" + "|".join(scorers.SCORERS.names()),
                   help="auto: the GNN shipped for the domain, else relaxed (llm under --config full)")
    s.add_argument("--scorer-model", help="a GNN model file (from llmflax train-gnn)")
    s.add_argument("--planner", default=DEFAULTS["planner"], metavar="|".join(PLANNERS.names()),
                   help="the sub-task planner (default fast-downward)")
    s.add_argument("--fd-alias", default=DEFAULTS["fd_alias"], help=f"Fast Downward alias (default {DEFAULTS['fd_alias']})")
    s.add_argument("--parallel", type=int, choices=(1, 2), default=DEFAULTS["parallel"],
                   help="2: plain Fast Downward on the full task beside the loop, on a second core; the first "
                        "valid plan wins (default 1)")
    s.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="any other engine parameter (README's table), e.g. full_task_factor=3 or "
                        "partial_rings=false; VALUE read as JSON, else as text; repeatable")
    s.add_argument("--recovery", default=None, metavar="off|" + "|".join(RECOVERY.names()),
                   help="Stage 2 LLM recovery after a Step 1 timeout (default: gated under --config full, else off)")
    add_llm_options(s)
    add_output(s, "write the plan here instead of standard output", old=("--plan-file",))
    add_verbose(s)
    s.set_defaults(func=cmd_solve)


def _check_output(path: str | None) -> None:
    """Refuse a plan file that cannot be written before any time is spent on solving."""
    if not path:
        return
    target = Path(path)
    if target.is_dir():
        raise ConfigError(f"--output {path}: is a directory; give a file name")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(f"--output {path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (target.exists() and not os.access(target, os.W_OK)):
        raise ConfigError(f"--output {path}: not writable")


def process_seconds() -> float | None:
    """Seconds since this process started (interpreter start-up included), where the OS says."""
    try:
        with open("/proc/self/stat") as f:
            start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as f:
            uptime = float(f.read().split()[0])
        return uptime - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def cmd_solve(args: argparse.Namespace) -> int:
    start = time.monotonic()
    _check_output(args.output)
    params = {"config": args.config, "rules": args.rules, "scorer": args.scorer, "fd_alias": args.fd_alias,
              "scorer_model": args.scorer_model, "planner": args.planner, "parallel": args.parallel}
    if args.recovery is not None:
        params["recovery"] = False if args.recovery == "off" else args.recovery
    if args.llm_backend or args.llm_model or args.llm_url:
        params["llm"] = llm_spec(args)
    for key, value in (key_value(p, ConfigError) for p in args.param):
        if key in params:
            raise ConfigError(f"--param {key}: has its own option, --{key.replace('_', '-')}")
        params[key] = value
    planner = LLMFlaxPlanner(**params)
    task = task_from_pddl(args.domain, args.problem)
    log.info("parsed %s: %d objects, %d facts in %.2fs", args.problem, len(task.objects), len(task.init),
             time.monotonic() - start)
    result = planner.solve_task(task, args.timeout, start)
    since = process_seconds()
    log.info("%s after %.2fs%s", result.message, result.seconds,
             f" ({since:.2f}s since the command started)" if since is not None else "")
    if result.plan is None:
        print(f"; no plan: {result.status}: {result.message}", file=sys.stderr)
        return EXIT_UNSOLVABLE if result.status == Status.UNSOLVABLE_PROVEN else EXIT_NO_RESULT
    text = "\n".join("(" + " ".join(step) + ")" for step in result.plan) + "\n"
    if result.plan_cost is not None:  # Fast Downward's plan-file convention
        text += f"; cost = {result.plan_cost:g}\n"
    if args.output:
        try:
            Path(args.output).write_text(text)
        except OSError as exc:  # never lose a found plan
            sys.stdout.write(text)
            print(f"; cannot write {args.output} ({exc.strerror}): the plan is on standard output", file=sys.stderr)
            return EXIT_OK
        print(f"; plan of {len(result.plan)} steps written to {args.output} "
              f"(stage {result.stage}, {result.seconds:.2f}s)", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return EXIT_OK

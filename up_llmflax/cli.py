"""Command line: ``llmflax solve``, ``llmflax validate-rules``, ``llmflax import-flax-rules``.

``tools/`` holds thin scripts that call these entry points.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from scorers.base import ScorerError

from .errors import LLMFlaxError

log = logging.getLogger("llmflax")


def setup_logging(verbosity: int) -> None:
    """The command-line tools' logging: warnings by default, -v info, -vv debug, on stderr."""
    level = logging.WARNING if verbosity <= 0 else logging.INFO if verbosity == 1 else logging.DEBUG
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)-7s %(name)s: %(message)s",
                        datefmt="%H:%M:%S", stream=sys.stderr)


def _domain_predicates(domain: str) -> tuple[str, dict[str, int]]:
    """Name and predicate arities of a PDDL domain file (no problem file needed)."""
    from .from_pddl import domain_signature

    name, sig = domain_signature(domain)
    return name, {p: len(types) for p, types in sig.items()}


# ---------------------------------------------------------------------------- solve
def cmd_solve(args) -> int:
    from .from_pddl import task_from_pddl
    from .planner import LLMFlaxPlanner

    start = time.monotonic()
    params = {"config": args.config, "rules": args.rules, "scorer": args.scorer, "fd_alias": args.fd_alias,
              "scorer_model": args.scorer_model}
    if args.recovery is not None:
        params["recovery"] = False if args.recovery == "off" else args.recovery
    if args.llm_backend or args.llm_model or args.llm_url:
        params["llm"] = {k: v for k, v in (("backend", args.llm_backend or "ollama"), ("model", args.llm_model),
                                           ("url", args.llm_url)) if v}
    planner = LLMFlaxPlanner(**params)
    task = task_from_pddl(args.domain, args.problem)
    log.info("parsed %s: %d objects, %d facts in %.2fs", args.problem, len(task.objects), len(task.init),
             time.monotonic() - start)
    result = planner.solve_task(task, args.timeout, start)
    log.info("%s after %.2fs", result.message, result.seconds)
    if result.plan is None:
        print(f"; no plan: {result.status}: {result.message}", file=sys.stderr)
        return 2 if result.status != "unsolvable_proven" else 3
    text = "\n".join("(" + " ".join(step) + ")" for step in result.plan) + "\n"
    if args.plan_file:
        Path(args.plan_file).write_text(text)
        print(f"; plan of {len(result.plan)} steps written to {args.plan_file} "
              f"(stage {result.stage}, {result.seconds:.2f}s)", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


# ---------------------------------------------------------------------------- validate-rules
def cmd_validate(args) -> int:
    from .rules import RuleError, load_rules
    from .task import predicates_fingerprint

    preds = fingerprint = None
    if args.domain:
        _, preds = _domain_predicates(args.domain)
        fingerprint = predicates_fingerprint(preds.items())
    failed = 0
    for f in args.files:
        try:
            rs = load_rules(f, preds, fingerprint if _is_artifact(f) else None)
        except RuleError as exc:
            failed += 1
            print(f"FAIL {exc}")
            continue
        n_relax = sum(len(level) for level in rs.relaxation)
        checked = "against the domain" if preds is not None else (
            "against the header's predicates" if rs.predicates else "format only (give --domain)")
        print(f"ok   {f}: {n_relax} relaxation rule(s) in {len(rs.relaxation)} level(s), "
              f"{len(rs.complementary)} complementary rule(s); checked {checked}")
        if args.explain_rules or args.explain:
            for level in rs.relaxation:
                for r in level:
                    print(f"       {r.name}: {r.describe()}")
            for r in rs.complementary:
                print(f"       {r.predicate}: {r.describe()}")
        if args.explain:
            if not args.domain:
                print("       (give --domain to have the rules critiqued against the domain's actions)")
            else:
                from rulegen.analytic import critique

                findings = critique(rs, args.domain)
                for line in findings:
                    print(f"  note {line}")
                if not findings:
                    print("       the action analysis finds nothing unsafe or pointless")
    return 1 if failed else 0


def _is_artifact(path: str) -> bool:
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and "format" in data


# ---------------------------------------------------------------------------- import-flax-rules
def cmd_import(args) -> int:
    from .rules import artifact_from_flax, save_artifact

    name, preds = _domain_predicates(args.domain)
    rules = artifact_from_flax(args.relaxation, args.complementary, domain_name=name, predicates=preds,
                               author=args.author, method=args.method, source=args.source or "",
                               notes=args.notes or "", drop_unknown=args.drop_unknown,
                               renames=dict(r.split("=", 1) for r in args.rename))
    save_artifact(rules, args.output)
    print(f"wrote {args.output}: {sum(map(len, rules.relaxation))} relaxation rule(s), "
          f"{len(rules.complementary)} complementary rule(s) for domain '{name}'")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .loop import CONFIGS

    parser = argparse.ArgumentParser(prog="llmflax", description="LLM-Flax object-pruning planner")
    sub = parser.add_subparsers(dest="command", required=True)

    s = sub.add_parser("solve", help="plan for a PDDL domain and problem")
    s.add_argument("domain")
    s.add_argument("problem")
    s.add_argument("--timeout", type=float, default=60.0, help="wall-clock seconds (default 60)")
    s.add_argument("--config", choices=CONFIGS, default="flax")
    s.add_argument("--rules", default="auto",
                   help="auto (best shipped artifact), none, a shipped tag (manual) or a rule file")
    s.add_argument("--scorer", default="auto",
                   help="auto (the GNN shipped for the domain, else uniform), gnn or uniform")
    s.add_argument("--scorer-model", help="a GNN model file (from tools/train_gnn)")
    s.add_argument("--fd-alias", default="lama-first")
    s.add_argument("--recovery", choices=["off", "gated", "capped", "shared"], default=None,
                   help="Stage 2 LLM recovery after a Step 1 timeout (default: on, gated, for --config full)")
    s.add_argument("--llm-backend", choices=["ollama", "openai", "llama-cpp"], default=None,
                   help="LLM for recovery and --scorer llm (default ollama)")
    s.add_argument("--llm-model", help="model name, or .gguf path for llama-cpp")
    s.add_argument("--llm-url", help="LLM server address")
    s.add_argument("--plan-file", help="write the plan here instead of standard output")
    s.add_argument("-v", "--verbose", action="count", default=0, help="-v: stages and timings; -vv: debug")
    s.set_defaults(func=cmd_solve)

    v = sub.add_parser("validate-rules", help="check rule files (artifacts or plain Flax JSON)")
    v.add_argument("files", nargs="+")
    v.add_argument("--domain", help="also check predicate names and arities against this domain")
    v.add_argument("--explain-rules", action="store_true", help="print each rule in words")
    v.add_argument("--explain", action="store_true",
                   help="print each rule in words and, with --domain, what an analysis of the domain's actions "
                        "considers unsafe or pointless (findings are notes: they do not fail the check)")
    v.add_argument("-v", "--verbose", action="count", default=0)
    v.set_defaults(func=cmd_validate)

    i = sub.add_parser("import-flax-rules", help="bundle plain Flax rule files into a versioned artifact")
    i.add_argument("domain")
    i.add_argument("--relaxation", nargs="*", default=[], help="relaxation files, least aggressive first")
    i.add_argument("--complementary")
    i.add_argument("-o", "--output", required=True)
    i.add_argument("--author", required=True)
    i.add_argument("--method", default="manual")
    i.add_argument("--source")
    i.add_argument("--notes")
    i.add_argument("--drop-unknown", action="store_true", help="drop rules naming predicates the domain lacks")
    i.add_argument("--rename", action="append", default=[], metavar="OLD=NEW",
                   help="read predicate OLD of the files as the domain's NEW (recorded in the notes)")
    i.add_argument("-v", "--verbose", action="count", default=0)
    i.set_defaults(func=cmd_import)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    try:
        return args.func(args)
    except (LLMFlaxError, ScorerError) as exc:
        print(f"llmflax: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

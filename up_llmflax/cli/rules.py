"""``llmflax rules validate|import|generate|tune``: rule files, from checking them to making them.

``rules validate`` checks each FILE (artifact or plain Flax JSON), with ``--domain`` against that
domain's predicates and fingerprint.  ``--format text`` (the default) prints ``ok``/``FAIL`` lines;
``--format json`` prints one JSON document on stdout for CI (:data:`VALIDATE_JSON`, and
``docs/RULES_IN_CI.md``).  Exit codes: 0 every file valid, 1 some file invalid or unreadable (or a
``--domain`` that cannot be read), 64 usage error.

``rules generate`` (Stage 1) writes the artifact (``llm-<model>.json`` or ``analytic.json`` in
DIR, or FILE.json), for the LLM source its generation report as JSON and Markdown next to it, and
prints the rules in words.  Exit codes: 0 artifact written, 1 bad input, 2 no valid rules (the
report says why), 3 the model could not be reached.
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import sys
import time
from pathlib import Path

import scorers
from rulegen import RULE_SOURCES
from rulegen.analytic import critique
from rulegen.tune import resolve_rules, sample_problems, structure_groups, tune

from ..errors import (GenerationFailed, LLMError, LLMFlaxError, LLMMissingExtra, LLMModelNotFound, LLMUnavailable,
                      PDDLParseError, RuleError, TuneError)
from ..llm import make_backend
from ..planner import LLMFlaxPlanner
from ..rules import RuleIssue, artifact_from_flax, load_rules, save_artifact
from ..rules.describe import describe_complementary, describe_relaxation
from ..task import predicates_fingerprint
from ..task.from_pddl import domain_arities, domain_signature, task_from_pddl
from ..llm import DEFAULT_BACKEND
from .common import (EXIT_ERROR, EXIT_NO_RESULT, EXIT_OK, EXIT_UNREACHABLE, Parser, add_llm_options,
                     add_output, add_verbose)

log = logging.getLogger("llmflax.rules")

PROG = "llmflax rules generate"

GENERATE_EXAMPLES = """examples:
  llmflax rules generate domain.pddl                              # Ollama on its usual address, model gemma3:12b
  llmflax rules generate domain.pddl --llm-model qwen2.5:14b --llm-url http://gpu-box:11434
  llmflax rules generate domain.pddl --llm-backend openai --llm-url http://localhost:8000/v1 --llm-model NAME
  llmflax rules generate domain.pddl --llm-backend llama-cpp      # embedded Gemma 3 270M, no server (weak model)
  llmflax rules generate domain.pddl --source analytic            # no model: rules from an analysis of the actions
"""


def add_parser(sub) -> None:
    r = sub.add_parser("rules", help="validate, import, generate or tune rule files")
    rsub = r.add_subparsers(dest="rules_command", required=True, metavar="validate|import|generate|tune",
                            parser_class=Parser)
    _add_validate(rsub)
    _add_import(rsub)
    add_generate_parser(rsub)
    add_tune_parser(rsub)


# ----------------------------------------------------------------------------- validate
VALIDATE_JSON = """--format json prints one JSON document on stdout (version 1):
  {"version": 1, "ok": BOOL, "domain": PATH or null,
   "files":    [{"file": PATH, "ok": BOOL, "relaxation_rules": N, "levels": N,
                 "complementary_rules": N, "checked": "domain"|"header"|"format", "problems": N}, ...],
   "problems": [{"file": PATH, "rule": NAME or null, "field": WHERE or null,
                 "kind": KIND, "message": LINE}, ...]}
  one "files" entry per FILE in the order given (counts and "checked" are null for an invalid file);
  one "problems" entry per problem found; "message" is the line the text format prints, "field"
  where in the file it is (relaxation[0].rule0.precond.onground, domain.predicates_fingerprint),
  "kind" one of unreadable, not-json, format, unknown-predicate, duplicate, fingerprint (domain: the
  --domain file cannot be read; then "files" is empty).  With --explain-rules a valid file's entry
  also has "rules" (each rule in words), with --explain and --domain "notes" (the critique).

exit codes: 0 every file valid, 1 some file invalid or unreadable (or --domain cannot be read),
  64 usage error.
"""


def _add_validate(rsub) -> None:
    v = rsub.add_parser("validate", help="check rule files (artifacts or plain Flax JSON)",
                        description="Check rule files (artifacts or plain Flax JSON): their format, and with\n"
                                    "--domain their predicates and an artifact's fingerprint against the domain.",
                        epilog=VALIDATE_JSON, formatter_class=argparse.RawDescriptionHelpFormatter)
    v.add_argument("files", nargs="+", metavar="FILE", help="rule artifact or plain Flax rule file")
    v.add_argument("--domain", help="also check predicate names and arities against this domain")
    v.add_argument("--format", choices=("text", "json"), default="text",
                   help="text (default): a line per file; json: one JSON document for CI (see below)")
    v.add_argument("--explain-rules", action="store_true", help="print each rule in words")
    v.add_argument("--explain", action="store_true",
                   help="print each rule in words and, with --domain, what an analysis of the domain's actions "
                        "considers unsafe or pointless (findings are notes: they do not fail the check)")
    add_verbose(v)
    v.set_defaults(func=cmd_validate)


def _is_artifact(path: str) -> bool:
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError, RecursionError):
        return False
    return isinstance(data, dict) and "format" in data


def rule_lines(rules, signatures, numbered: bool = True) -> list[str]:
    """Every rule in words (the one renderer), a line each."""
    out = []
    for li, level in enumerate(rules.relaxation):
        for r in level:
            where = f"level {li} " if numbered and len(rules.relaxation) > 1 else ""
            out.append(f"relaxation {where}{r.name}: {describe_relaxation(r, signatures)}")
    for r in rules.complementary:
        out.append(f"complementary {r.predicate}: {describe_complementary(r, signatures)}")
    return out


def print_rules(rules, signatures, indent: str = "", numbered: bool = True) -> None:
    """Every rule in words, a line each."""
    for line in rule_lines(rules, signatures, numbered):
        print(f"{indent}{line}")


def _problem(file: str, issue: str) -> dict:
    """The JSON record of one problem; a line that is not a :class:`RuleIssue` has no rule or field."""
    if isinstance(issue, RuleIssue):
        return {"file": file, "rule": issue.rule or None, "field": issue.field or None, "kind": issue.kind,
                "message": issue.message}
    return {"file": file, "rule": None, "field": None, "kind": "format", "message": str(issue)}


def cmd_validate(args: argparse.Namespace) -> int:
    """Check every FILE; text lines or, with ``--format json``, one document (:data:`VALIDATE_JSON`).

    Returns 0 when every file is valid, 1 when some file is invalid or unreadable (every file is
    still checked and reported).  In JSON mode a ``--domain`` that cannot be read is reported as a
    problem of kind ``domain`` (exit 1) instead of the usual one-line error.
    """
    as_json = args.format == "json"
    preds = fingerprint = None
    signatures: dict = {}
    if args.domain:
        try:
            _, signatures = domain_signature(args.domain)
        except LLMFlaxError as exc:  # PDDLParseError, UnsupportedProblemError
            if not as_json:
                raise
            print(f"llmflax: error: {exc}", file=sys.stderr)
            message = str(exc).removeprefix(f"{args.domain}: ")
            print(json.dumps({"version": 1, "ok": False, "domain": args.domain, "files": [], "problems": [
                {"file": args.domain, "rule": None, "field": None, "kind": "domain", "message": message}]},
                indent=2))
            return EXIT_ERROR
        preds = {p: len(t) for p, t in signatures.items()}
        fingerprint = predicates_fingerprint(preds.items())
    failed = 0
    files: list[dict] = []
    problems: list[dict] = []
    for f in args.files:
        try:
            rs = load_rules(f, preds, fingerprint if _is_artifact(f) else None)
        except RuleError as exc:
            failed += 1
            if as_json:
                found = [_problem(f, i) for i in exc.issues] or [_problem(f, str(exc))]
                problems += found
                files.append({"file": f, "ok": False, "relaxation_rules": None, "levels": None,
                              "complementary_rules": None, "checked": None, "problems": len(found)})
            else:
                print(f"FAIL {exc}")
            continue
        n_relax = sum(len(level) for level in rs.relaxation)
        checked = "domain" if preds is not None else "header" if rs.predicates else "format"
        if as_json:
            entry = {"file": f, "ok": True, "relaxation_rules": n_relax, "levels": len(rs.relaxation),
                     "complementary_rules": len(rs.complementary), "checked": checked, "problems": 0}
            if args.explain_rules or args.explain:
                entry["rules"] = rule_lines(rs, signatures)
            if args.explain and args.domain:
                entry["notes"] = critique(rs, args.domain)
            files.append(entry)
            continue
        _print_valid(args, f, rs, signatures, checked)
    if as_json:
        print(json.dumps({"version": 1, "ok": not failed, "domain": args.domain, "files": files,
                          "problems": problems}, indent=2))
    return EXIT_ERROR if failed else EXIT_OK


def _print_valid(args: argparse.Namespace, f: str, rs, signatures: dict, checked: str) -> None:
    """The text format's lines for a valid file (with ``--explain``/``--explain-rules``, its rules and notes)."""
    n_relax = sum(len(level) for level in rs.relaxation)
    checked = {"domain": "against the domain", "header": "against the header's predicates",
               "format": "format only (give --domain)"}[checked]
    print(f"ok   {f}: {n_relax} relaxation rule(s) in {len(rs.relaxation)} level(s), "
          f"{len(rs.complementary)} complementary rule(s); checked {checked}")
    if args.explain_rules or args.explain:
        print_rules(rs, signatures, indent="       ")
    if args.explain:
        if not args.domain:
            print("       (give --domain to have the rules critiqued against the domain's actions)")
        else:
            findings = critique(rs, args.domain)
            for line in findings:
                print(f"  note {line}")
            if not findings:
                print("       the action analysis finds nothing unsafe or pointless")


# ----------------------------------------------------------------------------- import
def _add_import(rsub) -> None:
    i = rsub.add_parser("import", help="bundle plain Flax rule files into a versioned artifact")
    i.add_argument("domain")
    i.add_argument("--relaxation", nargs="*", default=[], help="relaxation files, least aggressive first")
    i.add_argument("--complementary")
    add_output(i, "the artifact to write", required=True)
    i.add_argument("--author", required=True)
    i.add_argument("--method", default="manual")
    i.add_argument("--source")
    i.add_argument("--notes")
    i.add_argument("--drop-unknown", action="store_true", help="drop rules naming predicates the domain lacks")
    i.add_argument("--rename", action="append", default=[], metavar="OLD=NEW",
                   help="read predicate OLD of the files as the domain's NEW (recorded in the notes)")
    add_verbose(i)
    i.set_defaults(func=cmd_import)


def cmd_import(args: argparse.Namespace) -> int:
    name, preds = domain_arities(args.domain)
    rules = artifact_from_flax(args.relaxation, args.complementary, domain_name=name, predicates=preds,
                               author=args.author, method=args.method, source=args.source or "",
                               notes=args.notes or "", drop_unknown=args.drop_unknown,
                               renames=dict(r.split("=", 1) for r in args.rename))
    save_artifact(rules, args.output)
    print(f"wrote {args.output}: {sum(map(len, rules.relaxation))} relaxation rule(s), "
          f"{len(rules.complementary)} complementary rule(s) for domain '{name}'")
    return EXIT_OK


# ----------------------------------------------------------------------------- generate
def add_generate_parser(rsub, prog_name: str = "generate") -> argparse.ArgumentParser:
    ap = rsub.add_parser(prog_name, help="generate rules for a PDDL domain (Stage 1)", epilog=GENERATE_EXAMPLES,
                         description="Generate relaxation and complementary rules for a PDDL domain with a language "
                                     "model, or with an analysis of its actions (--source analytic).",
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("domain", help="PDDL domain file")
    ap.add_argument("--source", default=None, metavar="|".join(RULE_SOURCES.names()),
                    help="llm (default): ask a language model; analytic: derive rules from the action schemas")
    add_llm_options(ap, old=True)
    add_output(ap, "output directory, or the artifact's .json path (default: .)", default=".", old=("--out",))
    ap.add_argument("--attempts", type=int, default=3, help="attempts per rule type, K (default 3)")
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per model call (default 300)")
    ap.add_argument("--num-ctx", type=int, default=16384, help="context window in tokens (default 16384)")
    ap.add_argument("--max-tokens", type=int, default=None,
                    help="answer length cap in tokens (default 1024; 256 for llama-cpp, whose constrained decoding is slow)")
    ap.add_argument("--max-rules", type=int, default=8,
                    help="most relaxation rules the constrained answer may hold (default 8)")
    ap.add_argument("--temperature", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--retry-temperature", type=float, default=0.4,
                    help="temperature of correction turns (default 0.4; the first answer uses --temperature)")
    ap.add_argument("--unconstrained", action="store_true",
                    help="do not hand the model a domain-specific JSON schema for constrained decoding")
    ap.add_argument("--no-retry-on-typos", action="store_true",
                    help="retry only on format errors; unknown predicates are just filtered out (the paper's policy)")
    ap.add_argument("--salvage", action="store_true",
                    help="when no answer is fully well-formed, keep its individually valid rules")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    add_verbose(ap)
    ap.set_defaults(func=cmd_generate)
    return ap


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9.]+", "-", text.lower()).strip("-.") or "model"


def _paths(out: str, stem: str) -> tuple[Path, Path, Path]:
    target = Path(out)
    artifact = target if target.suffix == ".json" else target / f"{stem}.json"
    artifact.parent.mkdir(parents=True, exist_ok=True)
    base = artifact.with_suffix("")
    return artifact, base.with_name(base.name + ".report.json"), base.with_name(base.name + ".report.md")


def _advice(exc: LLMError, backend: str) -> str:
    if isinstance(exc, (LLMMissingExtra, LLMModelNotFound)) or not isinstance(exc, LLMUnavailable):
        return str(exc)
    lines = [f"{exc}", "No language model answers there. Either:"]
    if backend == "ollama":
        lines.append("  * start Ollama and pull a model: `ollama serve` and `ollama pull gemma3:12b` "
                     "(or point --llm-url / OLLAMA_HOST at a running server);")
    lines += ["  * use an OpenAI-compatible server (vLLM, llama-server, LM Studio): --llm-backend openai "
              "--llm-url URL --llm-model NAME;",
              "  * run the embedded model in-process, no server needed: --backend llama-cpp "
              "(Gemma 3 270M; weak, good for trying the pipeline);",
              "  * or derive rules without any model from the domain's actions: --backend analytic."]
    return "\n".join(lines)


def _write_report(report, json_path: Path, md_path: Path) -> None:
    json_path.write_text(json.dumps(report.to_json(), indent=2) + "\n")
    md = [f"# Rule generation for `{report.domain_name}`", "",
          f"* backend: {report.backend.get('backend')}, model: {report.backend.get('model')}",
          f"* created: {report.created}; {report.seconds:.1f} s in all, {report.llm_seconds():.1f} s in the model",
          f"* tokens: {report.tokens()['prompt_tokens']} prompt, {report.tokens()['completion_tokens']} completion",
          "", report.quality_table(), ""]
    for kind, rep in report.kinds.items():
        if rep.failure:
            md += [f"**{kind} failed**: {rep.failure}", ""]
    md_path.write_text("\n".join(md))


def _finish(rules, signatures, artifact: Path) -> int:
    save_artifact(rules, artifact)
    print()
    print_rules(rules, signatures)
    print(f"\nwrote {artifact}")
    print(f"use it with: OneshotPlanner(name='llmflax', params={{'rules': '{artifact}'}})")
    return EXIT_OK


def cmd_generate(args: argparse.Namespace) -> int:
    t0 = time.monotonic()

    def progress(msg: str) -> None:
        if not args.quiet:
            print(f"[{time.monotonic() - t0:6.1f}s] {msg}", file=sys.stderr, flush=True)

    if not Path(args.domain).is_file():
        raise PDDLParseError(f"{args.domain}: no such file")
    source = args.source or ("analytic" if args.llm_backend == "analytic" else "llm")
    _, signatures = domain_signature(args.domain)
    if source != "llm":
        generated = RULE_SOURCES.get(source)(args.domain, progress=progress)
        for line in generated.notes:
            print(f"why: {line}")
        artifact, _, _ = _paths(args.output, source)
        return _finish(generated.rules, signatures, artifact)
    backend_name = args.llm_backend or DEFAULT_BACKEND
    try:
        opts = {"timeout": args.timeout, "num_ctx": args.num_ctx, "temperature": args.temperature, "seed": args.seed}
        if args.max_tokens is not None:
            opts["max_tokens"] = args.max_tokens
        backend = make_backend(backend_name, model=args.llm_model, url=args.llm_url, **opts)
        progress(f"checking {backend_name} ...")
        progress(backend.check(timeout=min(10.0, args.timeout)))
    except LLMError as exc:
        print(f"{PROG}: {_advice(exc, backend_name)}", file=sys.stderr)
        return EXIT_UNREACHABLE
    model = backend.model or backend_name
    artifact, rep_json, rep_md = _paths(args.output, "llm-" + _slug(Path(model).stem if model.endswith(".gguf")
                                                                     else model))
    try:
        generated = RULE_SOURCES.get("llm")(
            args.domain, backend, attempts=args.attempts, salvage=args.salvage,
            retry_on_typos=not args.no_retry_on_typos, constrained=not args.unconstrained, max_rules=args.max_rules,
            retry_temperature=args.retry_temperature, progress=progress)
    except GenerationFailed as exc:
        if exc.report is not None:
            _write_report(exc.report, rep_json, rep_md)
            print(exc.report.quality_table(), file=sys.stderr)
        if isinstance(exc.__cause__, LLMError):
            print(f"{PROG}: {_advice(exc.__cause__, backend_name)}", file=sys.stderr)
            print(f"{PROG}: report written to {rep_json}", file=sys.stderr)
            return EXIT_UNREACHABLE
        print(f"{PROG}: no valid rules: {exc}\n{PROG}: report written to {rep_json}; no artifact written",
              file=sys.stderr)
        return EXIT_NO_RESULT
    report = generated.report
    _write_report(report, rep_json, rep_md)
    print(report.quality_table())
    code = _finish(generated.rules, signatures, artifact)
    print(f"{report.seconds:.1f}s, {report.llm_seconds():.1f}s in the model; report {rep_json}")
    return code


# ----------------------------------------------------------------------------- tune
def add_tune_parser(rsub, prog_name: str = "tune") -> argparse.ArgumentParser:
    ap = rsub.add_parser(prog_name, help="drop rules that only cost time (ablation on sample problems)",
                         description="Tune a rule artifact on sample problems: ablate each rule under the same "
                                     "budgets, drop rules that only cost time.",
                         epilog="example: llmflax rules tune paper-gemma3-12b --domain domain.pddl dev/ -o tuned.json")
    ap.add_argument("rules", help="rule artifact (.json) or a shipped tag such as paper-gemma3-12b")
    ap.add_argument("problems", nargs="+", metavar="PROBLEM_OR_DIR", help="sample problem files or directories")
    ap.add_argument("--domain", required=True, help="PDDL domain file")
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds per run (default 30)")
    ap.add_argument("--scorer", "--config-scorer", dest="scorer", default="auto",
                    metavar="auto|" + "|".join(scorers.SCORERS.names()),
                    help="object scorer of the flax planner (default auto: the shipped GNN if any)")
    ap.add_argument("--min-gain", type=float, default=0.05,
                    help="relative time saving needed to drop a rule; smaller differences are ties (default 0.05)")
    ap.add_argument("--min-seconds", type=float, default=0.1,
                    help="absolute noise floor: a mean time difference under this many seconds is a tie (default 0.1)")
    add_output(ap, "tuned artifact (default tuned.json)", default="tuned.json", old=("--out",))
    ap.add_argument("--report", help="Markdown report (default: the artifact's path with .report.md)")
    ap.add_argument("--confirm", action="store_true", help="one more run of the tuned set against the original")
    ap.add_argument("--group", action="append", default=[], metavar="P1,P2,...",
                    help="also ablate these complementary rules together (repeatable); by default the rules over "
                         "static binary predicates with the same argument types form groups (--no-auto-groups)")
    ap.add_argument("--no-auto-groups", action="store_true", help="only the groups given with --group")
    add_verbose(ap)
    ap.set_defaults(func=cmd_tune)
    return ap


def cmd_tune(args: argparse.Namespace) -> int:
    if args.timeout <= 0 or not 0 <= args.min_gain < 1 or args.min_seconds < 0:
        raise TuneError("--timeout must be positive, --min-gain in [0, 1) and --min-seconds non-negative")
    rules, source = resolve_rules(args.rules, args.domain)
    files = sample_problems(args.problems, args.domain)
    problems = [(str(f), task_from_pddl(args.domain, f)) for f in files]
    groups = [g.split(",") for g in args.group]
    if not args.no_auto_groups:
        groups += [g for g in structure_groups(rules, args.domain) if g not in groups]
    n_var = 1 + sum(len(lv) for lv in rules.relaxation) + len(rules.complementary) + len(groups)
    log.warning("%d variants x %d problems, up to %.0fs each", n_var, len(problems), args.timeout)
    outcome = tune(rules, problems, timeout=args.timeout, scorer=args.scorer, min_gain=args.min_gain,
                   min_seconds=args.min_seconds, source=source, confirm=args.confirm, groups=groups,
                   make_planner=lambda rs: LLMFlaxPlanner(config="flax", rules=rs, scorer=args.scorer),
                   progress=lambda r: log.warning("%s %s: %s %.2fs", Path(r.problem).stem, r.variant,
                                                  "solved" if r.solved else r.status, r.seconds))
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_artifact(outcome.tuned, out)
    report = Path(args.report) if args.report else out.with_suffix(".report.md")
    report.write_text(outcome.report)
    dropped = [d.variant for d in outcome.decisions if d.action == "drop"]
    print(outcome.report)
    print(f"wrote {out} ({'dropped ' + ', '.join(dropped) if dropped else 'nothing dropped'}) and {report}")
    return EXIT_OK

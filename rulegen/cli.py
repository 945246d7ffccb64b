"""``tools/gen_rules domain.pddl [--backend ...] [--model ...] [--url ...] [-o DIR|FILE.json]``.

Writes the artifact (``llm-<model>.json`` in DIR, or FILE.json), its generation report as JSON
and Markdown next to it, and prints the rules in words.  Exit codes: 0 artifact written,
1 bad input, 2 no valid rules (the report says why), 3 the model could not be reached.
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import sys
import time
from pathlib import Path

from .errors import GenerationFailed, LLMError, LLMMissingExtra, LLMModelNotFound, LLMUnavailable, RuleGenError

log = logging.getLogger("llmflax.gen_rules")

EXAMPLES = """examples:
  gen_rules domain.pddl                                   # Ollama on its usual local address, model gemma3:12b
  gen_rules domain.pddl --backend ollama --model qwen2.5:14b --url http://gpu-box:11434
  gen_rules domain.pddl --backend openai --url http://localhost:8000/v1 --model my-model   # vLLM, llama-server
  gen_rules domain.pddl --backend llama-cpp               # embedded Gemma 3 270M, no server (weak model)
  gen_rules domain.pddl --backend analytic                # no model: rules from an analysis of the actions
"""


def _parser() -> argparse.ArgumentParser:
    from .llm import BACKENDS

    ap = argparse.ArgumentParser(prog="gen_rules", description="Generate relaxation and complementary rules for a "
                                 "PDDL domain with a language model.", epilog=EXAMPLES,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("domain", help="PDDL domain file")
    ap.add_argument("--backend", choices=[*sorted(BACKENDS), "analytic"], default="ollama",
                    help="an LLM backend, or 'analytic': rules derived from the action schemas, no model")
    ap.add_argument("--model", help="model name (ollama/openai) or .gguf path (llama-cpp)")
    ap.add_argument("--url", help="server address (default: OLLAMA_HOST or http://127.0.0.1:11434 for ollama; "
                                  "OPENAI_BASE_URL or http://127.0.0.1:8000/v1 for openai)")
    ap.add_argument("-o", "--out", default=".", help="output directory, or the artifact's .json path (default: .)")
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
    ap.add_argument("-v", "--verbose", action="count", default=0)
    return ap


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9.]+", "-", text.lower()).strip("-.") or "model"


def _paths(out: str, model: str) -> tuple[Path, Path, Path]:
    target = Path(out)
    artifact = target if target.suffix == ".json" else target / f"llm-{_slug(Path(model).stem if model.endswith('.gguf') else model)}.json"
    artifact.parent.mkdir(parents=True, exist_ok=True)
    stem = artifact.with_suffix("")
    return artifact, stem.with_name(stem.name + ".report.json"), stem.with_name(stem.name + ".report.md")


def _advice(exc: LLMError, backend: str) -> str:
    if isinstance(exc, LLMMissingExtra):
        return str(exc)
    if isinstance(exc, LLMModelNotFound):
        return f"{exc}"
    if isinstance(exc, LLMUnavailable):
        lines = [f"{exc}", "No language model answers there. Either:"]
        if backend == "ollama":
            lines.append("  * start Ollama and pull a model: `ollama serve` and `ollama pull gemma3:12b` "
                         "(or point --url / OLLAMA_HOST at a running server);")
        lines += ["  * use an OpenAI-compatible server (vLLM, llama-server, LM Studio): --backend openai --url URL --model NAME;",
                  "  * run the embedded model in-process, no server needed: --backend llama-cpp "
                  "(Gemma 3 270M; weak, good for trying the pipeline);",
                  "  * or derive rules without any model from the domain's actions: --backend analytic."]
        return "\n".join(lines)
    return str(exc)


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


def _print_rules(rules, signatures) -> None:
    from .describe import describe_complementary, describe_relaxation

    for li, level in enumerate(rules.relaxation):
        for r in level:
            print(f"relaxation {'' if len(rules.relaxation) == 1 else f'level {li} '}{r.name}: "
                  f"{describe_relaxation(r, signatures)}")
    for r in rules.complementary:
        print(f"complementary {r.predicate}: {describe_complementary(r, signatures)}")


def _analytic(args, progress) -> int:
    from up_llmflax.errors import LLMFlaxError
    from up_llmflax.from_pddl import domain_signature
    from up_llmflax.rules import save_artifact

    from .analytic import synthesize

    try:
        _, signatures = domain_signature(args.domain)
        progress("analysing the action schemas ...")
        rules, why = synthesize(args.domain)
    except LLMFlaxError as exc:
        print(f"gen_rules: {exc}", file=sys.stderr)
        return 1
    artifact = Path(args.out) if args.out.endswith(".json") else Path(args.out) / "analytic.json"
    artifact.parent.mkdir(parents=True, exist_ok=True)
    save_artifact(rules, artifact)
    for line in why:
        print(f"why: {line}")
    _print_rules(rules, signatures)
    print(f"\nwrote {artifact}")
    print(f"use it with: OneshotPlanner(name='llmflax', params={{'rules': '{artifact}'}})")
    return 0


def main(argv: list[str] | None = None) -> int:
    from up_llmflax.errors import LLMFlaxError

    args = _parser().parse_args(argv)
    from up_llmflax.cli import setup_logging

    setup_logging(args.verbose)
    from up_llmflax.from_pddl import domain_signature
    from up_llmflax.rules import save_artifact

    from .generate import generate_rules
    from .llm import make_backend

    t0 = time.monotonic()

    def progress(msg: str) -> None:
        if not args.quiet:
            print(f"[{time.monotonic() - t0:6.1f}s] {msg}", file=sys.stderr, flush=True)

    if not Path(args.domain).is_file():
        print(f"gen_rules: {args.domain}: no such file", file=sys.stderr)
        return 1
    if args.backend == "analytic":
        return _analytic(args, progress)
    try:
        _, signatures = domain_signature(args.domain)
        opts = {"timeout": args.timeout, "num_ctx": args.num_ctx, "temperature": args.temperature, "seed": args.seed}
        if args.max_tokens is not None:
            opts["max_tokens"] = args.max_tokens
        backend = make_backend(args.backend, model=args.model, url=args.url, **opts)
        progress(f"checking {args.backend} ...")
        progress(backend.check(timeout=min(10.0, args.timeout)))
    except LLMError as exc:
        print(f"gen_rules: {_advice(exc, args.backend)}", file=sys.stderr)
        return 3
    except LLMFlaxError as exc:
        print(f"gen_rules: {exc}", file=sys.stderr)
        return 1
    artifact, rep_json, rep_md = _paths(args.out, backend.model or args.backend)
    try:
        report = generate_rules(args.domain, backend, attempts=args.attempts, salvage=args.salvage,
                                retry_on_typos=not args.no_retry_on_typos, constrained=not args.unconstrained,
                                max_rules=args.max_rules, retry_temperature=args.retry_temperature,
                                progress=progress)
    except GenerationFailed as exc:
        if exc.report is not None:
            _write_report(exc.report, rep_json, rep_md)
            print(exc.report.quality_table(), file=sys.stderr)
        cause = exc.__cause__
        if isinstance(cause, LLMError):
            print(f"gen_rules: {_advice(cause, args.backend)}", file=sys.stderr)
            print(f"gen_rules: report written to {rep_json}", file=sys.stderr)
            return 3
        print(f"gen_rules: no valid rules: {exc}\ngen_rules: report written to {rep_json}; no artifact written",
              file=sys.stderr)
        return 2
    except (RuleGenError, LLMFlaxError, ValueError) as exc:
        print(f"gen_rules: {exc}", file=sys.stderr)
        return 1
    save_artifact(report.rules, artifact)
    _write_report(report, rep_json, rep_md)
    rules = report.rules
    print(report.quality_table())
    print()
    _print_rules(rules, signatures)
    print(f"\nwrote {artifact} ({report.seconds:.1f}s, {report.llm_seconds():.1f}s in the model); report {rep_json}")
    print(f"use it with: OneshotPlanner(name='llmflax', params={{'rules': '{artifact}'}})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

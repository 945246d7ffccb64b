"""Stage 1: rules from a PDDL domain, by a language model, validated and self-corrected.

For each rule type (relaxation, then complementary): build the prompt (:mod:`rulegen.prompts`),
ask the model, check the answer (:mod:`rulegen.checks`); while it has format errors (or names
unknown predicates, unless ``retry_on_typos`` is off) and attempts are left (K = 3 by default),
send the model its previous answer and the error list as a correction turn.  The answer kept is
the last one without format errors; dedup and the predicate filter then remove duplicate rules
and rules naming predicates the domain lacks.  Each attempt and step is recorded with the
columns of the paper's generation-quality table (format OK, rules, typos, duplicates).

The result is one artifact (:class:`up_llmflax.rules.RuleSet`) whose provenance names the
backend, model, prompt ids, attempts and the validation report, or a
:class:`~rulegen.errors.GenerationFailed` that carries the same report.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

from up_llmflax.errors import GenerationFailed, LLMError
from up_llmflax.llm import LLMBackend, Message
from up_llmflax.rules import RelaxationRule, RuleSet, check_rules
from up_llmflax.rules.artifact import now_iso
from up_llmflax.task import predicates_fingerprint
from up_llmflax.task.from_pddl import domain_declarations

from .checks import KINDS, CheckedAnswer, Typing, check_answer, post_process
from .prompts import answer_schema, build_messages, correction_message, prompt_id
from .source import Generated

log = logging.getLogger(__name__)


@dataclass
class Attempt:
    number: int
    answer: str
    counts: dict
    issues: list[str]
    notes: list[str]
    llm: dict

    def to_json(self) -> dict:
        return {"attempt": self.number, **self.counts, "issues": self.issues, "notes": self.notes, "llm": self.llm,
                "answer": self.answer}


@dataclass
class KindReport:
    kind: str
    prompt_id: str
    attempts: list[Attempt] = field(default_factory=list)
    steps: list[tuple[str, dict]] = field(default_factory=list)
    accepted: int | None = None  # attempt number whose answer was kept
    failure: str | None = None
    final: CheckedAnswer | None = None

    def quality_rows(self) -> list[dict]:
        rows = [{"stage": f"Attempt {a.number} ({'raw' if a.number == 1 else 'retry'})", **a.counts}
                for a in self.attempts]
        rows += [{"stage": name.capitalize(), **counts} for name, counts in self.steps]
        return rows

    def to_json(self) -> dict:
        return {"kind": self.kind, "prompt_id": self.prompt_id, "accepted_attempt": self.accepted,
                "failure": self.failure, "quality": self.quality_rows(),
                "attempts": [a.to_json() for a in self.attempts]}


@dataclass
class GenerationReport:
    domain_name: str
    domain_file: str
    fingerprint: str
    backend: dict
    kinds: dict[str, KindReport] = field(default_factory=dict)
    seconds: float = 0.0
    created: str = field(default_factory=now_iso)
    rules: RuleSet | None = None

    def llm_seconds(self) -> float:
        return sum(a.llm.get("seconds") or 0.0 for k in self.kinds.values() for a in k.attempts)

    def tokens(self) -> dict:
        total = {"prompt_tokens": 0, "completion_tokens": 0}
        for k in self.kinds.values():
            for a in k.attempts:
                for key in total:
                    total[key] += a.llm.get(key) or 0
        return total

    def quality_table(self) -> str:
        """The paper's generation-quality table, per rule type, as Markdown."""
        lines = ["| rule type | stage | format OK | rules | typos | duplicates |", "|---|---|---|---|---|---|"]
        for kind, rep in self.kinds.items():
            for row in rep.quality_rows():
                lines.append(f"| {kind} | {row['stage']} | {'yes' if row['format_ok'] else 'no'} | {row['rules']} | "
                             f"{row['typos']} | {row['duplicates']} |")
        return "\n".join(lines)

    def to_json(self) -> dict:
        return {"domain": {"name": self.domain_name, "file": self.domain_file, "predicates_fingerprint": self.fingerprint},
                "backend": self.backend, "created": self.created, "seconds": round(self.seconds, 3),
                "llm_seconds": round(self.llm_seconds(), 3), "tokens": self.tokens(),
                "kinds": {k: r.to_json() for k, r in self.kinds.items()},
                "ok": self.rules is not None}


def _ask(report: KindReport, backend: LLMBackend, domain_text: str, signatures: Mapping[str, tuple[str, ...]],
         arities: Mapping[str, int], typing: Typing, attempts: int, retry_on_typos: bool, salvage: bool,
         constrained: bool, max_rules: int, call_timeout: float | None, progress: Callable[[str], None],
         retry_temperature: float | None = None) -> KindReport:
    kind = report.kind
    opening: list[Message] = build_messages(kind, domain_text, signatures)
    messages = opening
    schema = answer_schema(kind, arities if constrained else None, max_rules=max_rules)
    kept: CheckedAnswer | None = None
    best_salvage: tuple[int, CheckedAnswer] | None = None
    for n in range(1, attempts + 1):
        progress(f"{kind}: attempt {n} of {attempts} ...")
        temp = retry_temperature if n > 1 and retry_temperature is not None else None
        reply = backend.chat(messages, schema=schema, timeout=call_timeout, temperature=temp)
        checked = check_answer(reply.text, kind, arities, typing)
        if reply.finish_reason == "length":
            checked.notes.append(f"the answer was cut off at the token limit ({reply.completion_tokens} tokens)")
            if checked.error:
                checked.error += "; the answer was cut off at the token limit: write fewer, shorter rules"
        counts = checked.counts()
        report.attempts.append(Attempt(n, reply.text, counts, [i.message for i in checked.issues], checked.notes,
                                       reply.accounting()))
        progress(f"{kind}: attempt {n}: format {'OK' if counts['format_ok'] else 'not OK'}, {counts['rules']} rule(s), "
                 f"{counts['typos']} typo(s), {counts['duplicates']} duplicate(s) ({reply.seconds:.1f}s)")
        if checked.format_ok:
            kept, report.accepted = checked, n
        if best_salvage is None or _usable(checked) > _usable(best_salvage[1]):
            best_salvage = (n, checked)
        if not checked.needs_retry(retry_on_typos):
            break
        if n < attempts:  # the correction turn carries the previous answer only, so the prompt does not grow
            messages = [*opening, Message("assistant", reply.text),
                        correction_message(checked.feedback(retry_on_typos))]
    if kept is None and salvage and best_salvage is not None and _usable(best_salvage[1]):
        report.accepted, kept = best_salvage
    if kept is None:
        last = report.attempts[-1]
        report.failure = (f"{kind}: no answer without format errors in {len(report.attempts)} attempt(s); "
                          f"the last one had: " + "; ".join(last.issues[:5]) +
                          (f" (and {len(last.issues) - 5} more)" if len(last.issues) > 5 else ""))
        return report
    steps = post_process(kept, salvage=salvage)
    report.steps = [(name, ans.counts()) for name, ans in steps]
    report.final = steps[-1][1]
    if not report.final.rules:
        log.warning("%s: no rule is left after post-processing", kind)
    return report


def _usable(answer: CheckedAnswer) -> int:
    return sum(1 for r in answer.rules if r.rule is not None and not r.issues)


def generate_rules(domain_file: str | Path, backend: LLMBackend, *, attempts: int = 3,
                   kinds: tuple[str, ...] = KINDS, retry_on_typos: bool = True, salvage: bool = False,
                   constrained: bool = True, max_rules: int = 8, call_timeout: float | None = None,
                   retry_temperature: float | None = 0.4,
                   progress: Callable[[str], None] | None = None) -> GenerationReport:
    """Generate, validate and post-process rules for ``domain_file`` with ``backend``.

    ``constrained`` hands the model a domain-specific JSON schema (predicate names and arities,
    at most ``max_rules`` relaxation rules) for constrained decoding; turn it off to see what the
    model writes unaided.  ``salvage``
    keeps the individually valid rules of an answer that never became fully well-formed.
    Correction turns are sampled at ``retry_temperature`` (with the backend's seed, so runs
    repeat): at temperature 0 a model often answers a correction with its first answer again.
    Returns the report with ``report.rules`` set; raises :class:`GenerationFailed` (with the
    report) when a rule type has no usable answer or the model cannot be reached.
    """
    if attempts < 1:
        raise ValueError(f"attempts must be at least 1, got {attempts}")
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        raise ValueError(f"unknown rule type(s) {unknown}; choose from {KINDS}")
    progress = progress or (lambda msg: log.info("%s", msg))
    start = time.monotonic()
    domain_file = Path(domain_file)
    domain_text = domain_file.read_text()
    name, signatures, parents = domain_declarations(domain_file)
    typing = Typing(signatures, parents)
    arities = {p: len(t) for p, t in signatures.items()}
    fingerprint = predicates_fingerprint(arities.items())
    report = GenerationReport(name, str(domain_file), fingerprint, backend.describe())
    for kind in kinds:
        rep = report.kinds[kind] = KindReport(kind, prompt_id(kind))
        try:
            _ask(rep, backend, domain_text, signatures, arities, typing, attempts, retry_on_typos, salvage,
                 constrained, max_rules, call_timeout, progress, retry_temperature)
        except LLMError as exc:
            rep.failure = f"{kind}: the model could not be asked: {exc}"
            report.seconds = time.monotonic() - start
            raise GenerationFailed(rep.failure, report) from exc
    failed = [r.failure for r in report.kinds.values() if r.failure]
    if failed:
        report.seconds = time.monotonic() - start
        raise GenerationFailed("; ".join(failed), report)
    report.seconds = time.monotonic() - start
    rules = _artifact(report, backend, domain_file, name, fingerprint, arities, constrained=constrained,
                      salvage=salvage, retry_temperature=retry_temperature)
    errors = check_rules(rules, arities)
    if errors:  # cannot happen after post-processing; refuse rather than write a broken artifact
        raise GenerationFailed("post-processed rules still fail validation: " + "; ".join(errors), report)
    report.rules = rules
    return report


def _artifact(report: GenerationReport, backend: LLMBackend, domain_file: Path, name: str, fingerprint: str,
              arities: Mapping[str, int], **settings) -> RuleSet:
    """The rule set of the accepted answers, with the provenance of the whole generation."""
    relax = report.kinds["relaxation"].final.rule_set().relaxation if "relaxation" in report.kinds else ()
    comp = report.kinds["complementary"].final.rule_set().complementary if "complementary" in report.kinds else ()
    relax = tuple(tuple(_renamed(level)) for level in relax)
    provenance = {
        "author": f"{backend.name} {backend.model}",
        "method": "llm",
        "created": report.created,
        "source": domain_file.name,
        "notes": _summary(report),
        "generator": {**backend.describe(),
                      "prompt_ids": {k: r.prompt_id for k, r in report.kinds.items()},
                      "attempts": {k: len(r.attempts) for k, r in report.kinds.items()},
                      "accepted_attempt": {k: r.accepted for k, r in report.kinds.items()},
                      "constrained_decoding": settings["constrained"], "salvage": settings["salvage"],
                      "retry_temperature": settings["retry_temperature"],
                      "validation": {k: r.quality_rows() for k, r in report.kinds.items()},
                      "llm_seconds": round(report.llm_seconds(), 3), **report.tokens()},
    }
    return RuleSet(relaxation=relax, complementary=comp, domain_name=name, fingerprint=fingerprint,
                   provenance=provenance, source=f"<generated by {backend.name} {backend.model}>", predicates=arities)


def _renamed(level):
    return [RelaxationRule(f"rule{i}", r.precond, r.pre_compute, r.delete_objects, r.delete_effects, r.add_effects)
            for i, r in enumerate(level)]


def _summary(report: GenerationReport) -> str:
    parts = []
    for kind, rep in report.kinds.items():
        n = len(rep.final.rules) if rep.final else 0
        parts.append(f"{kind}: {n} rule(s) kept after {len(rep.attempts)} attempt(s)")
    return "Generated by a language model; " + "; ".join(parts) + "."


def rule_source(domain_file: str | Path, backend: LLMBackend, progress=None, **options) -> Generated:
    """The ``llm`` entry of :data:`rulegen.RULE_SOURCES`: :func:`generate_rules` with ``backend``."""
    report = generate_rules(domain_file, backend, progress=progress, **options)
    return Generated(report.rules, (), report)

"""ValidateRules for model answers, and the post-processing steps (dedup, predicate filter).

A model's answer is checked rule by rule, so that one bad rule does not hide the others and the
post-processing can drop exactly the rules it must:

* ``format`` — the rule does not have the required shape: missing or unknown fields, an index that
  is a string or a float, an index list that does not match the predicate's arity, a variable
  that nothing binds, a variable used for objects of two unrelated types (an obstacle in one
  literal, a position in another), a complementary predicate given twice with different contents;
* ``unknown-predicate`` — the rule names a predicate the domain does not declare (a typo such as
  ``ismoveempty`` for ``ismoveable``, or an invented one);
* ``duplicate`` — the same content as an earlier rule (modulo the rule's name);
* ``empty`` — the answer holds no rule at all.

Every message names the rule and field and says what to write instead; the correction turn hands
them to the model verbatim.  The same checks as the planner's loader are used
(:func:`up_llmflax.rules.rule_issues`, :func:`up_llmflax.rules.schema_errors`), so an answer that
passes here loads in the engine.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Mapping

from up_llmflax.rules import ComplementaryRule, RelaxationRule, RuleSet
from up_llmflax.rules.artifact import RuleIssue, parse_complementary_set, parse_relaxation_set, rule_issues, schema_errors

from up_llmflax.llm.extract import extract_json
from up_llmflax.task import is_subtype

KINDS = ("relaxation", "complementary")
_WRAPPERS = {"relaxation": ("relaxation", "relaxation_rules", "rules"),
             "complementary": ("complementary", "complementary_rules", "rules")}


@dataclass
class CheckedRule:
    key: str
    content: Any
    rule: RelaxationRule | ComplementaryRule | None
    issues: list[RuleIssue] = field(default_factory=list)

    def has(self, kind: str) -> bool:
        return any(i.kind == kind for i in self.issues)


@dataclass
class CheckedAnswer:
    """One answer of the model, checked.  ``error`` is set when no JSON object could be read."""

    kind: str
    rules: list[CheckedRule]
    error: str | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def issues(self) -> list[RuleIssue]:
        out = [RuleIssue("format", "", self.error)] if self.error else []
        if not self.error and not self.rules:
            out.append(RuleIssue("empty", "", f"the answer holds no {self.kind} rule; give at least one"))
        return out + [i for r in self.rules for i in r.issues]

    @property
    def format_ok(self) -> bool:
        return self.error is None and not any(r.has("format") for r in self.rules)

    def counts(self) -> dict:
        """The columns of the paper's generation-quality table."""
        return {"format_ok": self.format_ok, "rules": len(self.rules),
                "typos": sum(r.has("unknown-predicate") for r in self.rules),
                "duplicates": sum(r.has("duplicate") for r in self.rules),
                "format_errors": sum(r.has("format") for r in self.rules) + (1 if self.error else 0)}

    def needs_retry(self, retry_on_typos: bool = True) -> bool:
        kinds = {i.kind for i in self.issues}
        return bool(kinds & ({"format", "empty"} | ({"unknown-predicate"} if retry_on_typos else set())))

    def feedback(self, retry_on_typos: bool = True) -> list[str]:
        """The issues worth sending back (duplicates are removed by post-processing, not by the model)."""
        wanted = {"format", "empty"} | ({"unknown-predicate"} if retry_on_typos else set())
        return [i.message for i in self.issues if i.kind in wanted]

    def without(self, kind: str) -> "CheckedAnswer":
        return CheckedAnswer(self.kind, [r for r in self.rules if not r.has(kind)], self.error, list(self.notes))

    def rule_set(self) -> RuleSet:
        good = [r.rule for r in self.rules if r.rule is not None]
        if self.kind == "relaxation":
            return RuleSet(relaxation=(tuple(good),) if good else ())
        return RuleSet(complementary=tuple(good))


def _unwrap(data: Any, kind: str, notes: list[str]) -> Any:
    if isinstance(data, dict) and len(data) == 1:
        (key, value), = data.items()
        if key.lower() in _WRAPPERS[kind] and isinstance(value, (dict, list)):
            notes.append(f"unwrapped the top-level '{key}' field")
            data = value
    if isinstance(data, list):
        notes.append("named the rules of a JSON list " + ("rule0, rule1, ..." if kind == "relaxation" else "by index"))
        data = {f"rule{i}": r for i, r in enumerate(data)}
    if kind == "relaxation" and isinstance(data, dict) and ("precond" in data or "delete_objects" in data):
        notes.append("the answer was a single rule; named it rule0")
        data = {"rule0": data}
    return data


def check_answer(text: str, kind: str, predicates: Mapping[str, int],
                 typing: "Typing | None" = None) -> CheckedAnswer:
    """ValidateRules on a raw model answer for rule type ``kind``."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    ex = extract_json(text)
    if ex.data is None:
        return CheckedAnswer(kind, [], ex.error, ex.notes)
    notes = list(ex.notes)
    data = _unwrap(ex.data, kind, notes)
    if not isinstance(data, dict):
        return CheckedAnswer(kind, [], f"expected a JSON object of {kind} rules, got {type(data).__name__}", notes)
    return check_rules_json(data, kind, predicates, notes, typing)


@dataclass(frozen=True)
class Typing:
    """Predicate argument types and the type hierarchy, for the variable type check."""

    signatures: Mapping[str, tuple[str, ...]]
    parents: Mapping[str, str]

    def compatible(self, a: str, b: str) -> bool:
        return is_subtype(a, b, self.parents) or is_subtype(b, a, self.parents)


def _a(word: str) -> str:
    return ("an " if word[:1].lower() in "aeiou" else "a ") + word


def _type_issues(key: str, rule: RelaxationRule, typing: Typing) -> list[RuleIssue]:
    """A variable stands for one object, so every position it fills must admit one type."""
    uses: dict[int, list[tuple[str, str]]] = {}
    for pred, idx in rule.precond + rule.pre_compute + rule.delete_effects + rule.add_effects:
        sig = typing.signatures.get(pred)
        if sig is None or len(sig) != len(idx):
            continue
        for pos, var in enumerate(idx):
            uses.setdefault(var, []).append((sig[pos], f"{pred}({', '.join(f'x{i}' for i in idx)})"))
    out = []
    for var, used in sorted(uses.items()):
        first_type, first_lit = used[0]
        for t, lit in used[1:]:
            if not typing.compatible(first_type, t):
                out.append(RuleIssue("format", key, (
                    f"relaxation.{key}: x{var} is {_a(first_type)} in {first_lit} but {_a(t)} in {lit}; one variable "
                    f"stands for one object, so use another index for the {t}")))
                break
    return out


def check_rules_json(data: Mapping[str, Any], kind: str, predicates: Mapping[str, int],
                     notes: list[str] | None = None, typing: Typing | None = None) -> CheckedAnswer:
    """ValidateRules on an already-parsed ``{key: rule}`` mapping."""
    preds = {k.lower(): v for k, v in predicates.items()}
    checked: list[CheckedRule] = []
    for key, content in data.items():
        c = (_check_relaxation(key, content, preds) if kind == "relaxation"
             else _check_complementary(key, content, preds))
        if typing is not None and kind == "relaxation" and c.rule is not None:
            c.issues += _type_issues(key, c.rule, typing)
        checked.append(c)
    _mark_duplicates(checked, kind)
    return CheckedAnswer(kind, checked, None, list(notes or []))


def _check_relaxation(key: str, content: Any, preds: Mapping[str, int]) -> CheckedRule:
    base = f"relaxation.{key}"
    errs = schema_errors(content, "relaxation_rule")
    if errs:
        return CheckedRule(key, content, None, [RuleIssue("format", key, _under(base, e)) for e in errs])
    rule = parse_relaxation_set({key: content})[0]
    issues = [i for i in rule_issues(RuleSet(relaxation=((rule,),)), preds, relaxation_label="relaxation")
              if i.kind != "duplicate"]
    return CheckedRule(key, content, rule, issues)


def _check_complementary(key: str, content: Any, preds: Mapping[str, int]) -> CheckedRule:
    pred = key.split("#")[0]
    base = "complementary"
    errs = schema_errors({pred: content}, "complementary_set")
    if not errs and len(content["cond"]) != len(content["cmpl"]):
        errs = [f"{pred}: cond has {len(content['cond'])} entries but cmpl has {len(content['cmpl'])}; "
                "they pair up one to one"]
    if errs:
        return CheckedRule(key, content, None, [RuleIssue("format", key, _under(base, e)) for e in errs])
    rule = parse_complementary_set({pred: content})[0]
    issues = [RuleIssue(i.kind, key, i.message) for i in rule_issues(RuleSet(complementary=(rule,)), preds)]
    return CheckedRule(key, content, rule, issues)


def _under(base: str, err: str) -> str:
    return f"{base}.{err}" if not err.startswith(("[", ":")) else f"{base}{err}"


def _content_key(c: CheckedRule, kind: str) -> str | None:
    if c.rule is None:  # malformed rules are compared as written, so that their duplicates are counted too
        return json.dumps([c.key.split("#")[0] if kind == "complementary" else "", c.content], sort_keys=True,
                          default=str)
    if kind == "relaxation":
        return c.rule.content_key()
    return json.dumps([c.rule.predicate, c.rule.to_json()], sort_keys=True)


def _mark_duplicates(checked: list[CheckedRule], kind: str) -> None:
    seen: dict[str, str] = {}
    by_pred: dict[str, CheckedRule] = {}
    for c in checked:
        key = _content_key(c, kind)
        if key in seen:
            c.issues.append(RuleIssue("duplicate", c.key, f"{kind}.{c.key}: duplicate of {seen[key]} "
                                                          "(same content under another name)"))
            continue
        seen[key] = c.key
        if kind == "complementary" and c.rule is not None:
            pred = c.rule.predicate
            if pred in by_pred:
                c.issues.append(RuleIssue("format", c.key, (
                    f"complementary.{pred}: given twice with different cond/cmpl; write one entry per predicate "
                    f"and list every (cond, cmpl) pair in it")))
            by_pred.setdefault(pred, c)


def post_process(answer: CheckedAnswer, *, salvage: bool = False) -> list[tuple[str, CheckedAnswer]]:
    """Dedup, then drop rules naming unknown predicates (then, with ``salvage``, malformed rules).

    Returns ``[(step name, answer after the step), ...]`` so that each step's counts can be
    reported.
    """
    steps = [("after dedup", answer.without("duplicate"))]
    steps.append(("after predicate filter", steps[-1][1].without("unknown-predicate")))
    if salvage:
        steps.append(("after dropping malformed rules", steps[-1][1].without("format")))
    return steps

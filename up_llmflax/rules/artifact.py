"""Rule files: reading, checking and writing versioned artifacts.

Two on-disk forms are read:

* the **artifact** (``schema/rules.schema.json``): a header with schema version, domain name,
  predicate fingerprint and provenance, a list of relaxation rule sets (least aggressive
  first) and one complementary rule set;
* the **plain Flax JSON** files (one relaxation *or* complementary set per file), which load
  unchanged and can be bundled into an artifact with :func:`artifact_from_flax`.

Semantics (``DESIGN.md``): rule indices are variables x0, x1, ...; ``precond`` is a conjunctive
query binding them; ``pre_compute`` ``{p: [i, j]}`` binds x_j to the objects with ``p(x_i, x_j)``
(after the precondition; a binding with no such object does not fire). Validation reports every
problem with the file, the rule and the field, in words precise enough to hand back to an LLM.
"""

from __future__ import annotations

import datetime as _dt
import json
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import jsonschema

from ..errors import RuleError
from ..task.model import predicates_fingerprint
from .model import ComplementaryRule, RelaxationRule, RuleSet


# ----------------------------------------------------------------------------- schema
@lru_cache(maxsize=1)
def schema() -> dict:
    """The JSON Schema of rule artifacts (``schema/rules.schema.json``)."""
    return json.loads((Path(__file__).parent / "schema" / "rules.schema.json").read_text())


def schema_errors(data: Any, sub: str | None) -> list[str]:
    """JSON Schema errors of ``data`` (an artifact, or the ``$defs`` entry ``sub``), one line each."""
    return [i.message for i in schema_issues(data, sub)]


def schema_issues(data: Any, sub: str | None) -> list[RuleIssue]:
    """:func:`schema_errors` as :class:`RuleIssue` (kind ``format``), each with its rule and field."""
    full = schema()
    target = full if sub is None else {"$defs": full["$defs"], "$ref": f"#/$defs/{sub}"}
    # JSON Schema counts 1.0 as an integer; rule indices must be written as integers
    strict = jsonschema.Draft202012Validator.TYPE_CHECKER.redefine(
        "integer", lambda _checker, x: isinstance(x, int) and not isinstance(x, bool))
    validator = jsonschema.validators.extend(jsonschema.Draft202012Validator, type_checker=strict)(target)
    out = []
    for err in sorted(validator.iter_errors(data), key=lambda e: list(map(str, e.absolute_path))):
        where = _path(err.absolute_path)
        msg = err.message
        if err.validator == "type" and err.validator_value == "integer" and isinstance(err.instance, str):
            msg = f"index {err.instance!r} is a string; write the integer {err.instance} without quotes"
        elif err.validator == "type" and err.validator_value == "integer":
            msg = f"index {err.instance!r} is not an integer"
        elif err.validator == "additionalProperties":
            msg = f"unknown field(s): {msg.split('(')[-1].rstrip(')')}" if "(" in msg else msg
        out.append(RuleIssue("format", _rule_at(list(err.absolute_path), sub), f"{where}: {msg}" if where else msg,
                             where or None))
    return out


def _rule_at(parts: list, sub: str | None) -> str | None:
    """The rule a schema error's path points into: ``relaxation[i].NAME...``, ``complementary.PRED...`` in an
    artifact, ``NAME...`` in a plain rule set; None for the header or the whole file."""
    if sub is None and len(parts) >= 3 and parts[0] == "relaxation":
        return str(parts[2])
    if sub is None and len(parts) >= 2 and parts[0] == "complementary":
        return str(parts[1])
    if sub in ("relaxation_set", "complementary_set") and parts:
        return str(parts[0])
    return None


def _path(parts) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


# ----------------------------------------------------------------------------- parsing
def _lits(d: Mapping[str, list]) -> tuple[tuple[str, tuple[int, ...]], ...]:
    return tuple((p.lower(), tuple(v)) for p, v in d.items())


def parse_relaxation_set(data: Mapping[str, Any]) -> tuple[RelaxationRule, ...]:
    return tuple(
        RelaxationRule(
            name=name,
            precond=_lits(r.get("precond", {})),
            pre_compute=tuple((p.lower(), (v[0], v[1])) for p, v in r.get("pre_compute", {}).items()),
            delete_objects=tuple(r.get("delete_objects", [])),
            delete_effects=_lits(r.get("delete_effects", {})),
            add_effects=_lits(r.get("add_effects", {})),
        )
        for name, r in data.items()
    )


def parse_complementary_set(data: Mapping[str, Any]) -> tuple[ComplementaryRule, ...]:
    return tuple(
        ComplementaryRule(p.lower(), tuple((tuple(c), tuple(m)) for c, m in zip(r["cond"], r["cmpl"])))
        for p, r in data.items()
    )


def classify_plain(data: Any) -> str | None:
    """``"relaxation"`` or ``"complementary"`` for a plain Flax dict, else None."""
    if not isinstance(data, dict) or not data:
        return None
    first = next(iter(data.values()))
    if isinstance(first, dict) and ("cond" in first or "cmpl" in first):
        return "complementary"
    if isinstance(first, dict) and ("precond" in first or "delete_objects" in first):
        return "relaxation"
    return None


#: a rule file larger than this is refused before it is parsed (shipped artifacts are a few KB)
MAX_FILE_BYTES = 1 << 20


def _read_json(path: Path) -> Any:
    """The JSON value of a rule file; every way it can fail is a :class:`RuleError` naming the file."""
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise RuleError(str(path), [_file_issue("unreadable", f"cannot read file: {exc.strerror}")]) from exc
    if len(raw) > MAX_FILE_BYTES:
        raise RuleError(str(path), [_file_issue("unreadable", f"file larger than {MAX_FILE_BYTES // 1024} KiB; a "
                                                              "rule file is a few KB (is this the right file?)")])
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RuleError(str(path), [_file_issue("unreadable", f"not UTF-8 text: byte {raw[exc.start]:#04x} at "
                                                              f"offset {exc.start} cannot be decoded")]) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise RuleError(str(path), [_file_issue("not-json", f"not valid JSON: {exc.msg} at line {exc.lineno}, "
                                                            f"column {exc.colno}")]) from exc
    except RecursionError:
        raise RuleError(str(path), [_file_issue("not-json", "not a rule file: JSON nested too deeply to read")]) \
            from None


def load_rules(path: str | Path, predicates: Mapping[str, int] | None = None,
               fingerprint: str | None = None) -> RuleSet:
    """Load an artifact or a plain Flax file; check it against ``predicates`` (name → arity).

    Raises :class:`RuleError` naming the file, rule and field of every problem found.  When
    ``fingerprint`` is given, an artifact written for another domain is refused.
    """
    path = Path(path)
    data = _read_json(path)
    return rules_from_json(data, str(path), predicates, fingerprint)


def rules_from_json(data: Any, source: str, predicates: Mapping[str, int] | None = None,
                    fingerprint: str | None = None) -> RuleSet:
    if isinstance(data, dict) and "format" in data or isinstance(data, dict) and "schema_version" in data:
        errors = schema_issues(data, None) or _pairing_issues(data["complementary"])
        if errors:
            raise RuleError(source, errors)
        rules = RuleSet(
            relaxation=tuple(parse_relaxation_set(level) for level in data["relaxation"]),
            complementary=parse_complementary_set(data["complementary"]),
            domain_name=data["domain"]["name"],
            fingerprint=data["domain"]["predicates_fingerprint"],
            provenance=data["provenance"], source=source,
            predicates=data["domain"].get("predicates"),
        )
        if rules.predicates is not None:
            own = predicates_fingerprint(rules.predicates.items())
            if own != rules.fingerprint:
                raise RuleError(source, [RuleIssue("fingerprint", None, f"domain.predicates: these predicates give "
                                                   f"fingerprint {own}, but the header says {rules.fingerprint}",
                                                   "domain.predicates")])
            if predicates is None:
                predicates = rules.predicates
        if fingerprint is not None and rules.fingerprint != fingerprint:
            raise RuleError(source, [RuleIssue(
                "fingerprint", None, f"domain.predicates_fingerprint: the file was written for domain "
                f"'{rules.domain_name}' with predicates {rules.fingerprint}, but this domain's predicates give "
                f"{fingerprint}", "domain.predicates_fingerprint")])
    else:
        kind = classify_plain(data)
        if kind is None:
            raise RuleError(source, [_file_issue("format", "neither a rule artifact (no 'format' field) nor a plain "
                                                           "Flax relaxation/complementary rule file (no 'precond' or "
                                                           "'cond' entries)")])
        sub = "relaxation_set" if kind == "relaxation" else "complementary_set"
        errors = schema_issues(data, sub)
        if not errors and kind == "complementary":
            errors = _pairing_issues(data)
        if errors:
            raise RuleError(source, errors)
        if kind == "relaxation":
            rules = RuleSet(relaxation=(parse_relaxation_set(data),), source=source,
                            provenance={"method": "plain-flax", "source": source})
        else:
            rules = RuleSet(complementary=parse_complementary_set(data), source=source,
                            provenance={"method": "plain-flax", "source": source})
    errors = rule_issues(rules, predicates)
    if errors:
        raise RuleError(source, errors)
    return rules


class RuleIssue(str):
    """One problem found in a rule file: the line that names it, and where it is.

    A ``str``, the very line ``llmflax rules validate`` prints and :class:`RuleError` lists (so
    ``RuleError.issues`` still reads, compares and joins as lines), that also carries:

    * ``kind``: ``"unreadable"`` (missing, unreadable, over 1 MiB, not UTF-8), ``"not-json"``,
      ``"format"`` (shape, arity, unbound variables, pairing), ``"unknown-predicate"`` (a name the
      domain lacks, often a typo), ``"duplicate"`` (same content as an earlier rule) or
      ``"fingerprint"`` (an artifact of another domain, or a header whose predicates do not give
      its fingerprint);
    * ``rule``: the rule's key (relaxation rule name or complementary predicate), None (or ``""``)
      for a problem of the header or of the whole file;
    * ``field``: where in the file, as the line spells it before its ``": "``
      (``relaxation[0].rule0.precond.onground``, ``domain.predicates_fingerprint``), None for a
      problem of the whole file.

    ``message`` is the line as a plain ``str``.  Issues compare and hash as their line.
    """

    kind: str
    rule: str | None
    field: str | None

    def __new__(cls, kind: str, rule: str | None, message: str, field: str | None = None) -> "RuleIssue":
        self = super().__new__(cls, message)
        self.__dict__.update(kind=kind, rule=rule, field=field)
        return self

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"RuleIssue is immutable (cannot set {name!r})")

    @property
    def message(self) -> str:
        return str.__str__(self)

    def __repr__(self) -> str:
        return f"RuleIssue(kind={self.kind!r}, rule={self.rule!r}, message={self.message!r}, field={self.field!r})"

    def __reduce__(self):
        return RuleIssue, (self.kind, self.rule, self.message, self.field)


def _file_issue(kind: str, message: str) -> RuleIssue:
    """A problem of the whole file (no rule, no field)."""
    return RuleIssue(kind, None, message)


def check_rules(rules: RuleSet, predicates: Mapping[str, int] | None = None) -> list[str]:
    """Semantic checks: pairing, variable binding, duplicates; names/arity when ``predicates``."""
    return [i.message for i in rule_issues(rules, predicates)]


class _Issues:
    """Collects the issues of one rule set, each tagged with the rule it is about."""

    def __init__(self, predicates: Mapping[str, int] | None):
        self.preds = {k.lower(): v for k, v in predicates.items()} if predicates is not None else None
        self.issues: list[RuleIssue] = []
        self.rule = ""

    def add(self, kind: str, where: str, what: str) -> None:
        """The issue ``where: what`` about the current rule (``where`` is its field)."""
        self.issues.append(RuleIssue(kind, self.rule, f"{where}: {what}", where))

    def literal(self, where: str, pred: str, idx: tuple[int, ...]) -> None:
        if self.preds is None:
            return
        if pred not in self.preds:
            self.add("unknown-predicate", where,
                     f"unknown predicate '{pred}' (the domain has: {', '.join(sorted(self.preds))})")
        elif len(idx) != self.preds[pred]:
            self.add("format", where, f"predicate '{pred}' takes {self.preds[pred]} argument(s), got {len(idx)} "
                                      f"index(es) {list(idx)}")

    def relaxation(self, r: RelaxationRule, base: str) -> None:
        if not r.precond:
            self.add("format", f"{base}.precond", "empty; a rule needs at least one precondition literal to bind x0")
        bound: set[int] = set()
        for p, idx in r.precond:
            self.literal(f"{base}.precond.{p}", p, idx)
            bound.update(idx)
        for p, (i, j) in r.pre_compute:
            self.literal(f"{base}.pre_compute.{p}", p, (i, j))
            if i not in bound:
                self.add("format", f"{base}.pre_compute.{p}", f"looks up from x{i}, which no precond (or earlier "
                                                              "pre_compute) binds")
            bound.add(j)
        for i in r.delete_objects:
            if i not in bound:
                self.add("format", f"{base}.delete_objects", f"x{i} is not bound by precond or pre_compute")
        for fieldname, items in (("delete_effects", r.delete_effects), ("add_effects", r.add_effects)):
            for p, idx in items:
                self.literal(f"{base}.{fieldname}.{p}", p, idx)
                unbound = [i for i in idx if i not in bound]
                if unbound:
                    self.add("format", f"{base}.{fieldname}.{p}",
                             f"variable(s) {', '.join(f'x{i}' for i in unbound)} not bound by precond or pre_compute")

    def complementary(self, r: ComplementaryRule) -> None:
        base = f"complementary.{r.predicate}"
        arity = self.preds.get(r.predicate) if self.preds is not None else None
        if self.preds is not None and r.predicate not in self.preds:
            self.add("unknown-predicate", base,
                     f"unknown predicate '{r.predicate}' (the domain has: {', '.join(sorted(self.preds))})")
        for n, (c, m) in enumerate(r.pairs):
            for fieldname, idx in (("cond", c), ("cmpl", m)):
                if not idx:
                    self.add("format", f"{base}.{fieldname}[{n}]", "empty index list")
                if arity is not None and any(i >= arity for i in idx):
                    self.add("format", f"{base}.{fieldname}[{n}]",
                             f"index out of range for '{r.predicate}' of arity {arity}: {list(idx)}")


def rule_issues(rules: RuleSet, predicates: Mapping[str, int] | None = None,
                relaxation_label: str = "relaxation[{level}]") -> list[RuleIssue]:
    """Every problem of ``rules`` as a :class:`RuleIssue` (see :func:`check_rules`)."""
    found = _Issues(predicates)
    for li, level in enumerate(rules.relaxation):
        seen: dict[str, str] = {}
        for r in level:
            found.rule = r.name
            base = f"{relaxation_label.format(level=li)}.{r.name}"
            found.relaxation(r, base)
            key = r.content_key()
            if key in seen:
                found.add("duplicate", base, f"duplicate of {seen[key]} (same content under another name)")
            else:
                seen[key] = r.name
    for r in rules.complementary:
        found.rule = r.predicate
        found.complementary(r)
    return found.issues


def _pairing_issues(data: Mapping[str, Any]) -> list[RuleIssue]:
    return [RuleIssue("format", p, f"complementary.{p}: cond has {len(r['cond'])} entries but cmpl has "
                                   f"{len(r['cmpl'])}; they pair up one to one", f"complementary.{p}")
            for p, r in data.items() if len(r["cond"]) != len(r["cmpl"])]


def _renamed(rs: RuleSet, renames: Mapping[str, str]) -> RuleSet:
    def rename(lits):
        return tuple((renames.get(p, p), idx) for p, idx in lits)

    return RuleSet(relaxation=tuple(tuple(
        RelaxationRule(r.name, rename(r.precond), rename(r.pre_compute), r.delete_objects,
                       rename(r.delete_effects), rename(r.add_effects)) for r in level) for level in rs.relaxation),
        complementary=tuple(ComplementaryRule(renames.get(r.predicate, r.predicate), r.pairs)
                            for r in rs.complementary), source=rs.source)


def _known_only(rs: RuleSet, known: set[str], name: str, dropped: list[str]) -> RuleSet:
    """``rs`` without the rules that name predicates outside ``known`` (listed in ``dropped``)."""
    levels = []
    for level in rs.relaxation:
        kept = []
        for r in level:
            bad = sorted({p for p, _ in r.literals()} - known)
            (dropped.append(f"{name}:{r.name} (unknown {', '.join(bad)})") if bad else kept.append(r))
        levels.append(tuple(kept))
    comp = []
    for r in rs.complementary:
        (comp.append(r) if r.predicate in known else dropped.append(f"{name}:{r.predicate} (unknown predicate)"))
    return RuleSet(relaxation=tuple(levels), complementary=tuple(comp), source=rs.source)


def artifact_from_flax(relaxation_files: list[str | Path], complementary_file: str | Path | None, *,
                       domain_name: str, predicates: Mapping[str, int], author: str, method: str,
                       source: str = "", notes: str = "", drop_unknown: bool = False,
                       renames: Mapping[str, str] | None = None) -> RuleSet:
    """Bundle plain Flax files (relaxation levels in order, one complementary file) into an artifact.

    ``renames`` maps predicate names of the files to the domain's (recorded in the notes); with
    ``drop_unknown``, rules still naming predicates the domain lacks are dropped (and listed in
    the notes) instead of failing validation.
    """
    known = {k.lower() for k in predicates}
    dropped: list[str] = []
    renames = {k.lower(): v.lower() for k, v in (renames or {}).items()}

    def read(f) -> RuleSet:
        rs = rules_from_json(_read_json(Path(f)), str(f))
        rs = _renamed(rs, renames) if renames else rs
        return _known_only(rs, known, Path(f).name, dropped) if drop_unknown else rs

    levels = []
    for f in relaxation_files:
        rs = read(f)
        if not rs.relaxation:
            raise RuleError(str(f), [_file_issue("format", "expected a relaxation rule file, found complementary "
                                                           "rules")])
        levels.append(rs.relaxation[0])
    comp: tuple[ComplementaryRule, ...] = ()
    if complementary_file is not None:
        rs = read(complementary_file)
        if rs.relaxation:
            raise RuleError(str(complementary_file), [_file_issue("format", "expected a complementary rule file, "
                                                                            "found relaxation rules")])
        comp = rs.complementary
    if renames:
        notes = (notes + " " if notes else "") + "Predicates renamed: " + ", ".join(
            f"{a} -> {b}" for a, b in renames.items()) + "."
    if dropped:
        notes = (notes + " " if notes else "") + "Dropped for naming predicates the domain lacks: " + "; ".join(dropped) + "."
    rules = RuleSet(
        relaxation=tuple(levels), complementary=comp, domain_name=domain_name,
        fingerprint=predicates_fingerprint(predicates.items()),
        provenance={"author": author, "method": method, "created": now_iso(), "source": source, "notes": notes},
        predicates={k.lower(): v for k, v in predicates.items()},
    )
    errors = rule_issues(rules, predicates)
    if errors:
        raise RuleError(", ".join(map(str, [*relaxation_files, complementary_file])), errors)
    return rules


def save_artifact(rules: RuleSet, path: str | Path) -> None:
    Path(path).write_text(json.dumps(rules.to_artifact(), indent=2) + "\n")


def now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()

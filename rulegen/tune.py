"""Rule tuning on sample problems (``llmflax rules tune``): ablate each rule, keep what pays.

    llmflax rules tune RULES.json|TAG --domain domain.pddl PROBLEM_OR_DIR... [--timeout 30]
                       [--scorer auto|gnn|uniform|relaxed] [--min-gain 0.05]
                       [-o tuned.json] [--report report.md] [--confirm]

The analysis lives here (variants, the decision, the tuned artifact and its report); the planner
that runs the variants is handed in by the caller (the command line builds an
:class:`~up_llmflax.planner.LLMFlaxPlanner` per variant), so this module sits below the loop.

Method.  The *baseline* is the full artifact; each other *variant* is the artifact without one
rule (each relaxation rule of each level, each complementary rule).  Every variant runs on every
sample problem with the same planner settings and the same timeout, variants side by side per
problem in a rotating order (so a burst of machine load hits all variants alike, not one).  A
run counts as solved only when its plan validates on the full task.

Decision (:func:`decide`, a pure function of the measurements).  A rule is dropped when its
removal

* does not lower the number of problems solved, and
* lowers the mean time over the problems both solved by at least ``min_gain`` (relative), or
  keeps that time equal (within ``min_gain``) while lowering the objects kept in Step 3.

Everything else is kept, ties included, and a rule with no problem solved by both variants is
kept for lack of evidence.  Candidates are taken greedily, largest time gain first; the last
relaxation rule of a level is never dropped (the decision says so).  Effects are measured one
rule at a time; ``--confirm`` runs the tuned set against the original once more, to catch
interactions.  With a handful of problems and shared machines the numbers are noisy: the report
gives per-problem times, medians and the number of problems, and ``min_gain`` is the noise
band below which a difference counts as a tie.
"""

from __future__ import annotations

import logging
import re
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from up_llmflax.errors import LLMFlaxError, TuneError
from up_llmflax.results import PlanningResult, Status
from up_llmflax.rules import RuleSet, load_rules
from up_llmflax.rules.artifact import now_iso
from up_llmflax.shipped import artifacts_for
from up_llmflax.task import predicates_fingerprint
from up_llmflax.task.from_pddl import domain_signature, domain_task
from up_llmflax.task.validate import check_plan

from .analytic import static_predicates

log = logging.getLogger("llmflax.tune_rules")

BASELINE = "baseline"


# ----------------------------------------------------------------------------- variants
@dataclass(frozen=True)
class Variant:
    """The artifact, or the artifact without one rule."""

    name: str                       # "baseline", "relaxation[0].rule0", "complementary.upto", "group.upto+downto"
    rules: RuleSet
    kind: str = BASELINE            # "baseline" | "relaxation" | "complementary" | "group" (complementary rules)
    level: int | None = None        # relaxation level of the removed rule
    rule: str | None = None         # relaxation rule name or complementary predicate


def without(rules: RuleSet, kind: str, rule: str, level: int | None = None) -> RuleSet:
    """``rules`` minus one relaxation rule (of ``level``) or one complementary rule."""
    if kind == "relaxation":
        relaxation = tuple(tuple(r for r in lv if not (li == level and r.name == rule))
                           for li, lv in enumerate(rules.relaxation))
        complementary = rules.complementary
    elif kind == "complementary":
        relaxation = rules.relaxation
        complementary = tuple(r for r in rules.complementary if r.predicate != rule)
    elif kind == "group":  # several complementary rules at once: "upto+downto+leftto+rightto"
        relaxation = rules.relaxation
        gone = set(rule.split("+"))
        complementary = tuple(r for r in rules.complementary if r.predicate not in gone)
    else:
        raise TuneError(f"unknown rule kind {kind!r}")
    return RuleSet(relaxation=relaxation, complementary=complementary, domain_name=rules.domain_name,
                   fingerprint=rules.fingerprint, provenance=rules.provenance, source=rules.source,
                   predicates=rules.predicates)


def variants(rules: RuleSet, groups: Sequence[Sequence[str]] = ()) -> list[Variant]:
    """The baseline, then one variant per relaxation rule and per complementary rule, then one per
    group of complementary rules removed together (rules that stand in for each other, such as
    mirror relations, are each redundant alone: only removing the group shows what they cost)."""
    out = [Variant(BASELINE, rules)]
    for li, level in enumerate(rules.relaxation):
        for r in level:
            out.append(Variant(f"relaxation[{li}].{r.name}", without(rules, "relaxation", r.name, li),
                               "relaxation", li, r.name))
    for r in rules.complementary:
        out.append(Variant(f"complementary.{r.predicate}", without(rules, "complementary", r.predicate),
                           "complementary", None, r.predicate))
    have = {r.predicate for r in rules.complementary}
    for g in groups:
        members = [p for p in g if p in have]
        if len(members) >= 2:
            key = "+".join(members)
            out.append(Variant(f"group.{key}", without(rules, "group", key), "group", None, key))
    return out


def structure_groups(rules: RuleSet, domain: str | Path) -> list[list[str]]:
    """Complementary rules over *static* binary predicates with the same argument types (grid
    directions, road kinds): candidates that are redundant with each other."""
    task = domain_task(domain)
    static = static_predicates(task)
    by_sig: dict[tuple, list[str]] = {}
    for r in rules.complementary:
        sig = task.predicates.get(r.predicate)
        if r.predicate in static and sig is not None and len(sig) == 2:
            by_sig.setdefault(tuple(sig), []).append(r.predicate)
    return [ps for ps in by_sig.values() if len(ps) >= 2]


# ----------------------------------------------------------------------------- measuring
@dataclass(frozen=True)
class Run:
    """One variant on one problem."""

    variant: str
    problem: str
    solved: bool
    seconds: float
    status: str = ""
    stage: str = ""
    objects: Mapping[str, int] = field(default_factory=dict)  # stage -> objects of its last attempt
    total_objects: int = 0

    @property
    def step3_objects(self) -> int | None:
        return self.objects.get("step3")

    def to_json(self) -> dict:
        return {"variant": self.variant, "problem": self.problem, "solved": self.solved,
                "seconds": round(self.seconds, 3), "status": self.status, "stage": self.stage,
                "objects": dict(self.objects), "total_objects": self.total_objects}


def interleaved(names: Sequence[str], i: int) -> list[str]:
    """The variants' order on problem ``i``: rotated by one per problem."""
    k = i % len(names) if names else 0
    return list(names[k:]) + list(names[:k])


def measure(variant_list: Sequence[Variant], problems: Sequence[tuple[str, Any]], timeout: float,
            make_planner: Callable[[RuleSet], Any], progress: Callable[[Run], None] | None = None,
            clock: Callable[[], float] = time.monotonic) -> list[Run]:
    """Run every variant on every problem (``(name, Task)`` pairs), variants interleaved per problem.

    ``make_planner(rules)`` returns an object with ``solve_task(task, timeout=...)`` giving a
    :class:`~up_llmflax.results.PlanningResult` (an :class:`~up_llmflax.planner.LLMFlaxPlanner`,
    or a scripted stand-in in tests).
    """
    planners = {v.name: make_planner(v.rules) for v in variant_list}
    by_name = {v.name: v for v in variant_list}
    runs = []
    for i, (pname, task) in enumerate(problems):
        for vname in interleaved(list(by_name), i):
            t0 = clock()
            res: PlanningResult = planners[vname].solve_task(task, timeout=timeout)
            secs = clock() - t0
            solved = res.status == Status.SOLVED and res.plan is not None and check_plan(task, res.plan).valid
            if res.plan is not None and not solved:
                log.warning("%s on %s: returned a plan that does not validate; counted as unsolved", vname, pname)
            run = Run(vname, pname, solved, secs, str(res.status), str(res.stage or ""), res.last_objects(),
                      res.total_objects)
            runs.append(run)
            log.info("%s %s: %s in %.2fs (stage %s, objects %s)", pname, vname, run.status, secs, run.stage,
                     run.objects)
            if progress is not None:
                progress(run)
    return runs


# ----------------------------------------------------------------------------- summary and decision
@dataclass(frozen=True)
class Summary:
    variant: str
    problems: int
    solved: int
    median_seconds: float | None      # over the problems this variant solved
    mean_seconds: float | None
    median_step3_objects: float | None

    @property
    def success_rate(self) -> float:
        return self.solved / self.problems if self.problems else 0.0

    def to_json(self) -> dict:
        r = lambda x: None if x is None else round(x, 3)  # noqa: E731
        return {"problems": self.problems, "solved": self.solved, "success_rate": round(self.success_rate, 3),
                "median_seconds": r(self.median_seconds), "mean_seconds": r(self.mean_seconds),
                "median_step3_objects": r(self.median_step3_objects)}


def _runs_of(runs: Sequence[Run], variant: str) -> dict[str, Run]:
    return {r.problem: r for r in runs if r.variant == variant}


def summarize(runs: Sequence[Run], variant: str) -> Summary:
    mine = list(_runs_of(runs, variant).values())
    solved = [r.seconds for r in mine if r.solved]
    step3 = [r.step3_objects for r in mine if r.step3_objects is not None]
    return Summary(variant, len(mine), len(solved), statistics.median(solved) if solved else None,
                   statistics.mean(solved) if solved else None, statistics.median(step3) if step3 else None)


@dataclass(frozen=True)
class Decision:
    variant: str
    kind: str
    level: int | None
    rule: str
    action: str                     # "drop" | "keep"
    reason: str
    solved_without: int = 0
    solved_with: int = 0
    common: int = 0                 # problems solved both with and without the rule
    mean_with: float | None = None  # mean time over the common problems, full artifact
    mean_without: float | None = None
    gain: float | None = None       # relative time saved by removing the rule (positive: faster without)
    step3_with: float | None = None  # mean Step 3 objects over the common problems (where both reached it)
    step3_without: float | None = None

    def to_json(self) -> dict:
        r = lambda x: None if x is None else round(x, 4)  # noqa: E731
        return {"variant": self.variant, "kind": self.kind, "level": self.level, "rule": self.rule,
                "action": self.action, "reason": self.reason, "solved_with": self.solved_with,
                "solved_without": self.solved_without, "common_solved": self.common,
                "mean_seconds_with": r(self.mean_with), "mean_seconds_without": r(self.mean_without),
                "relative_gain": r(self.gain), "step3_objects_with": r(self.step3_with),
                "step3_objects_without": r(self.step3_without)}


def _evidence(base: Mapping[str, Run], var: Mapping[str, Run]) -> dict:
    common = sorted(p for p in base if p in var and base[p].solved and var[p].solved)
    ev: dict[str, Any] = {"solved_with": sum(r.solved for r in base.values()),
                          "solved_without": sum(r.solved for r in var.values()), "common": len(common)}
    if common:
        tb = statistics.mean(base[p].seconds for p in common)
        tv = statistics.mean(var[p].seconds for p in common)
        ev.update(mean_with=tb, mean_without=tv, gain=(tb - tv) / tb if tb > 0 else 0.0)
        both3 = [p for p in common if base[p].step3_objects is not None and var[p].step3_objects is not None]
        if both3:
            ev.update(step3_with=statistics.mean(base[p].step3_objects for p in both3),
                      step3_without=statistics.mean(var[p].step3_objects for p in both3))
    return ev


def _verdict(ev: dict, n: int, min_gain: float, min_seconds: float) -> tuple[str, str]:
    """("keep" or "drop", why) for one variant's evidence, before the per-level guard."""
    sw, swo, gain = ev["solved_with"], ev["solved_without"], ev.get("gain")
    if gain is not None and abs(ev["mean_with"] - ev["mean_without"]) < min_seconds:
        gain = 0.0  # inside the absolute noise floor: a tie (ev keeps the measured gain)
    if swo < sw:
        return "keep", f"removing it lowers the success rate ({sw} -> {swo} of {n} solved)"
    if not ev["common"]:
        return "keep", "no problem solved both with and without it: no evidence to drop it"
    times = f"{ev['mean_with']:.2f}s -> {ev['mean_without']:.2f}s"
    if gain >= min_gain:
        return "drop", (f"without it: same or higher success ({sw} -> {swo}), mean time over the "
                        f"{ev['common']} problem(s) solved by both {times} ({gain:+.0%} saved, at least {min_gain:.0%})")
    if gain > -min_gain and "step3_with" in ev and ev["step3_without"] < ev["step3_with"]:
        return "drop", (f"without it: same or higher success ({sw} -> {swo}), time equal within "
                        f"{min_gain:.0%} or {min_seconds:g}s ({times}) and fewer objects kept in Step 3 "
                        f"({ev['step3_with']:.1f} -> {ev['step3_without']:.1f})")
    if gain > -min_gain:
        return "keep", (f"tie: time equal within {min_gain:.0%} or {min_seconds:g}s ({times}) and no fewer objects "
                        "in Step 3")
    return "keep", f"removing it makes planning slower ({gain:+.0%} time saved)"


def decide(runs: Sequence[Run], variant_list: Sequence[Variant], min_gain: float = 0.05,
           min_seconds: float = 0.0) -> list[Decision]:
    """Greedy keep/drop decisions from the measurements (pure: no planning happens here).

    ``variant_list`` supplies the rule behind each variant (and the artifact's levels, so the
    last relaxation rule of a level is kept).  A time difference under ``min_seconds`` (absolute,
    mean over the common problems) is a tie however large it is relatively: on sub-second
    problems timer noise alone exceeds any relative band.  Returns one decision per rule, in
    artifact order.
    """
    base = _runs_of(runs, BASELINE)
    if not base:
        raise TuneError("no baseline runs: nothing to compare the ablations against")
    rules = next((v.rules for v in variant_list if v.kind == BASELINE), None)
    pending = []
    for v in variant_list:
        if v.kind == BASELINE:
            continue
        ev = _evidence(base, _runs_of(runs, v.name))
        pending.append((v, *_verdict(ev, len(base), min_gain, min_seconds), ev))
    # greedy: the strongest candidates first (largest time gain), so a level's last rule goes to the best
    order = sorted(range(len(pending)), key=lambda i: -(pending[i][3].get("gain") or 0.0)
                   if pending[i][1] == "drop" else float("inf"))
    left = {li: {r.name for r in lv} for li, lv in enumerate(rules.relaxation)} if rules is not None else {}
    final: dict[int, tuple[str, str]] = {}
    for i in order:
        v, verdict, why, ev = pending[i]
        if verdict == "drop" and v.kind == "relaxation":
            if left.get(v.level, set()) == {v.rule}:
                verdict, why = "keep", (f"kept although the numbers say drop ({why}): it is the last relaxation "
                                        f"rule of level {v.level}, and dropping it would empty the level (drop it by hand "
                                        "if that is what you want)")
            else:
                left[v.level].discard(v.rule)
        final[i] = (verdict, why)
    out = []
    for i, (v, _, _, ev) in enumerate(pending):
        verdict, why = final[i]
        out.append(Decision(v.name, v.kind, v.level, str(v.rule), verdict, why, ev["solved_without"],
                            ev["solved_with"], ev["common"], ev.get("mean_with"), ev.get("mean_without"),
                            ev.get("gain"), ev.get("step3_with"), ev.get("step3_without")))
    return out


def apply_decisions(rules: RuleSet, decisions: Sequence[Decision]) -> RuleSet:
    """``rules`` without every rule decided ``drop`` (levels left empty are removed)."""
    out = rules
    for d in decisions:
        if d.action == "drop":
            out = without(out, d.kind, d.rule, d.level)
    levels = tuple(lv for lv in out.relaxation if lv)
    return RuleSet(relaxation=levels, complementary=out.complementary, domain_name=out.domain_name,
                   fingerprint=out.fingerprint, provenance=out.provenance, source=out.source,
                   predicates=out.predicates)


def tuned_artifact(rules: RuleSet, decisions: Sequence[Decision], tuning: Mapping[str, Any],
                   source: str) -> RuleSet:
    """The tuned :class:`RuleSet` with the evidence in its provenance."""
    tuned = apply_decisions(rules, decisions)
    dropped = [d for d in decisions if d.action == "drop"]
    flagged = [d for d in decisions if d.action == "keep" and d.reason.startswith("kept although")]
    n = len(tuning.get("problems", []))
    notes = (f"Tuned by ablation on {n} sample problem(s), timeout {tuning.get('timeout')}s, scorer "
             f"{tuning.get('scorer')}, min gain {tuning.get('min_gain')}, min seconds "
             f"{tuning.get('min_seconds')}. ")
    notes += ("Dropped: " + "; ".join(f"{d.variant} ({d.reason})" for d in dropped) + "."
              if dropped else "Nothing dropped: no rule's removal paid off.")
    if flagged:
        notes += " " + " ".join(f"{d.variant}: {d.reason}." for d in flagged)
    notes += " Small samples are noisy: see tuning.runs for the per-problem numbers."
    prov = {"author": "llmflax rules tune", "method": "tuned", "created": now_iso(), "source": source,
            "notes": notes, "original_provenance": dict(rules.provenance), "tuning": dict(tuning)}
    return RuleSet(relaxation=tuned.relaxation, complementary=tuned.complementary, domain_name=rules.domain_name,
                   fingerprint=rules.fingerprint, provenance=prov, source=source, predicates=rules.predicates)


# ----------------------------------------------------------------------------- report
def _f(x: float | None, fmt: str = "{:.2f}") -> str:
    return "-" if x is None else fmt.format(x)


def _labels(problems: Sequence[str]) -> list[str]:
    """Short column labels: file stems when they are unique, else the names as given."""
    stems = [Path(p).stem for p in problems]
    return stems if len(set(stems)) == len(stems) else list(problems)


def report_markdown(tuning: Mapping[str, Any], decisions: Sequence[Decision], runs: Sequence[Run],
                    variant_names: Sequence[str], confirm: Sequence[Run] = ()) -> str:
    problems = list(tuning["problems"])
    lines = [f"# Rule tuning: {tuning['source']}", "",
             f"{len(problems)} sample problem(s), timeout {tuning['timeout']} s, scorer `{tuning['scorer']}`, "
             f"min gain {tuning['min_gain']:.0%} and {tuning.get('min_seconds', 0):g} s, {len(variant_names)} "
             f"variants (the full artifact and one per rule removed), interleaved per problem. "
             f"Wall time {tuning.get('wall_seconds', 0):.0f} s.", "",
             "Times are wall seconds of `solve_task` (scoring included); SR counts plans that validate on the "
             "full task. With this few problems a difference under the min gain is noise.", "",
             "## Variants", "",
             "| variant (rule removed) | SR | median time (solved) | mean time (solved) | median Step 3 objects | "
             + " | ".join(_labels(problems)) + " |",
             "|---|---|---|---|---|" + "---|" * len(problems)]
    for v in variant_names:
        s = summarize(runs, v)
        per = _runs_of(runs, v)
        cells = [(f"{per[p].seconds:.2f}" if per[p].solved else f"✗ {per[p].status}") +
                 (f" ({per[p].step3_objects})" if per[p].step3_objects is not None else "")
                 if p in per else "" for p in problems]
        lines.append(f"| {v} | {s.success_rate:.2f} ({s.solved}/{s.problems}) | {_f(s.median_seconds)} | "
                     f"{_f(s.mean_seconds)} | {_f(s.median_step3_objects, '{:.0f}')} | " + " | ".join(cells) + " |")
    lines += ["", "Per-problem cells: seconds (Step 3 objects of the last Step 3 attempt), or ✗ and the status.",
              "", "## Decisions", "", "| rule | decision | gain (time saved) | reason |", "|---|---|---|---|"]
    for d in decisions:
        lines.append(f"| {d.variant} | **{d.action}** | {_f(d.gain, '{:+.0%}')} | {d.reason} |")
    if confirm:
        lines += ["", "## Confirmation (tuned set vs original)", "", "| variant | SR | median time | mean time | "
                  + " | ".join(_labels(problems)) + " |", "|---|---|---|---|" + "---|" * len(problems)]
        for v in dict.fromkeys(r.variant for r in confirm):
            s = summarize(confirm, v)
            per = _runs_of(confirm, v)
            cells = [(f"{per[p].seconds:.2f}" if per[p].solved else "✗") if p in per else "" for p in problems]
            lines.append(f"| {v} | {s.success_rate:.2f} ({s.solved}/{s.problems}) | {_f(s.median_seconds)} | "
                         f"{_f(s.mean_seconds)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- inputs
def _natural(path: Path):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def sample_problems(specs: Sequence[str], domain: str | Path) -> list[Path]:
    """Problem files from files and directories (``*.pddl`` except domain files, natural order)."""
    out: list[Path] = []
    dom = Path(domain).resolve()
    for spec in specs:
        p = Path(spec)
        if p.is_dir():
            found = sorted((f for f in p.glob("*.pddl") if f.resolve() != dom and "domain" not in f.name),
                           key=_natural)
            if not found:
                raise TuneError(f"{p}: no problem files (*.pddl) in this directory")
            out += found
        elif p.is_file():
            out.append(p)
        else:
            raise TuneError(f"{p}: no such problem file or directory")
    return out


def resolve_rules(spec: str, domain: str | Path) -> tuple[RuleSet, str]:
    """A rule file, or a shipped tag matched by the domain's predicate fingerprint; and its source label."""
    try:
        name, sig = domain_signature(domain)
    except LLMFlaxError as exc:
        raise TuneError(str(exc)) from exc
    arity = {p: len(t) for p, t in sig.items()}
    fingerprint = predicates_fingerprint(arity.items())
    if spec.endswith(".json") or Path(spec).is_file():
        path, source = Path(spec), spec
    else:
        shipped = artifacts_for(fingerprint)
        matches = [a for a in shipped if a.tag == spec]
        if not matches:
            raise TuneError(f"rules {spec!r}: neither a file nor a shipped tag for domain '{name}' (predicates "
                            f"{fingerprint}); shipped tags: {', '.join(a.tag for a in shipped) or 'none'}")
        path, source = matches[0].path, f"shipped:{spec}"
    try:
        rules = load_rules(path, arity, fingerprint)
    except LLMFlaxError as exc:
        raise TuneError(str(exc)) from exc
    if rules.empty:
        raise TuneError(f"{spec}: the artifact holds no rules; nothing to tune")
    if rules.fingerprint is None:  # a plain Flax file: give the tuned artifact the domain's header
        rules = RuleSet(relaxation=rules.relaxation, complementary=rules.complementary, domain_name=name,
                        fingerprint=fingerprint, provenance=rules.provenance, source=rules.source,
                        predicates=arity)
    return rules, source


# ----------------------------------------------------------------------------- driver
@dataclass
class TuneOutcome:
    rules: RuleSet
    tuned: RuleSet
    decisions: list[Decision]
    runs: list[Run]
    confirm: list[Run]
    tuning: dict
    report: str


def tune(rules: RuleSet, problems: Sequence[tuple[str, Any]], *, timeout: float, scorer: str, min_gain: float,
         source: str, make_planner: Callable[[RuleSet], Any], min_seconds: float = 0.0,
         confirm: bool = False, progress: Callable[[Run], None] | None = None,
         clock: Callable[[], float] = time.monotonic, groups: Sequence[Sequence[str]] = ()) -> TuneOutcome:
    """Measure, decide, build the tuned artifact and the report (``problems``: ``(name, Task)`` pairs)."""
    if not problems:
        raise TuneError("no sample problems")
    t0 = time.monotonic()
    vl = variants(rules, groups)
    runs = measure(vl, problems, timeout, make_planner, progress, clock)
    decisions = decide(runs, vl, min_gain, min_seconds)
    names = [v.name for v in vl]
    tuning: dict[str, Any] = {
        "problems": [p for p, _ in problems], "timeout": timeout, "scorer": scorer, "min_gain": min_gain,
        "min_seconds": min_seconds, "source": source, "groups": [list(g) for g in groups],
        "order": "variants interleaved per problem (rotated by one each problem)",
        "variants": {n: summarize(runs, n).to_json() for n in names},
        "decisions": [d.to_json() for d in decisions],
        "runs": [r.to_json() for r in runs],
    }
    tuned = tuned_artifact(rules, decisions, {**tuning, "wall_seconds": 0.0}, source)
    confirm_runs: list[Run] = []
    if confirm and any(d.action == "drop" for d in decisions):
        pair = [Variant("original", rules), Variant("tuned", tuned)]
        confirm_runs = measure(pair, problems, timeout, make_planner, progress, clock)
        o, t = summarize(confirm_runs, "original"), summarize(confirm_runs, "tuned")
        tuning["confirmation"] = {"original": o.to_json(), "tuned": t.to_json(),
                                  "runs": [r.to_json() for r in confirm_runs]}
        if t.solved < o.solved:
            log.warning("confirmation: the tuned set solved %d of %d problems, the original %d; the rules interact "
                        "(or noise): check the report before using it", t.solved, t.problems, o.solved)
            tuning["confirmation"]["warning"] = "the tuned set solved fewer sample problems than the original"
    tuning["wall_seconds"] = round(time.monotonic() - t0, 1)
    tuned = tuned_artifact(rules, decisions, tuning, source)
    report = report_markdown(tuning, decisions, runs, names, confirm_runs)
    return TuneOutcome(rules, tuned, decisions, runs, confirm_runs, tuning, report)

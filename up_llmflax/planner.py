"""The configured planner behind both the UP engine and the command line (the composition root).

``LLMFlaxPlanner(**params)`` checks every parameter once (unknown names and bad values are a
:class:`ConfigError` naming them); ``solve_task`` resolves rules and scorer for the task's domain
and runs the loop.
"""

from __future__ import annotations

import inspect
import logging
import math
import os
import threading
import time
from dataclasses import fields, replace
from pathlib import Path
from typing import Any, Mapping

import scorers
from rulegen.analytic import synthesize_task
from scorers.base import Scorer

from .errors import ConfigError, LLMError, RuleError
from .llm import BACKENDS, DEFAULT_BACKEND, make_backend
from .loop import CONFIGS, Budget, configuration, run_loop
from .parallel import STAGE, FullTaskRun, StoppableSubtasks, check_parallel
from .planners import PLANNERS, make_planner
from .planners.fast_downward import COMPANION_MEMORY_MIB, LEAD_SHARE, FastDownward
from .recovery import RECOVERY, RecoveryPolicy, make_recovery
from .results import Attempt, PlanningResult, Status
from .rules import EMPTY_RULES, RuleSet, load_rules
from .shipped import artifacts_for, models_for
from .task import Task

log = logging.getLogger(__name__)

DEFAULTS: dict[str, Any] = {
    "config": "flax",
    # auto: the first artifact shipped for the domain (by predicate fingerprint), else rules synthesized
    # in-process from the domain's actions (as rules generate --source analytic makes them, cached per domain)
    "rules": "auto",        # auto | none | <tag of a shipped artifact, e.g. manual> | <path> | RuleSet
    # auto: a shipped GNN trained on top of the relaxed scorer (features "relaxed": MazeNamo's
    # relaxed-gnn), else relaxed (training-free); gnn when scorer_model is given; config full: llm.
    # Relaxed rather than a plain shipped GNN because on problems generated for tuning (our own
    # seeds, not the dev sets) it solved as many or more in one interleaved run: SokomindPlus 15x15
    # 8/8 vs 7/8, 20x20 4/6 vs 4/6, DifficultLogistics 4/5 vs 4/5, MazeNamo 12x12 9/10 vs 9/10,
    # 15x15 10/10 vs 10/10 (median 1.4 s vs 2.6 s).  MazeNamo's relaxed-gnn against relaxed, same
    # kind of run: 12x12/15x15 loop-hard 11-5-1 (median 0.76 s vs 2.09 s), 12x12 any 4-24-2.
    # scorer="gnn" uses the plain shipped model.
    "scorer": "auto",       # auto | a name of scorers.SCORERS | a Scorer
    "scorer_model": None,   # path of a GNN model file (implies scorer gnn)
    "scorer_options": None,
    "timeout": 300.0,       # used when solve() is given no timeout
    "planner": "fast-downward",  # the sub-task planner (a name of up_llmflax.planners.PLANNERS)
    # lama-first with type-based exploration (planners.fast_downward.SEARCH_ALIASES): on generated
    # SokomindPlus 15x15 problems (our seeds) the loop 5-7-1 against lama-first, median 6.0 s against
    # 10.7 s; on MazeNamo train_10x10 1-28-1
    "fd_alias": "lama-first-typed",
    "fd_search": None,
    "fd_translate_options": (),
    "fd_fork_translator": True,  # FD's translator in a fork of this process (False: a fresh Python each call)
    "fd_grounder": "direct",  # who grounds a sub-task for FD's search: "direct" (ours, as FD's input) or "translator"
    # a second FD search raced against fd_alias/fd_search on the same grounding of a pruned set, the
    # first to settle it (a plan, or a proof there is none) wins (e.g. fast_downward.COMPANION_SEARCH);
    # off: on generated problems it changed little (SokomindPlus 0-12-0, MazeNamo 15x15 1-4-1;
    # docs/BENCHMARKS.md, "companion search")
    "fd_companion": None,
    "fd_companion_memory": COMPANION_MEMORY_MIB,  # MiB the companion may take (it ends there, out of memory)
    # a search run first on the full task, for fd_lead_share of its call's time in CPU seconds, the
    # main search (fd_alias/fd_search) then on the same grounding (e.g. "cea-typed"); off
    "fd_lead": None,
    "fd_lead_share": LEAD_SHARE,
    "seed": 0,              # the LLM's sampling seed unless llm gives one
    "margin": 0.3,          # seconds kept back from the timeout to build the result
    # 2: plain Fast Downward on the full task beside the loop (a second core), the first answer wins
    "parallel": 1,
    # ---- the LLM stages (config "full" turns them all on)
    "llm": None,            # {"backend": "ollama" (default) | "openai" | "llama-cpp", "model": ..., "url": ..., ...}
    "recovery": None,       # Stage 2: False | True (= "gated") | a design of RECOVERY; None: on for "full"
    "recovery_t_llm": 5.0,
    "recovery_t_replan_min": 1.0,
    "recovery_t_step2_min": 5.0,
    "recovery_replan_cap_fraction": 0.15,
    "scorer_time_fraction": 0.25,  # an LLM scorer's call gets at most this share of the timeout
    **{f.name: f.default for f in fields(Budget)},
}


_ANALYTIC: dict[str, RuleSet] = {}
_ANALYTIC_LOCK = threading.Lock()


def analytic_rules(task: Task) -> RuleSet:
    """Rules synthesized from ``task``'s domain by :func:`rulegen.analytic.synthesize_task` (what
    ``llmflax rules generate --source analytic`` writes), made once per domain in this process."""
    key = task.domain_digest()
    with _ANALYTIC_LOCK:
        hit = _ANALYTIC.get(key)
        if hit is not None:
            return hit
        t0 = time.monotonic()
        name = task.domain_name or "this problem's domain"
        try:
            rules, _ = synthesize_task(task, f"domain '{name}', analysed in-process")
        except Exception:  # a bug of the analysis must not cost the user the problem
            log.exception("analysing the actions of %s failed: planning without rules", name)
            rules = EMPTY_RULES
        rules = replace(rules, source=f"analytic (in-process, {task.predicates_fingerprint()})") \
            if not rules.empty else rules
        log.info("no rule artifact ships for %s (predicates %s): rules synthesized from its actions in %.3fs "
                 "(%d relaxation level(s), %d complementary); write them to a file with: llmflax rules generate "
                 "--source analytic domain.pddl", name, task.predicates_fingerprint(), time.monotonic() - t0,
                 len(rules.relaxation), len(rules.complementary))
        _ANALYTIC[key] = rules
        return rules


def _is_rule_file(spec: Any) -> bool:
    """True when the ``rules`` parameter names a file rather than a tag or keyword."""
    return isinstance(spec, (str, Path)) and (str(spec).endswith(".json") or Path(spec).is_file())


def _looks_like_path(spec: str) -> bool:
    return "/" in spec or os.sep in spec or spec.startswith(".")


def _domain(task: Task) -> str:
    """How messages name the task's domain (a UP problem carries no domain name)."""
    return f"domain '{task.domain_name}'" if task.domain_name else "this problem's domain"


def _number(p: Mapping[str, Any], key: str, *, positive: bool) -> float:
    value = p[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value < 0 or (positive and value == 0):
        raise ConfigError(f"{key}: must be a {'positive' if positive else 'non-negative'} finite number of "
                          f"seconds, got {value!r}")
    return float(value)


_TRUE, _FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")


def _budget_value(key: str, kind: str, value: Any) -> bool | int | float:
    """A budget parameter as its field's type (``kind``: "bool", "int" or "float"): a flag takes a
    bool or true/false (any case), a number an int, float or numeric string (``inf`` too), a
    count a whole number in any of those forms; anything else is a ConfigError."""
    if kind == "bool":
        if isinstance(value, bool):
            return value
        text = str(value).strip().lower() if isinstance(value, (str, int)) else None
        if text in _TRUE or text in _FALSE:
            return text in _TRUE
        raise ConfigError(f"{key}: must be true or false, got {value!r}")
    number = None
    if not isinstance(value, bool):
        try:
            number = float(value)
        except (TypeError, ValueError):
            pass
    if number is None:
        raise ConfigError(f"{key}: must be a number, got {value!r}")
    if kind == "int":
        if not number.is_integer():
            raise ConfigError(f"{key}: must be a whole number, got {value!r}")
        return int(number)
    return number


#: :func:`rule_choice`'s answer for rules synthesized in-process from the domain's actions
ANALYTIC = "analytic (in-process)"


def rule_choice(params: Mapping[str, Any], task: Task) -> RuleSet | str | None:
    """What the ``rules`` parameter picks for ``task``'s domain, without loading anything: None
    (no rules), a RuleSet given as such, :data:`ANALYTIC`, or the path of a rule file.  Raises
    :class:`RuleError` for a tag or path that names nothing."""
    p = {**DEFAULTS, **params}
    spec = p["rules"]
    if p["config"] not in ("flax", "full", "paper") or str(spec) == "none":
        return None
    if isinstance(spec, RuleSet):
        return spec
    spec_s = str(spec)
    if _is_rule_file(spec):
        return spec_s
    if _looks_like_path(spec_s):
        raise RuleError(spec_s, ["no such rule file (a shipped tag has no '/' in it)"])
    fingerprint = task.predicates_fingerprint()
    shipped = artifacts_for(fingerprint)
    if spec_s == "auto" and p["config"] == "full":
        # rules a language model wrote: generated here (llm-*) or transcribed from the paper (paper-*)
        generated = [a for a in shipped if a.tag.startswith(("llm", "paper-"))]
        if not generated:  # "full" promises rules of a language model, never hand-written ones
            raise RuleError("rules='auto'", [
                f"config 'full' needs an LLM-generated rule artifact and none ships for {_domain(task)} "
                f"(predicates {fingerprint}; shipped: {', '.join(a.tag for a in shipped) or 'none'}); make one with "
                "llmflax rules generate domain.pddl and pass rules=PATH (or --rules PATH)"])
        shipped = generated
    if spec_s == "auto":
        if not shipped:
            return ANALYTIC
        chosen = shipped[0]
    else:
        matches = [a for a in shipped if a.tag == spec_s]
        if not matches:
            have = ", ".join(a.tag for a in shipped) or "none"
            raise RuleError(f"rules={spec_s!r}", [
                f"no shipped artifact tagged '{spec_s}' for {_domain(task)} "
                f"(predicates {fingerprint}); shipped tags for it: {have}"])
        chosen = matches[0]
    log.info("rules: %s", chosen.path)
    return str(chosen.path)


def model_choice(params: Mapping[str, Any], task: Task) -> Path | None:
    """The GNN model file the ``scorer`` parameters pick for ``task``'s domain (None: no GNN)."""
    p = {**DEFAULTS, **params}
    spec = p["scorer"]
    if p["config"] == "pure" or isinstance(spec, Scorer) or spec not in ("auto", "gnn", "combined") or \
            (spec == "auto" and p["config"] == "full"):
        return None
    if p["scorer_model"] is not None:
        return Path(p["scorer_model"])
    shipped = models_for(task.predicates_fingerprint())
    if spec == "auto":  # a shipped model that refines the relaxed scorer, else that scorer itself (see DEFAULTS)
        shipped = [m for m in shipped if "relaxed" in m.features]
    return shipped[0].path if shipped else None


class LLMFlaxPlanner:
    def __init__(self, **params: Any):
        unknown = sorted(set(params) - set(DEFAULTS))
        if unknown:
            raise ConfigError(f"unknown parameter(s) {', '.join(map(repr, unknown))}; "
                              f"known: {', '.join(sorted(DEFAULTS))}")
        p = {**DEFAULTS, **params}
        if p["config"] not in CONFIGS:
            raise ConfigError(f"config: unknown value {p['config']!r}; choose one of: {', '.join(CONFIGS)}")
        self.timeout = _number(p, "timeout", positive=True)
        self.margin = _number(p, "margin", positive=False)
        if isinstance(p["seed"], bool) or not isinstance(p["seed"], int):
            raise ConfigError(f"seed: must be an integer, got {p['seed']!r}")
        check_parallel(p["parallel"])
        self.params = p
        self.budget = Budget(**{f.name: _budget_value(f.name, getattr(f.type, "__name__", f.type), p[f.name])
                                for f in fields(Budget)})
        self.subtask_planner = self._subtask_planner(p)
        if not isinstance(p["rules"], (str, Path, RuleSet)):
            raise ConfigError(f"rules: expected 'auto', 'none', a tag, a path or a RuleSet, got {p['rules']!r}")
        self._scorers: dict = {}
        self._lock = threading.Lock()
        self._rules: dict = {}
        self._backend = None
        self._backend_lock = threading.Lock()
        self.recovery_policy = self._recovery_policy(p)
        self._check_llm(p)
        self._check_scorer(p)
        if _is_rule_file(p["rules"]):
            # read and check the file now (a malformed one fails here); kept under the key a task of
            # the file's own domain looks it up by, so no solve pays for reading it again
            path = str(p["rules"])
            rules = load_rules(path)
            self._rules[(path, rules.fingerprint, Path(path).stat().st_mtime_ns)] = rules

    # ------------------------------------------------------------------ construction
    @staticmethod
    def _subtask_planner(p: Mapping[str, Any]):
        name = p["planner"]
        if name == "fast-downward":
            return PLANNERS.create(name, alias=None if p["fd_search"] else p["fd_alias"], search=p["fd_search"],
                                   translate_options=tuple(p["fd_translate_options"] or ()),
                                   fork_translator=p["fd_fork_translator"], grounder=p["fd_grounder"],
                                   companion=p["fd_companion"], companion_memory=p["fd_companion_memory"],
                                   lead=p["fd_lead"], lead_share=p["fd_lead_share"])
        return make_planner(name)

    @staticmethod
    def _recovery_policy(p: Mapping[str, Any]) -> RecoveryPolicy | None:
        spec = p["recovery"]
        if spec is None:
            spec = p["config"] == "full"
        if spec is False:
            return None
        design = "gated" if spec is True else spec
        if design not in RECOVERY:
            raise ConfigError(f"recovery: expected True, False or one of {', '.join(RECOVERY.names())}; got {spec!r}")
        if p["config"] not in ("flax", "full", "paper"):
            raise ConfigError(f"recovery: needs config 'flax', 'full' or 'paper' (it runs between Step 1 and Step 2), "
                              f"not {p['config']!r}")
        return RecoveryPolicy(design=design, t_llm=float(p["recovery_t_llm"]),
                              t_replan_min=float(p["recovery_t_replan_min"]),
                              t_step2_min=float(p["recovery_t_step2_min"]),
                              replan_cap_fraction=float(p["recovery_replan_cap_fraction"]))

    def _uses_llm(self) -> bool:
        p = self.params
        return (self.recovery_policy is not None and self.recovery_policy.design != "diagnosis") or \
            p["scorer"] == "llm" or p["config"] == "full"

    def _check_llm(self, p: Mapping[str, Any]) -> None:
        if p["llm"] is not None:
            if not isinstance(p["llm"], Mapping):
                raise ConfigError(f"llm: expected a dict such as {{'backend': 'ollama', 'model': 'gemma3:12b'}}, "
                                  f"got {p['llm']!r}")
            if p["llm"].get("backend", DEFAULT_BACKEND) not in BACKENDS:
                raise ConfigError(f"llm.backend: unknown backend {p['llm'].get('backend')!r}; choose one of: "
                                  f"{', '.join(BACKENDS.names())}")
        if self._uses_llm():
            # load an in-process model now, so that no solve's budget pays for it
            try:
                self.backend().warm_up()
            except LLMError as exc:
                raise ConfigError(f"llm: {exc}") from exc

    def _check_scorer(self, p: Mapping[str, Any]) -> None:
        spec = p["scorer"]
        if isinstance(spec, Scorer):
            return
        if not isinstance(spec, str) or (spec != "auto" and spec not in scorers.SCORERS):
            raise ConfigError(f"scorer: expected 'auto', a Scorer or one of {', '.join(scorers.SCORERS.names())}; "
                              f"got {spec!r}")
        opts = p["scorer_options"]
        if opts is not None and not isinstance(opts, Mapping):
            raise ConfigError(f"scorer_options: expected a dict of the scorer's options, got {opts!r}")
        if p["scorer_model"] is not None and spec not in ("auto", "gnn", "combined"):
            raise ConfigError(f"scorer_model: a GNN model file, but scorer is {spec!r}")
        if p["scorer_model"] is not None or spec in ("uniform", "relaxed", "llm", "combined"):
            self.scorer_for(None)  # built now (a model file loads outside any solve): bad options fail here
        elif spec == "gnn" and opts:
            try:
                inspect.signature(scorers.SCORERS.get("gnn")).bind(model=None, **opts)
            except TypeError as exc:
                raise ConfigError(f"scorer_options: {exc}") from exc

    def backend(self):
        """The LLM backend of the ``llm`` parameter, made once and shared by recovery and scorer."""
        with self._backend_lock:
            if self._backend is None:
                spec = dict(self.params["llm"] or {})
                name = spec.pop("backend", DEFAULT_BACKEND)
                spec.setdefault("seed", self.params["seed"])
                self._backend = make_backend(name, **spec)
            return self._backend

    # ------------------------------------------------------------------ resolution
    def rules_for(self, task: Task) -> RuleSet:
        choice = rule_choice(self.params, task)
        if choice is None:
            return EMPTY_RULES
        if isinstance(choice, RuleSet):
            return choice
        if choice == ANALYTIC:
            return analytic_rules(task)
        arity = {n: len(a) for n, a in task.predicates.items()}
        return self._load(choice, arity, task.predicates_fingerprint())

    def _load(self, path: str, arity: Mapping[str, int], fingerprint: str) -> RuleSet:
        """Load and check a rule file once per domain, not on every solve."""
        key = (path, fingerprint, Path(path).stat().st_mtime_ns if Path(path).exists() else None)
        if key not in self._rules:
            self._rules[key] = load_rules(path, arity, fingerprint)
        return self._rules[key]

    def _scorer(self, name: str, opts: Mapping[str, Any]) -> Scorer:
        key = (name, tuple(sorted((k, repr(v)) for k, v in opts.items())))
        if key not in self._scorers:
            self._scorers[key] = scorers.get_scorer(name, **opts)
        return self._scorers[key]

    def scorer_for(self, task: Task | None) -> Scorer:
        """The scorer for ``task``'s domain (GNN models are found by predicate fingerprint)."""
        spec, model = self.params["scorer"], self.params["scorer_model"]
        if isinstance(spec, Scorer):
            return spec
        opts = dict(self.params["scorer_options"] or {})
        if spec == "auto" and self.params["config"] == "full":
            spec = "llm"
        if spec == "llm":
            return self._scorer("llm", {"backend": self.backend(), **opts})
        if task is not None and model is None:
            model = model_choice(self.params, task)
            if model is None and spec == "gnn":
                raise ConfigError(f"scorer 'gnn': no model ships for {_domain(task)} (predicates "
                                  f"{task.predicates_fingerprint()}); train one with llmflax train-gnn or pass "
                                  "scorer_model=PATH")
        if spec == "combined":
            return self._combined(task, model, opts)
        if spec in ("auto", "gnn") and model is not None:
            return self._scorer("gnn", {"model": str(model), **opts})
        return self._scorer("relaxed" if spec == "auto" else spec, opts)

    def _combined(self, task: Task | None, model, opts: Mapping[str, Any]) -> Scorer:
        """The GNN (the model given or shipped for the domain, if any) and the relaxed scorer."""
        parts = ([self._scorer("gnn", {"model": str(model)})] if model is not None else []) + \
            [self._scorer("relaxed", dict(opts))]
        key = ("combined", tuple(id(p) for p in parts))
        if key not in self._scorers:
            self._scorers[key] = scorers.get_scorer("combined", parts=tuple(parts))
        return self._scorers[key]

    def prepare(self, task: Task) -> None:
        """Resolve and load what ``task``'s domain needs (the rule artifact, a shipped GNN model) and
        what the sub-task planner loads once per process, so that the next solve of a problem of
        that domain pays for none of it; nothing is scored or planned.
        The bench calls it before its clock starts; solving without it gives the same results."""
        self.rules_for(task)
        self.subtask_planner.prepare()
        if self.params["config"] != "pure":
            with self._lock:
                self.scorer_for(task)

    # ------------------------------------------------------------------ solving
    def _score(self, task: Task, total: float) -> tuple[Mapping[str, float], list[Attempt], str]:
        """Object scores, the scoring attempt for the trace (scorers that keep accounting), the scorer's name."""
        if self.params["config"] == "pure":
            return {}, [], ""
        t0 = time.monotonic()
        with self._lock:  # one scorer instance may be shared by threads
            scorer = self.scorer_for(task)
        scores = scorer.score(task, time_limit=max(0.5, float(self.params["scorer_time_fraction"]) * total))
        seconds = time.monotonic() - t0
        log.info("scored %d objects with %s in %.3fs", len(scores.values), scorer.name, seconds)
        preface = []
        if scores.info or scores.error:
            detail = ", ".join(f"{k}={v}" for k, v in scores.info.items())
            preface.append(Attempt("scoring", len(task.objects), Status.LLM_FAILED if scores.error else Status.SCORED,
                                   seconds, detail + (f"; {scores.error}" if scores.error else ""),
                                   llm_seconds=scores.llm_seconds))
        return scores.values, preface, scorer.name

    def _race(self, task: Task, score, rules: RuleSet, steps, budget_time: float, start: float) -> PlanningResult:
        """The loop and, beside it, plain Fast Downward on the full task (``parallel=2``, see
        :mod:`.parallel`): the first valid plan (or proof of unsolvability) wins."""
        sub = self.subtask_planner
        beside = sub if isinstance(sub, FastDownward) else FastDownward(alias=self.params["fd_alias"])
        run = FullTaskRun(task, beside, budget_time - (time.monotonic() - start)).start()
        try:
            result = run_loop(task, config=self.params["config"], scores=score, rules=rules,
                              planner=StoppableSubtasks(sub, run.won), budget=self.budget, timeout=budget_time,
                              start=start, steps=steps, full_elsewhere=lambda: run.running, stop=run.won.is_set)
            if result.plan is None and not run.won.is_set():
                run.wait(start + budget_time)  # the loop gave up first: the full task may still answer
        finally:
            run.finish()
        loop_won = result.plan is not None
        attempts = (*result.attempts, run.attempt(stopped_by_loop=loop_won))
        if loop_won:
            return replace(result, attempts=attempts)
        seconds = time.monotonic() - start
        if run.plan is not None:
            log.info("%s: solved by plain Fast Downward beside the loop after %.2fs", STAGE, seconds)
            return replace(result, status=Status.SOLVED, plan=run.plan, stage=STAGE, attempts=attempts,
                           seconds=seconds, message=f"solved by {STAGE}", plan_cost=run.plan_cost)
        if run.outcome.status == Status.UNSOLVABLE_PROVEN:
            return replace(result, status=Status.UNSOLVABLE_PROVEN, attempts=attempts, seconds=seconds,
                           message=f"{beside.name} proved the full task unsolvable")
        if run.outcome.status == Status.TIMEOUT:  # neither answered in time
            return replace(result, status=Status.TIMEOUT, attempts=attempts, seconds=seconds)
        return replace(result, attempts=attempts, seconds=seconds)

    def solve_task(self, task: Task, timeout: float | None = None, start: float | None = None) -> PlanningResult:
        start = time.monotonic() if start is None else start
        try:
            total = self.timeout if timeout is None else float(timeout)
        except (TypeError, ValueError):
            total = math.nan
        if not (math.isfinite(total) and total > 0):
            shown = f"{timeout:g}" if isinstance(timeout, (int, float)) else repr(timeout)
            raise ConfigError(f"timeout: must be a positive finite number of seconds, got {shown}")
        margin = self.margin
        if margin >= total / 2:
            margin = total / 10
            log.warning("margin %.2fs would leave no time of the %.2fs timeout; using %.2fs", self.margin, total, margin)
        rules = self.rules_for(task)
        used: list[str] = []

        def score():  # when a step first needs scores: a task solved before that is never scored
            values, attempts, name = self._score(task, total)
            used.append(name)
            return values, attempts

        budget_time = max(0.0, total - margin)
        recovery = None
        if self.recovery_policy is not None:
            recovery = make_recovery(self.backend, self.recovery_policy)
        steps = configuration(self.params["config"], self.budget, recovery)
        if self.params["parallel"] >= 2 and self.params["config"] != "pure":
            result = self._race(task, score, rules, steps, budget_time, start)
        else:
            result = run_loop(task, config=self.params["config"], scores=score, rules=rules,
                              planner=self.subtask_planner, budget=self.budget, timeout=budget_time, start=start,
                              steps=steps)
        if result.status == Status.TIMEOUT:  # the timeout asked for, not the budget after the margin
            result = replace(result, message=f"no plan within {total:g}s")
        return replace(result, scorer=used[0] if used else "")

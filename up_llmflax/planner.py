"""The configured planner behind both the UP engine and the command line.

``LLMFlaxPlanner(**params)`` checks every parameter once (unknown names and bad values are a
:class:`ConfigError` naming them); ``solve_task`` resolves rules and scorer for the task's domain
and runs the loop.
"""

from __future__ import annotations

import inspect
import logging
import threading
import time
from dataclasses import fields
from pathlib import Path
from typing import Any, Mapping

from . import fast_downward as fd
from .errors import ConfigError, RuleError
from .loop import CONFIGS, Attempt, Budget, PlanningResult, configuration, run_loop
from .rules import EMPTY_RULES, RuleSet, load_rules
from .shipped import artifacts_for, models_for
from .task import Task

log = logging.getLogger(__name__)

DEFAULTS: dict[str, Any] = {
    "config": "flax",
    "rules": "auto",        # auto | none | <tag of a shipped artifact, e.g. manual> | <path> | RuleSet
    "scorer": "auto",       # auto (gnn if a model ships for the domain, else uniform) | a name | a Scorer
    "scorer_model": None,   # path of a GNN model file (implies scorer gnn)
    "scorer_options": None,
    "timeout": 300.0,       # used when solve() is given no timeout
    "fd_alias": "lama-first",
    "fd_search": None,
    "fd_translate_options": (),
    "seed": 0,
    "margin": 0.3,          # seconds kept back from the timeout to build the result
    # ---- the LLM stages (config "full" turns them all on)
    "llm": None,            # {"backend": "ollama" | "openai" | "llama-cpp", "model": ..., "url": ..., "timeout": ...}
    "recovery": None,       # Stage 2: False | True (= "gated") | "gated" | "capped" | "shared"; None: on for "full"
    "recovery_t_llm": 5.0,
    "recovery_t_replan_min": 1.0,
    "recovery_t_step2_min": 5.0,
    "recovery_replan_cap_fraction": 0.15,
    "scorer_time_fraction": 0.25,  # an LLM scorer's call gets at most this share of the timeout
    **{f.name: f.default for f in fields(Budget)},
}


def _is_rule_file(spec: Any) -> bool:
    """True when the ``rules`` parameter names a file rather than a tag or keyword."""
    return isinstance(spec, (str, Path)) and (str(spec).endswith(".json") or Path(spec).is_file())


class LLMFlaxPlanner:
    def __init__(self, **params: Any):
        unknown = sorted(set(params) - set(DEFAULTS))
        if unknown:
            raise ConfigError(f"unknown parameter(s) {', '.join(map(repr, unknown))}; "
                              f"known: {', '.join(sorted(DEFAULTS))}")
        p = {**DEFAULTS, **params}
        if p["config"] not in CONFIGS:
            raise ConfigError(f"config: unknown value {p['config']!r}; choose one of: {', '.join(CONFIGS)}")
        for key in ("timeout", "margin"):
            if not isinstance(p[key], (int, float)) or p[key] < 0:
                raise ConfigError(f"{key}: must be a non-negative number, got {p[key]!r}")
        self.params = p
        self.budget = Budget(**{f.name: (bool if f.type in (bool, "bool") else float)(p[f.name])
                                for f in fields(Budget)})
        self.fd = fd.FastDownward(alias=None if p["fd_search"] else p["fd_alias"], search=p["fd_search"],
                                  translate_options=tuple(p["fd_translate_options"] or ()))
        if not isinstance(p["rules"], (str, Path, RuleSet)):
            raise ConfigError(f"rules: expected 'auto', 'none', a tag, a path or a RuleSet, got {p['rules']!r}")
        self._scorers: dict = {}
        self._lock = threading.Lock()
        self._rules: dict = {}
        self._backend = None
        self._backend_lock = threading.Lock()
        self.recovery_policy = self._recovery_policy(p)
        if p["llm"] is not None:
            if not isinstance(p["llm"], Mapping):
                raise ConfigError(f"llm: expected a dict such as {{'backend': 'ollama', 'model': 'gemma3:12b'}}, "
                                  f"got {p['llm']!r}")
            from rulegen.llm import BACKENDS

            if p["llm"].get("backend", "ollama") not in BACKENDS:
                raise ConfigError(f"llm.backend: unknown backend {p['llm'].get('backend')!r}; choose one of: "
                                  f"{', '.join(BACKENDS)}")
        if self.recovery_policy is not None or p["scorer"] == "llm" or p["config"] == "full":
            # load an in-process model now, so that no solve's budget pays for it
            from rulegen.errors import LLMError, RuleGenError

            try:
                self.backend().warm_up()
            except (LLMError, RuleGenError) as exc:
                raise ConfigError(f"llm: {exc}") from exc
        if _is_rule_file(p["rules"]):
            load_rules(p["rules"])  # fail fast on a malformed file; the domain check happens per task

    @staticmethod
    def _recovery_policy(p: Mapping[str, Any]):
        from .recovery import DESIGNS, RecoveryPolicy

        spec = p["recovery"]
        if spec is None:
            spec = p["config"] == "full"
        if spec is False:
            return None
        design = "gated" if spec is True else spec
        if design not in DESIGNS:
            raise ConfigError(f"recovery: expected True, False or one of {', '.join(DESIGNS)}; got {spec!r}")
        if p["config"] not in ("flax", "full"):
            raise ConfigError(f"recovery: needs config 'flax' or 'full' (it runs between Step 1 and Step 2), "
                              f"not {p['config']!r}")
        return RecoveryPolicy(design=design, t_llm=float(p["recovery_t_llm"]),
                              t_replan_min=float(p["recovery_t_replan_min"]),
                              t_step2_min=float(p["recovery_t_step2_min"]),
                              replan_cap_fraction=float(p["recovery_replan_cap_fraction"]))

    def backend(self):
        """The LLM backend of the ``llm`` parameter, made once and shared by recovery and scorer."""
        with self._backend_lock:
            if self._backend is None:
                from rulegen.llm import make_backend

                spec = dict(self.params["llm"] or {"backend": "ollama"})
                name = spec.pop("backend", "ollama")
                self._backend = make_backend(name, **spec)
            return self._backend

    # ------------------------------------------------------------------ resolution
    def rules_for(self, task: Task) -> RuleSet:
        spec = self.params["rules"]
        if self.params["config"] not in ("flax", "full"):
            return EMPTY_RULES
        if isinstance(spec, RuleSet):
            return spec
        arity = {n: len(a) for n, a in task.predicates.items()}
        fingerprint = task.predicates_fingerprint()
        spec_s = str(spec)
        if spec_s == "none":
            return EMPTY_RULES
        if _is_rule_file(spec):
            return self._load(spec_s, arity, fingerprint)
        shipped = artifacts_for(fingerprint)
        if spec_s == "auto" and self.params["config"] == "full":
            generated = [a for a in shipped if a.tag.startswith("llm")]
            if generated:
                shipped = generated
            elif shipped:
                log.warning("config 'full': no LLM-generated artifact ships for domain '%s'; using '%s'. Generate "
                            "one with tools/gen_rules and pass rules=PATH", task.domain_name, shipped[0].tag)
        if spec_s == "auto":
            if not shipped:
                log.warning("no rule artifact ships for domain '%s' (predicates %s): planning with "
                            "Step 1 and fallbacks only. Generate rules with: tools/gen_rules domain.pddl",
                            task.domain_name, fingerprint)
                return EMPTY_RULES
            chosen = shipped[0]
        else:
            matches = [a for a in shipped if a.tag == spec_s]
            if not matches:
                have = ", ".join(a.tag for a in shipped) or "none"
                raise RuleError(f"rules={spec_s!r}", [
                    f"no shipped artifact tagged '{spec_s}' for domain '{task.domain_name}' "
                    f"(predicates {fingerprint}); shipped tags for it: {have}"])
            chosen = matches[0]
        log.info("rules: %s", chosen.path)
        return self._load(str(chosen.path), arity, fingerprint)

    def _load(self, path: str, arity: Mapping[str, int], fingerprint: str) -> RuleSet:
        """Load and check a rule file once per domain, not on every solve."""
        key = (path, fingerprint, Path(path).stat().st_mtime_ns if Path(path).exists() else None)
        if key not in self._rules:
            self._rules[key] = load_rules(path, arity, fingerprint)
        return self._rules[key]

    def scorer_for(self, task: Task):
        """The scorer for ``task``'s domain (GNN models are found by predicate fingerprint)."""
        import scorers

        spec, model = self.params["scorer"], self.params["scorer_model"]
        if not isinstance(spec, str):
            return spec
        opts = dict(self.params["scorer_options"] or {})
        opts.setdefault("seed", self.params["seed"])
        fingerprint = task.predicates_fingerprint()
        if spec == "auto" and self.params["config"] == "full":
            spec = "llm"
        if spec == "llm":
            key = ("llm", None)
            if key not in self._scorers:
                self._scorers[key] = scorers.get_scorer("llm", backend=self.backend(), **opts)
            return self._scorers[key]
        if model is None and spec in ("auto", "gnn"):
            shipped = models_for(fingerprint)
            if shipped:
                model = shipped[0].path
            elif spec == "gnn":
                raise ConfigError(f"scorer 'gnn': no model ships for domain '{task.domain_name}' (predicates "
                                  f"{fingerprint}); train one with tools/train_gnn or pass scorer_model=PATH")
        name = "gnn" if model is not None and spec in ("auto", "gnn") else ("uniform" if spec == "auto" else spec)
        key = (name, str(model))
        if key not in self._scorers:
            if name == "gnn":
                opts = {"model": model, "fingerprint": fingerprint}
            self._scorers[key] = scorers.get_scorer(name, **opts)
        return self._scorers[key]

    # ------------------------------------------------------------------ solving
    def solve_task(self, task: Task, timeout: float | None = None, start: float | None = None) -> PlanningResult:
        start = time.monotonic() if start is None else start
        total = float(self.params["timeout"] if timeout is None else timeout)
        rules = self.rules_for(task)
        t0 = time.monotonic()
        scores = {}
        preface: list[Attempt] = []
        if self.params["config"] != "pure":
            with self._lock:  # one scorer instance may be shared by threads
                scorer = self.scorer_for(task)
                kwargs = {}
                if "time_limit" in inspect.signature(scorer.score).parameters:
                    kwargs["time_limit"] = max(0.5, float(self.params["scorer_time_fraction"]) * total)
                scores = scorer.score(task, **kwargs)
                info = dict(getattr(scorer, "last", None) or {})
            seconds = time.monotonic() - t0
            log.info("scored %d objects with %s in %.3fs", len(scores), getattr(scorer, "name", "?"), seconds)
            if info:  # scorers that keep accounting (the LLM scorer) show it in the trace
                detail = ", ".join(f"{k}={v}" for k, v in info.items() if k not in ("error", "objects"))
                preface.append(Attempt("scoring", len(task.objects), "failed" if info.get("error") else "ok", seconds,
                                       detail + (f"; {info['error']}" if info.get("error") else ""),
                                       llm_seconds=seconds if getattr(scorer, "name", "") == "llm" else 0.0))
        budget_time = max(0.0, total - float(self.params["margin"]))
        recovery = None
        if self.recovery_policy is not None:
            from .recovery import Recovery

            recovery = Recovery(self.backend, self.recovery_policy)
        steps = configuration(self.params["config"], self.budget, recovery)
        return run_loop(task, config=self.params["config"], scores=scores, rules=rules, planner=self.fd,
                        budget=self.budget, timeout=budget_time, start=start, steps=steps, preface=preface)

    def describe(self) -> Mapping[str, Any]:
        return dict(self.params)

"""Named benchmark configurations.

A configuration is what one column of the paper's tables stands for. Each name resolves to a
:class:`ConfigSpec`: which engine runs (our ``llmflax`` engine with parameters, another
unified-planning OneshotPlanner, or Mimir) and the label the tables print.

=====================  ==========================================================================
``default``            ``LLMFlaxPlanner()`` as it is (rules and scorer ``auto``), one core
``default-parallel``   the same with ``parallel=2``: plain FD on the full task beside the loop (two cores)
``pure-fd``            Fast Downward (``lama-first``, its translator) alone on the full problem
``ploi``               threshold decay on GNN scores, no rules (PLOI)
``flax-manual``        Flax: GNN scores + the hand-written rules (the paper's "Manual"), our loop
``flax-paper``         the same with the paper's loop (``config="paper"``: Steps 1-3 as written)
``llm-flax``           Flax: GNN scores + an LLM rule artifact (``--llm-rules``, a tag or a path)
``llm-flax+recovery``  ``llm-flax`` with Stage 2 recovery (the LLM from ``--llm-backend``)
``full-llm-flax``      ``config="full"``: LLM rules, the LLM scorer and recovery
``flax-analytic``      Flax: GNN + the rules of ``rules generate --source analytic``
``flax-relaxed``       Flax: the training-free relaxed-plan scorer + the hand-written rules
``flax-diagnosis``     ``flax-manual`` with Stage 2 recovery by diagnosis (no model: the delete relaxation)
``flax-uniform``       Flax: no scorer (every object 0.5) + the hand-written rules
``up:<engine>``        any installed unified-planning OneshotPlanner (``up:fast-downward``, …)
``mimir``              Mimir (PyPI ``pymimir``): lifted GBFS with the FF heuristic
=====================  ==========================================================================

More can be defined in a JSON file (``--config-file``)::

    {"flax-analytic-uniform": {"engine": "llmflax", "label": "Analytic (uniform)",
                               "params": {"config": "flax", "scorer": "uniform", "rules": "analytic"}}}
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import json
import logging
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from scorers.llm import LLMScorer

from ..errors import BenchError
from ..llm import DEFAULT_BACKEND
from ..planners import installed_oneshot_planners
from ..registry import Registry

log = logging.getLogger(__name__)

ENGINES = ("llmflax", "up", "mimir")


@dataclass(frozen=True)
class ConfigSpec:
    name: str
    engine: str  # one of ENGINES
    label: str
    params: Mapping[str, Any] = field(default_factory=dict)
    up_name: str = ""  # the OneshotPlanner name when engine == "up"

    def fingerprint(self) -> str:
        """Changes when what runs changes: results of another fingerprint are not reused."""
        text = json.dumps({"engine": self.engine, "up": self.up_name, "params": self.params}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def to_json(self) -> dict:
        return {"name": self.name, "engine": self.engine, "label": self.label, "params": dict(self.params),
                "up_name": self.up_name}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> ConfigSpec:
        return cls(d["name"], d["engine"], d["label"], dict(d.get("params", {})), d.get("up_name", ""))


@dataclass(frozen=True)
class ConfigOptions:
    """What the named configurations leave open."""

    llm_rules: str | None = None       # tag or path of the rule artifact of llm-flax and friends
    llm: Mapping[str, Any] = field(default_factory=lambda: {"backend": DEFAULT_BACKEND})
    extra: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)  # from --config-file


#: label of each named configuration (the paper's row names)
LABELS = {"default": "Default", "default-parallel": "Default, parallel=2 (two cores)", "pure-fd": "Pure FD", "ploi": "PLOI", "flax-manual": "Manual", "flax-paper": "Manual (paper's loop)",
          "llm-flax": "LLM-Flax",
          "llm-flax+recovery": "LLM-Flax + recovery", "full-llm-flax": "Full LLM-Flax",
          "flax-analytic": "Analytic", "flax-relaxed": "Manual (relaxed scorer)",
          "flax-combined": "Manual (GNN and relaxed scorer)",
          "flax-uniform": "Manual (no scorer)", "flax-diagnosis": "Manual + recovery by diagnosis", "mimir": "Mimir"}

#: the llmflax parameters of the configurations that take no options
FIXED = {
    "default": {},  # LLMFlaxPlanner() as it is: rules and scorer "auto" (shipped, else analytic and relaxed)
    "default-parallel": {"parallel": 2},  # uses two cores: never compare it with single-core rows as a peer
    "pure-fd": {"config": "pure", "fd_grounder": "translator", "fd_alias": "lama-first"},  # plain FD, its own translator, whatever our default
    "ploi": {"config": "ploi", "scorer": "gnn"},
    "flax-manual": {"config": "flax", "scorer": "gnn", "rules": "manual"},
    "flax-paper": {"config": "paper", "scorer": "gnn", "rules": "manual"},
    "flax-analytic": {"config": "flax", "scorer": "gnn", "rules": "analytic"},
    "flax-relaxed": {"config": "flax", "scorer": "relaxed", "rules": "manual"},
    "flax-combined": {"config": "flax", "scorer": "combined", "rules": "manual"},
    "flax-uniform": {"config": "flax", "scorer": "uniform", "rules": "manual"},
    "flax-diagnosis": {"config": "flax", "scorer": "gnn", "rules": "manual", "recovery": "diagnosis"},
}


def _llm_rules(options: ConfigOptions, name: str) -> str:
    if not options.llm_rules:
        raise BenchError(f"configuration {name!r} needs an LLM rule artifact: pass --llm-rules with a tag "
                         "(e.g. paper-gemma3-12b, llm-gemma3-270m) or the path of a rule file")
    spec = options.llm_rules
    if spec.endswith(".json") or "/" in spec:
        path = Path(spec).expanduser().resolve()
        if not path.is_file():
            raise BenchError(f"--llm-rules {spec}: no such rule file")
        return str(path)
    return spec


#: how the transcribed artifacts' models are written in labels
_MODEL_NAMES = {"gemma3-12b": "Gemma3-12B", "qwen2.5-14b": "Qwen2.5-14B", "llama3.1-8b": "Llama3.1-8B",
                "mistral-7b": "Mistral-7B"}


def rules_label(spec: str) -> str:
    """What a rule artifact is, for a row's label: transcribed from the paper, generated here, or a file."""
    name = Path(spec).stem if spec.endswith(".json") or "/" in spec else spec
    if name.startswith("paper-"):
        model = name.removeprefix("paper-")
        variant = ""
        if model.endswith("-3comp"):
            model, variant = model.removesuffix("-3comp"), ", its 3 complementary rules"
        return f"{_MODEL_NAMES.get(model, model)} rules as printed in the paper{variant}"
    if name.startswith("llm-"):
        return f"{name.removeprefix('llm-')} rules generated by llmflax rules generate"
    return f"rules from {name}"


def _fixed(name: str, options: ConfigOptions) -> ConfigSpec:
    return ConfigSpec(name, "llmflax", LABELS[name], dict(FIXED[name]))


def _llm_flax(name: str, options: ConfigOptions) -> ConfigSpec:
    rules = _llm_rules(options, name)
    return ConfigSpec(name, "llmflax", f"{LABELS[name]} (GNN + {rules_label(rules)})",
                      {"config": "flax", "scorer": "gnn", "rules": rules})


def _llm_flax_recovery(name: str, options: ConfigOptions) -> ConfigSpec:
    rules = _llm_rules(options, name)
    return ConfigSpec(name, "llmflax", f"{LABELS[name]} (GNN + {rules_label(rules)}, gated recovery)",
                      {"config": "flax", "scorer": "gnn", "rules": rules, "recovery": True, "llm": dict(options.llm)})


def _llm_scorer_mode() -> str:
    """The llm scorer's default mode (the paper's own prompt is mode "paper")."""
    return inspect.signature(LLMScorer.__init__).parameters["mode"].default


def _full_llm_flax(name: str, options: ConfigOptions) -> ConfigSpec:
    rules = _llm_rules(options, name)
    mode = _llm_scorer_mode()
    return ConfigSpec(name, "llmflax", f"{LABELS[name]} (LLM scorer in {mode} mode + {rules_label(rules)}, "
                                       "gated recovery)",
                      {"config": "full", "rules": rules, "llm": dict(options.llm)})


def _mimir(name: str, options: ConfigOptions) -> ConfigSpec:
    if importlib.util.find_spec("pymimir") is None:
        raise BenchError("configuration 'mimir' needs the optional extra: pip install 'up-llmflax[mimir]' "
                         "(PyPI pymimir, GPL-3)")
    return ConfigSpec(name, "mimir", LABELS[name], {"search": "gbfs-lazy", "heuristic": "ff"})


#: named configurations (entry-point group ``llmflax.bench_configs``): ``builder(name, options) -> ConfigSpec``
CONFIGS = Registry("bench_configs", {
    **dict.fromkeys(FIXED, _fixed),
    "llm-flax": _llm_flax, "llm-flax+recovery": _llm_flax_recovery, "full-llm-flax": _full_llm_flax,
    "mimir": _mimir}, what="benchmark configuration", error=BenchError)


def resolve(name: str, options: ConfigOptions = ConfigOptions()) -> ConfigSpec:
    """The :class:`ConfigSpec` of a configuration name; :class:`BenchError` names the unknown ones."""
    if name in options.extra:
        d = options.extra[name]
        engine = d.get("engine", "llmflax")
        if engine not in ENGINES:
            raise BenchError(f"configuration {name!r}: engine {engine!r} is not one of {', '.join(ENGINES)}")
        return ConfigSpec(name, engine, d.get("label", name), dict(d.get("params", {})), d.get("up_name", ""))
    if name.startswith("up:"):
        engine = name[3:]
        installed = installed_oneshot_planners()
        if engine not in installed:
            raise BenchError(f"configuration {name!r}: no unified-planning OneshotPlanner named {engine!r} is "
                             f"installed; installed: {', '.join(installed) or 'none'}")
        return ConfigSpec(name, "up", f"UP {engine}", {}, engine)
    if name not in CONFIGS:
        raise BenchError(f"unknown configuration {name!r}; choose from {', '.join(CONFIGS.names())}, up:<engine> "
                         f"(installed: {', '.join(installed_oneshot_planners())}) or a name from --config-file")
    return CONFIGS.get(name)(name, options)


def load_config_file(path: str | Path) -> dict[str, dict]:
    """Read ``--config-file``: a JSON object of name -> {"engine", "label", "params", "up_name"}."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except OSError as exc:
        raise BenchError(f"{p}: cannot read the configuration file ({exc.strerror})") from exc
    except ValueError as exc:
        raise BenchError(f"{p}: not JSON ({exc})") from exc
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise BenchError(f"{p}: expected an object of configuration name -> "
                         '{"engine": ..., "label": ..., "params": {...}}')
    for name, d in data.items():
        unknown = set(d) - {"engine", "label", "params", "up_name"}
        if unknown:
            raise BenchError(f"{p}: configuration {name!r} has unknown field(s) {sorted(unknown)}")
        if not isinstance(d.get("params", {}), dict):
            raise BenchError(f"{p}: configuration {name!r}: params must be an object")
    return data

"""Object-importance scorers behind one small interface.

A scorer maps every object of a task to a score in [0, 1]; Step 1 keeps the objects whose score
reaches the current threshold.  Scorers are registered by name in :data:`SCORERS` (the CLI and
the engine read their choices from it).  Heavy dependencies are imported lazily by the scorers
that need them.
"""

from __future__ import annotations

from typing import Callable, Mapping, Protocol, runtime_checkable

from .base import ScorerError, UniformScorer


@runtime_checkable
class Scorer(Protocol):
    name: str

    def score(self, task) -> Mapping[str, float]:
        """A score in [0, 1] for every object of ``task``."""


def _gnn(**options) -> Scorer:
    from .gnn import GNNScorer

    if "model" not in options:
        raise ScorerError("the gnn scorer needs a model file: scorer_model=PATH (or a model shipped for the domain)")
    return GNNScorer.load(options["model"], options.get("fingerprint"))


def _relaxed(**options) -> Scorer:
    from .structural import RelaxedScorer

    return RelaxedScorer(**options)


def _llm(**options) -> Scorer:
    from .llm import LLMScorer

    return LLMScorer(**options)


#: name -> factory(**options) -> Scorer
SCORERS: dict[str, Callable[..., Scorer]] = {"uniform": UniformScorer, "gnn": _gnn, "relaxed": _relaxed, "llm": _llm}


def get_scorer(name: str, **options) -> Scorer:
    try:
        factory = SCORERS[name]
    except KeyError:
        raise ScorerError(f"unknown scorer '{name}'; choose one of: {', '.join(sorted(SCORERS))}") from None
    return factory(**options)


__all__ = ["Scorer", "SCORERS", "get_scorer", "ScorerError", "UniformScorer"]

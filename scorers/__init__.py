"""Object-importance scorers (floor 2) behind one interface (:class:`Scorer`).

A scorer maps every object of a task to a score in [0, 1]; Step 1 keeps the objects whose score
reaches the current threshold.  :data:`SCORERS` is the registry (entry-point group
``llmflax.scorers``; the CLI and the engine read their choices from it): ``uniform``, ``gnn``
(a trained model), ``relaxed`` (training-free, from a delete-relaxed plan), ``llm`` (zero-shot
from a language model) and ``combined`` (the higher of the GNN's and the relaxed scorer's).  Heavy dependencies are imported by the scorers that need them.
"""

from __future__ import annotations

from up_llmflax.errors import ScorerError
from up_llmflax.registry import Registry

from .base import Scorer, Scores, UniformScorer

#: name -> factory(**options) -> Scorer
SCORERS = Registry("scorers", {"uniform": UniformScorer, "gnn": "scorers.gnn:load_scorer",
                               "relaxed": "scorers.structural:RelaxedScorer", "llm": "scorers.llm:LLMScorer",
                               "combined": "scorers.combined:CombinedScorer"},
                   what="scorer", error=ScorerError)


def get_scorer(name: str, **options) -> Scorer:
    """The scorer registered as ``name``, built with ``options``; a bad option is a :class:`ScorerError`."""
    factory = SCORERS.get(name)
    try:
        return factory(**options)
    except TypeError as exc:
        raise ScorerError(f"scorer {name!r}: {exc}") from exc


__all__ = ["SCORERS", "Scorer", "ScorerError", "Scores", "UniformScorer", "get_scorer"]

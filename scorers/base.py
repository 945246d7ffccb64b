"""The scorer interface, its one cache, and the training-free uniform scorer.

A scorer maps every object of a task to a score in [0, 1]; Step 1 keeps the objects whose score
reaches the current threshold.  :meth:`Scorer.score` is the one entry point: it takes the time the
scorer may spend (``time_limit``, seconds, ``None`` for no limit), looks the task up in the
scorer's cache (keyed by :meth:`Task.content_key <up_llmflax.task.model.Task.content_key>`) and
otherwise calls :meth:`Scorer._score`.  The answer is a :class:`Scores` record: the values, an
``info`` record for the trace (empty for scorers with nothing to report), the seconds spent
waiting for a language model, and ``error`` when scoring degraded to a fallback (never cached).
"""

from __future__ import annotations

import threading
from abc import ABC, abstractmethod
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

from up_llmflax.errors import ScorerError
from up_llmflax.task import Task


@dataclass(frozen=True)
class Scores:
    """What a scorer says about a task."""

    values: Mapping[str, float]
    info: Mapping[str, Any] = field(default_factory=dict)
    llm_seconds: float = 0.0
    error: str | None = None   # scoring degraded: every object got a fallback score
    cached: bool = False


class Scorer(ABC):
    """Base of every scorer (see the module docstring); subclasses implement :meth:`_score`."""

    name = "scorer"

    def __init__(self, cache_size: int = 32):
        if int(cache_size) < 0:
            raise ScorerError(f"{self.name} scorer: cache_size must be at least 0, got {cache_size}")
        self._cache: OrderedDict[str, Scores] = OrderedDict()
        self._cache_size = int(cache_size)
        self._lock = threading.Lock()

    def score(self, task: Task, time_limit: float | None = None) -> Scores:
        """A score in [0, 1] for every object of ``task``, within ``time_limit`` seconds."""
        key = task.content_key()
        with self._lock:
            hit = self._cache.get(key)
            if hit is not None:
                self._cache.move_to_end(key)
                return replace(hit, cached=True, llm_seconds=0.0)
        scores = self._score(task, time_limit)
        scores = replace(scores, values=MappingProxyType(dict(scores.values)))  # read-only: callers share it
        if scores.error is None and self._cache_size:
            with self._lock:
                self._cache[key] = scores
                while len(self._cache) > self._cache_size:
                    self._cache.popitem(last=False)
        return scores

    @abstractmethod
    def _score(self, task: Task, time_limit: float | None) -> Scores:
        """Score ``task`` (not cached yet)."""

    def train(self, *args, **kwargs) -> None:
        """Scorers that learn override this; the training-free ones have nothing to do."""


class UniformScorer(Scorer):
    """Every object gets the same score.

    With Flax's thresholds (0.81, decayed by 0.9) Step 1 then tries the goal objects alone and
    next the whole task; the rules of Steps 2 and 3 do the pruning.
    """

    name = "uniform"

    def __init__(self, value: float = 0.5):
        super().__init__(cache_size=0)
        if not 0.0 <= value <= 1.0:
            raise ScorerError(f"uniform scorer: value must be in [0, 1], got {value}")
        self.value = value

    def _score(self, task: Task, time_limit: float | None) -> Scores:
        return Scores(dict.fromkeys(task.objects, self.value))

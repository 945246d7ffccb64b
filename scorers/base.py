"""The exception root of :mod:`scorers` and the training-free uniform scorer."""

from __future__ import annotations

from typing import Mapping


class ScorerError(Exception):
    """Root of every error raised by a scorer (unknown name, bad model file, missing extra)."""


class UniformScorer:
    """Every object gets the same score.

    With Flax's thresholds (0.81, decayed by 0.9) Step 1 then tries the goal objects alone and
    next the whole task; the rules of Steps 2 and 3 do the pruning.
    """

    name = "uniform"

    def __init__(self, value: float = 0.5, **_ignored):
        if not 0.0 <= value <= 1.0:
            raise ScorerError(f"uniform scorer: value must be in [0, 1], got {value}")
        self.value = value

    def score(self, task) -> Mapping[str, float]:
        return dict.fromkeys(task.objects, self.value)

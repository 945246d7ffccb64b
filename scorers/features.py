"""Extra node features a GNN model may be trained with (``GraphSchema.features``).

A model names the features it was trained on in its schema; encoding a task for that model
computes them here, the same way at training and at planning time.  Each feature has a fixed
width (columns appended to the node features, in the schema's order) and a function
``(task, objects, time_limit) -> (len(objects), width) array``.

* ``relaxed``: what the training-free relaxed scorer (:mod:`scorers.structural`) says about the
  object, in two columns: its score (``gamma ** x``) and ``x / 10`` capped at 1 (the distance
  level the score encodes, linear where the score is not).  A network given these learns what the
  relaxed plan misses (room to move round it, the items on it) from solved problems, instead of
  having to find the plan's corridor within its few rounds of message passing.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from up_llmflax.errors import ScorerError

from .structural import RelaxedScorer

_RELAXED = RelaxedScorer(cache_size=0)


def _relaxed(task, objects: Sequence[str], time_limit: float | None) -> np.ndarray:
    values = _RELAXED.score(task, time_limit).values
    out = np.zeros((len(objects), 2), dtype=np.float32)
    for i, o in enumerate(objects):
        s = float(values.get(o, 0.0))
        out[i, 0] = s
        out[i, 1] = 1.0 if s <= 0.0 else min(1.0, math.log(s) / math.log(_RELAXED.gamma) / 10.0)
    return out


#: name -> (width, function)
NODE_FEATURES: dict[str, tuple[int, Callable[..., np.ndarray]]] = {"relaxed": (2, _relaxed)}


def feature_width(names: Sequence[str]) -> int:
    return sum(_get(n)[0] for n in names)


def node_features(task, objects: Sequence[str], names: Sequence[str], time_limit: float | None = None) -> np.ndarray:
    """The ``(len(objects), feature_width(names))`` block of the named features, in ``names``' order."""
    blocks = [_get(n)[1](task, objects, time_limit) for n in names]
    return np.concatenate(blocks, axis=1) if blocks else np.zeros((len(objects), 0), dtype=np.float32)


def _get(name: str):
    try:
        return NODE_FEATURES[name]
    except KeyError:
        raise ScorerError(f"GNN node feature {name!r} is unknown (known: {', '.join(sorted(NODE_FEATURES))})") from None

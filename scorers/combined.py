"""Two scorers in one (``scorer: "combined"``): an object scores what the higher of them says.

The trained GNN and the training-free relaxed scorer fail on different problems (measured on
generated MazeNamo, SokomindPlus and DifficultLogistics problems: the GNN's scores can sit high
and flat on a domain it was trained on small problems of; the relaxed plan can miss the objects
a real plan needs for room to move).  Taking the maximum keeps every object either of them puts
high, so Step 1's sets hold both cores; the loop's cost model and diagnosis keep the sets from
growing out of hand.  The ``info`` record reports both parts.
"""

from __future__ import annotations

from up_llmflax.task import Task

from .base import Scorer, Scores


class CombinedScorer(Scorer):
    name = "combined"

    def __init__(self, parts: tuple[Scorer, ...]):
        super().__init__(cache_size=0)  # the parts cache
        if not parts:
            raise ValueError("a combined scorer needs at least one part")
        self.parts = tuple(parts)

    def _score(self, task: Task, time_limit: float | None) -> Scores:
        answers = [p.score(task, time_limit) for p in self.parts]
        values = {o: max(a.values.get(o, 0.0) for a in answers) for o in task.objects}
        info = {"parts": "+".join(p.name for p in self.parts)}
        for p, a in zip(self.parts, answers):
            info[f"{p.name}_kept_at_0.81"] = sum(1 for v in a.values.values() if v >= 0.81)
        info["kept_at_0.81"] = sum(1 for v in values.values() if v >= 0.81)
        errors = [a.error for a in answers if a.error]
        return Scores(values, info, sum(a.llm_seconds for a in answers), "; ".join(errors) or None)

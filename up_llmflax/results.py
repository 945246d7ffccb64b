"""The one status vocabulary and the one result type of every configuration.

:class:`Status` names every outcome the project reports: of a sub-task planner call, of an
attempt of the loop, of a whole ``solve`` and of a benchmark row.  It is a ``str`` enum, so its
members compare equal to, and serialise as, their values (``Status.SOLVED == "solved"``).

:class:`PlanningResult` is what the loop returns: typed fields only.  :meth:`PlanningResult.
to_up_metrics` makes the ``{str: str}`` map unified-planning wants (human-readable keys plus
``result``, the whole result as JSON); :meth:`PlanningResult.from_up_metrics` reads it back, so a
benchmark worker or any UP user gets the typed result from the engine's answer.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from enum import StrEnum
from typing import Any


class Status(StrEnum):
    """Every outcome, in one vocabulary."""

    SOLVED = "solved"                            # a plan (validated, where the caller validates)
    UNSOLVABLE_PROVEN = "unsolvable_proven"      # the planner exhausted the task's state space
    UNSOLVABLE_INCOMPLETE = "unsolvable_incomplete"  # reported unsolvable without proof
    TIMEOUT = "timeout"
    MEMOUT = "memout"
    ERROR = "error"
    UNSUPPORTED = "unsupported"
    # attempts of the loop that produced no planner verdict
    SKIPPED = "skipped"
    INVALID_PLAN = "invalid-plan"                # a plan the full task refuses
    SCORED = "scored"                            # object scoring finished
    ADVISED = "advised"                          # a language model named objects to add
    NO_ADVICE = "no-advice"                      # ... it answered but named none that are usable
    LLM_FAILED = "llm-failed"                    # ... it could not be reached, was slow or made no sense
    # benchmark rows only
    OVER_TIME = "over-time"                      # a valid plan, but after the timeout
    HARD_LIMIT = "hard-limit"                    # the run was killed past timeout + grace
    INTERRUPTED = "interrupted"                  # the benchmark was stopped while it ran

    @property
    def unsolvable(self) -> bool:
        return self in (Status.UNSOLVABLE_PROVEN, Status.UNSOLVABLE_INCOMPLETE)


#: what a planner call reports it cost (see :class:`Attempt`)
COST_KEYS = ("ground_operators", "translate_seconds", "search_seconds")


@dataclass(frozen=True)
class Attempt:
    """One sub-task planner call (or a step that decided not to make one) and what came of it."""

    stage: str
    objects: int
    status: Status
    seconds: float
    detail: str = ""
    llm_seconds: float = 0.0  # time spent waiting for a language model (scoring, recovery)
    #: what the planner call cost: ground operators, translator and search seconds (None: not known)
    ground_operators: int | None = None
    translate_seconds: float | None = None
    search_seconds: float | None = None
    #: the objects of the task the planner was given (None for steps that did not call it)
    kept: frozenset[str] | None = field(default=None, repr=False, compare=False)

    def cost_text(self) -> str:
        """`` [42798 ops, translate 6.01s, search 0.04s]``, or '' when the planner said nothing."""
        parts = []
        if self.ground_operators is not None:
            parts.append(f"{self.ground_operators} ops")
        if self.translate_seconds is not None:
            parts.append(f"translate {self.translate_seconds:.2f}s")
        if self.search_seconds is not None:
            parts.append(f"search {self.search_seconds:.2f}s")
        return f" [{', '.join(parts)}]" if parts else ""

    def to_json(self) -> dict[str, Any]:
        """The attempt as JSON values (without the kept objects, which can be hundreds of names)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "kept"}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> Attempt:
        known = {f.name for f in fields(cls)} - {"kept"}
        values = {k: v for k, v in d.items() if k in known}
        return cls(**{**values, "status": Status(values["status"])})


@dataclass(frozen=True)
class PlanningResult:
    """The one result type of every configuration."""

    status: Status
    plan: tuple[tuple[str, ...], ...] | None
    stage: str | None
    attempts: tuple[Attempt, ...]
    seconds: float
    total_objects: int
    message: str = ""
    planner_log_tail: str = ""
    #: what the loop ran with: the rule artifact's source and the scorer's name
    rules: str = ""
    scorer: str = ""
    #: the object scores the loop ran on (for traces and figures)
    scores: Mapping[str, float] = field(default_factory=dict, repr=False, compare=False)
    #: the plan's cost under the task's action costs (None: the task has none, or no plan)
    plan_cost: float | None = None

    # ------------------------------------------------------------------ derived views
    def stage_times(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for a in self.attempts:
            out[a.stage] = out.get(a.stage, 0.0) + a.seconds
        return out

    def objects_by_stage(self) -> dict[str, tuple[int, ...]]:
        """Stage -> the object counts of its attempts, in order."""
        out: dict[str, tuple[int, ...]] = {}
        for a in self.attempts:
            out[a.stage] = out.get(a.stage, ()) + (a.objects,)
        return out

    def last_objects(self) -> dict[str, int]:
        """Stage -> the object count of its last attempt."""
        return {stage: counts[-1] for stage, counts in self.objects_by_stage().items()}

    @property
    def llm_seconds(self) -> float:
        return sum(a.llm_seconds for a in self.attempts)

    def trace(self) -> list[str]:
        return [f"{a.stage}: {a.objects}/{self.total_objects} objects -> {a.status} in {a.seconds:.2f}s"
                + (f" ({a.detail})" if a.detail else "") + a.cost_text() for a in self.attempts]

    def planner_costs(self) -> dict[str, float]:
        """Ground operators, translator and search seconds summed over the attempts that report them."""
        out = dict.fromkeys(COST_KEYS, 0.0)
        for costs in self.stage_costs().values():
            for k in COST_KEYS:
                out[k] += costs[k]
        return out

    def stage_costs(self) -> dict[str, dict[str, float]]:
        """Stage -> its planner calls (attempts that report a cost) and their ground operators,
        translator and search seconds, summed; stages in the order they first ran."""
        out: dict[str, dict[str, float]] = {}
        for a in self.attempts:
            if all(getattr(a, k) is None for k in COST_KEYS):
                continue
            costs = out.setdefault(a.stage, {"calls": 0, **dict.fromkeys(COST_KEYS, 0.0)})
            costs["calls"] += 1
            for k in COST_KEYS:
                costs[k] += getattr(a, k) or 0
        return out

    # ------------------------------------------------------------------ serialisation
    def to_json(self) -> dict[str, Any]:
        return {"status": str(self.status), "plan": [list(s) for s in self.plan] if self.plan is not None else None,
                "stage": self.stage, "attempts": [a.to_json() for a in self.attempts],
                "seconds": self.seconds, "total_objects": self.total_objects, "message": self.message,
                "rules": self.rules, "scorer": self.scorer, "plan_cost": self.plan_cost}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> PlanningResult:
        plan = tuple(tuple(s) for s in d["plan"]) if d.get("plan") is not None else None
        return cls(Status(d["status"]), plan, d.get("stage"), tuple(Attempt.from_json(a) for a in d["attempts"]),
                   float(d["seconds"]), int(d["total_objects"]), d.get("message", ""), "",
                   d.get("rules", ""), d.get("scorer", ""), plan_cost=d.get("plan_cost"))

    def to_up_metrics(self) -> dict[str, str]:
        """The ``{str: str}`` metrics of unified-planning's result: readable keys, and ``result``
        holding this whole result as JSON (read back with :meth:`from_up_metrics`)."""
        m = {"status": str(self.status), "stage": str(self.stage), "seconds": f"{self.seconds:.3f}",
             "total_objects": str(self.total_objects), "attempts": str(len(self.attempts)),
             "plan_length": str(len(self.plan)) if self.plan is not None else "-",
             "rules": self.rules or "-", "scorer": self.scorer or "-"}
        if self.plan_cost is not None:
            m["plan_cost"] = f"{self.plan_cost:g}"
        for stage, secs in self.stage_times().items():
            m[f"{stage}_seconds"] = f"{secs:.3f}"
        if self.llm_seconds:
            m["llm_seconds"] = f"{self.llm_seconds:.3f}"
        for stage, counts in self.objects_by_stage().items():
            m[f"{stage}_objects"] = ",".join(map(str, counts))
        costs = self.planner_costs()
        m["ground_operators"] = str(int(costs["ground_operators"]))
        m["translate_seconds"] = f"{costs['translate_seconds']:.3f}"
        m["search_seconds"] = f"{costs['search_seconds']:.3f}"
        m["result"] = json.dumps({**self.to_json(), "plan": None}, separators=(",", ":"))
        return m

    @classmethod
    def from_up_metrics(cls, metrics: Mapping[str, str]) -> PlanningResult | None:
        """The result behind an ``llmflax`` answer's metrics (its plan is the UP plan's, not here);
        None for metrics that hold none (another engine's)."""
        text = metrics.get("result") if metrics else None
        if not text:
            return None
        return cls.from_json(json.loads(text))

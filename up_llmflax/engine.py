"""The ``llmflax`` unified-planning OneshotPlanner engine.

``import up_llmflax`` registers it, so ``OneshotPlanner(name="llmflax", params={...})`` works.
Every outcome is mapped to a UP status in :func:`result_status`; a pruned task that Fast
Downward finds unsolvable proves nothing, so ``UNSOLVABLE_PROVEN`` is only reported when the
*full* task was proven unsolvable.  Problems outside the supported kind get
``UNSUPPORTED_PROBLEM`` with the reason in the log messages instead of an exception.
"""

from __future__ import annotations

import logging
import time
from typing import IO, Callable, Iterator, Optional

import unified_planning as up
from unified_planning.engines import Credits, Engine
from unified_planning.engines.mixins.anytime_planner import AnytimeGuarantee, AnytimePlannerMixin
from unified_planning.engines.mixins.oneshot_planner import OneshotPlannerMixin
from unified_planning.engines.results import LogLevel, LogMessage, PlanGenerationResult
from unified_planning.engines.results import PlanGenerationResultStatus as UPStatus
from unified_planning.model import ProblemKind

from .anytime import solutions
from .errors import ConfigError, LLMFlaxError, RuleError, ScorerError, UnsupportedProblemError
from .planner import LLMFlaxPlanner
from .results import PlanningResult, Status
from .task.from_up import task_from_up

log = logging.getLogger(__name__)

credits = Credits(
    "LLM-Flax",
    "the LLM-Flax developers",
    "see the project README",
    "see the project README",
    "MIT",
    "Object-pruning planner: GNN/LLM object scores, relaxation and complementary rules, Fast Downward.",
    "Neuro-symbolic object pruning for object-rich classical planning (Flax / LLM-Flax): threshold "
    "decay over object scores, a rough plan on a rule-relaxed task, complementary expansion, and "
    "a final Fast Downward plan validated on the full task.",
)

_STATUS = {
    Status.SOLVED: UPStatus.SOLVED_SATISFICING,
    Status.UNSOLVABLE_PROVEN: UPStatus.UNSOLVABLE_PROVEN,
    Status.UNSOLVABLE_INCOMPLETE: UPStatus.UNSOLVABLE_INCOMPLETELY,
    Status.TIMEOUT: UPStatus.TIMEOUT,
    Status.MEMOUT: UPStatus.MEMOUT,
    Status.ERROR: UPStatus.INTERNAL_ERROR,
}


def result_status(result: PlanningResult) -> UPStatus:
    """The one place where loop outcomes become UP statuses."""
    return _STATUS[result.status]


def _supported_kind() -> ProblemKind:
    kind = ProblemKind(version=2)
    kind.set_problem_class("ACTION_BASED")
    kind.set_typing("FLAT_TYPING")
    kind.set_typing("HIERARCHICAL_TYPING")
    for feature in ("NEGATIVE_CONDITIONS", "EQUALITIES", "DISJUNCTIVE_CONDITIONS", "EXISTENTIAL_CONDITIONS",
                    "UNIVERSAL_CONDITIONS"):
        kind.set_conditions_kind(feature)
    kind.set_effects_kind("CONDITIONAL_EFFECTS")
    kind.set_effects_kind("FORALL_EFFECTS")
    kind.set_quality_metrics("ACTIONS_COST")
    kind.set_quality_metrics("PLAN_LENGTH")
    for feature in ("INT_NUMBERS_IN_ACTIONS_COST", "REAL_NUMBERS_IN_ACTIONS_COST", "STATIC_FLUENTS_IN_ACTIONS_COST"):
        kind.set_actions_cost_kind(feature)
    kind.set_initial_state("UNDEFINED_INITIAL_NUMERIC")  # static cost fluents declared without a default
    return kind


def _ignored(warm_start_plan, kwargs: dict) -> None:
    """Warn about the mixins' arguments this engine does not use."""
    names = (["warm_start_plan"] if warm_start_plan is not None else []) + sorted(kwargs)
    if names:
        log.warning("llmflax ignores warm_start_plan and extra arguments: %s", ", ".join(names))


class LLMFlaxEngine(Engine, OneshotPlannerMixin, AnytimePlannerMixin):
    """Flax planning loop on Fast Downward, as a OneshotPlanner and an AnytimePlanner (increasing
    quality).  ``params`` are those of :class:`LLMFlaxPlanner`."""

    def __init__(self, **params):
        Engine.__init__(self)
        OneshotPlannerMixin.__init__(self)
        AnytimePlannerMixin.__init__(self)
        self._planner = LLMFlaxPlanner(**params)
        # we answer UNSUPPORTED_PROBLEM with a reason rather than letting UP raise
        self.skip_checks = True

    @property
    def name(self) -> str:
        return "llmflax"

    @staticmethod
    def supported_kind() -> ProblemKind:
        return _supported_kind()

    @staticmethod
    def supports(problem_kind: ProblemKind) -> bool:
        return problem_kind <= _supported_kind()

    @staticmethod
    def satisfies(optimality_guarantee) -> bool:
        return False  # satisficing only

    @staticmethod
    def get_credits(**kwargs) -> Optional[Credits]:
        return credits

    def prepare(self, problem: "up.model.AbstractProblem") -> None:
        """Load what ``problem``'s domain needs (rule artifact, GNN model) before any clock runs:
        see :meth:`LLMFlaxPlanner.prepare`.  Problems we cannot take are left to ``solve``."""
        if not self.supports(problem.kind):
            return
        try:
            task, _ = task_from_up(problem)
        except UnsupportedProblemError:
            return
        self._planner.prepare(task)

    # UP's mixins compute ``problem.kind`` before they call ``_solve``/``_get_solutions``, and with
    # ``skip_checks`` (set above) they use it only for the optimality check; ``_results`` computes
    # it to answer UNSUPPORTED_PROBLEM with the reason. The kind walks the whole initial state
    # (0.1 s on a 750-object problem, a third of our time there), so these two overrides hand over
    # directly and ``_results`` computes it once and makes the mixins' check too.
    def solve(self, problem: "up.model.AbstractProblem", heuristic: Optional[Callable] = None,
              timeout: Optional[float] = None, output_stream: Optional[IO[str]] = None,
              warm_start_plan=None, **kwargs) -> PlanGenerationResult:
        _ignored(warm_start_plan, kwargs)
        return self._solve(problem, heuristic, timeout, output_stream)

    def get_solutions(self, problem: "up.model.AbstractProblem", timeout: Optional[float] = None,
                      output_stream: Optional[IO[str]] = None, warm_start_plan=None,
                      **kwargs) -> Iterator[PlanGenerationResult]:
        _ignored(warm_start_plan, kwargs)
        yield from self._get_solutions(problem, timeout, output_stream)

    def _solve(self, problem: "up.model.AbstractProblem",
               heuristic: Optional[Callable] = None,
               timeout: Optional[float] = None,
               output_stream: Optional[IO[str]] = None) -> PlanGenerationResult:
        start = time.monotonic()
        if heuristic is not None:
            log.warning("llmflax ignores the heuristic argument")
        results = self._results(problem, lambda task: [(self._planner.solve_task(task, timeout, start), True)],
                                output_stream)
        return next(results)

    def _get_solutions(self, problem: "up.model.AbstractProblem", timeout: Optional[float] = None,
                       output_stream: Optional[IO[str]] = None) -> Iterator[PlanGenerationResult]:
        """Anytime: the loop's plan as soon as it has one, then strictly better ones (see
        :mod:`up_llmflax.anytime`), each ``INTERMEDIATE``; the last result is the final answer."""
        start = time.monotonic()
        yield from self._results(problem, lambda task: solutions(self._planner, task, timeout, start), output_stream)

    @staticmethod
    def ensures(anytime_guarantee) -> bool:
        return anytime_guarantee == AnytimeGuarantee.INCREASING_QUALITY

    def _results(self, problem, run, output_stream: Optional[IO[str]] = None) -> Iterator[PlanGenerationResult]:
        """``run(task)``'s ``(result, final)`` pairs as UP results (``INTERMEDIATE`` unless final);
        problems we cannot take, and our errors, as one result that says why (errors in the user's
        input are raised)."""
        kind = problem.kind
        if not kind.has_quality_metrics() and self.optimality_metric_required:  # as UP's mixins do
            raise up.exceptions.UPUsageError("The problem has no quality metrics but the engine is required to "
                                             "satisfy an optimality guarantee!")
        if not self.supports(kind):
            extra = [f"{feature}" for feature in kind.features if feature not in _supported_kind().features]
            yield self._fail(UPStatus.UNSUPPORTED_PROBLEM, f"unsupported problem features: {', '.join(sorted(extra))}")
            return
        try:
            task, mapping = task_from_up(problem)
            for result, final in run(task):
                messages = [LogMessage(LogLevel.INFO, line) for line in result.trace()]
                level = LogLevel.ERROR if result.status == Status.ERROR else LogLevel.INFO
                messages.append(LogMessage(level, result.message))
                if output_stream is not None:
                    output_stream.write("\n".join(m.message for m in messages) + "\n")
                plan = mapping.to_up_plan(problem, result.plan) if result.plan is not None else None
                status = result_status(result) if final else UPStatus.INTERMEDIATE
                yield PlanGenerationResult(status, plan, self.name, metrics=result.to_up_metrics(),
                                           log_messages=messages)
        except UnsupportedProblemError as exc:
            yield self._fail(UPStatus.UNSUPPORTED_PROBLEM, str(exc))
        except (RuleError, ConfigError, ScorerError):
            raise  # the user's input is wrong: say so loudly, naming file and field
        except LLMFlaxError as exc:
            yield self._fail(UPStatus.INTERNAL_ERROR, str(exc))

    def _fail(self, status: UPStatus, message: str) -> PlanGenerationResult:
        log.warning("llmflax: %s", message)
        return PlanGenerationResult(status, None, self.name, metrics={"status": status.name},
                                    log_messages=[LogMessage(LogLevel.ERROR, message)])

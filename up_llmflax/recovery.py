"""Stage 2: LLM failure recovery between a Step 1 timeout and Step 2, under a budget policy.

When Step 1 times out, the model is shown the goal, the objects of the set Step 1 timed out on
(a pruned task Fast Downward cannot finish is often one that lacks an object it needs), the
excluded candidates and the state, and asked which excluded objects probably block the plan.
They are added, the task is re-planned once, and a plan that
validates on the full task is returned; anything else falls through to Step 2 *unchanged* (the
set Step 2 starts from does not grow).

The point is the budget (the paper's appendix).  Three designs are configurations, so a
benchmark can show why only the third is safe:

* ``shared`` — no gate; the LLM call and the replan share the time before the Step 2 deadline,
  so a slow model or a long replan starves Step 2;
* ``capped`` — the replan is capped at ``replan_cap_fraction`` of T, but the model's latency is
  not reserved: the call runs with the backend's own timeout and can still eat Step 2's time;
* ``gated`` (the default) — a feasibility gate before any call: skip unless the time left before
  the Step 2 deadline is at least ``t_llm + t_replan_min + t_step2_min``; the call's hard timeout
  *is* the reserved ``t_llm``; the replan gets at most ``replan_cap_fraction`` of T and never
  eats into the ``t_step2_min`` seconds Step 2 is guaranteed (Step 2 runs at least that long
  even past its usual deadline, whatever recovery did).

Every decision is logged and recorded as an attempt of stage ``recovery`` (skipped: why;
called: latency, objects added, outcome).

A fourth design asks no model: ``diagnosis`` (:class:`DiagnosisRecovery`) adds the excluded
objects the delete relaxation says the goal needs — those a relaxed plan of the full task uses
that the set lacks — under the ``gated`` budget, so the two can be measured side by side.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from .errors import ConfigError, LLMError
from .llm import Message
from .loop import Context, Step
from .rules.apply import complementary_expand
from .planners import MIN_CALL_SECONDS
from .registry import Registry
from .results import Status
from .task.relaxed import missing_objects
from .task.text import facts_about, facts_text, goal_text, names_from_answer, names_schema, objects_text

log = logging.getLogger(__name__)

#: recovery designs by name (entry-point group ``llmflax.recovery``): ``factory(backend_factory, policy)``
#: gives the Step that runs between Step 1 and Step 2
RECOVERY = Registry("recovery", {"gated": "up_llmflax.recovery:Recovery", "capped": "up_llmflax.recovery:Recovery",
                                 "shared": "up_llmflax.recovery:Recovery",
                                 "diagnosis": "up_llmflax.recovery:DiagnosisRecovery"}, what="recovery design")
LLM_DESIGNS = ("gated", "capped", "shared")


@dataclass(frozen=True)
class RecoveryPolicy:
    design: str = "gated"
    t_llm: float = 5.0            # latency reserved for the model call (its hard timeout)
    t_replan_min: float = 1.0     # the least replan worth making
    t_step2_min: float = 5.0      # Step 2 always keeps this much
    replan_cap_fraction: float = 0.15
    max_objects: int = 20         # most objects the model may name
    max_prompt_chars: int = 12000

    def __post_init__(self):
        if self.design not in RECOVERY:
            raise ConfigError(f"recovery: unknown design {self.design!r}; choose one of: {', '.join(RECOVERY.names())}")
        for name in ("t_llm", "t_replan_min", "t_step2_min"):
            if getattr(self, name) < 0:
                raise ConfigError(f"recovery_{name}: must be non-negative, got {getattr(self, name)}")
        if not 0 < self.replan_cap_fraction <= 1:
            raise ConfigError(f"recovery_replan_cap_fraction: must be in (0, 1], got {self.replan_cap_fraction}")

    @property
    def gate_seconds(self) -> float:
        return self.t_llm + self.t_replan_min + self.t_step2_min


PROMPT = """\
A planner kept only some objects of a planning problem and found no plan with them in time.
Which of the EXCLUDED objects are probably needed for a plan (they block the way, or the plan
must use or move them)? Name at most {k}, most important first.

GOAL: {goal}

INCLUDED OBJECTS (by type):
{included}

EXCLUDED CANDIDATES (by type):
{excluded}

STATE (facts by predicate{cut}):
{facts}

Answer with one JSON object: {{"objects": ["<excluded object name>", ...]}}"""


@dataclass
class Advice:
    names: list[str]
    unknown: int = 0
    seconds: float = 0.0
    prompt_chars: int = 0
    error: str | None = None


def ask_for_blockers(backend, task, included: frozenset[str], excluded: list[str], policy: RecoveryPolicy,
                     timeout: float | None) -> Advice:
    """One model call; the validated names of excluded objects it proposes."""
    facts = facts_about(task, set(included) | set(excluded))
    text, _, left_out = facts_text(facts, policy.max_prompt_chars)
    prompt = PROMPT.format(k=policy.max_objects, goal=goal_text(task), included=objects_text(task, included),
                           excluded=objects_text(task, excluded), facts=text,
                           cut=f"; {left_out} more left out for length" if left_out else "")
    schema = names_schema("objects", excluded, policy.max_objects)
    try:
        data, why, reply = backend.chat_json([Message("user", prompt)], schema=schema, timeout=timeout,
                                             max_tokens=16 * policy.max_objects + 32)
    except LLMError as exc:
        return Advice([], error=str(exc), prompt_chars=len(prompt))
    found = names_from_answer(data, "objects", set(excluded))
    if found is None:
        return Advice([], seconds=reply.seconds, prompt_chars=len(prompt),
                      error=why or f"expected a list of object names, got {type(data).__name__}")
    names, unknown = found
    return Advice(names[: policy.max_objects], unknown, reply.seconds, len(prompt))


def make_recovery(backend_factory, policy: RecoveryPolicy) -> Step:
    """The Step of ``policy.design`` (see :data:`RECOVERY`)."""
    return RECOVERY.get(policy.design)(backend_factory, policy)


class Recovery(Step):
    """The LLM designs ``gated``, ``capped`` and ``shared``, between Step 1 and Step 2; see the
    module docstring."""

    name = "recovery"

    def __init__(self, backend_factory, policy: RecoveryPolicy = RecoveryPolicy()):
        if policy.design not in LLM_DESIGNS:
            raise ConfigError(f"recovery: the LLM recovery has no design {policy.design!r} ({', '.join(LLM_DESIGNS)})")
        self.backend_factory = backend_factory
        self.policy = policy

    def skip(self, ctx: Context, why: str) -> None:
        ctx.record(self.name, len(ctx.objects), Status.SKIPPED, 0.0, why)

    def run(self, ctx: Context):
        p = self.policy
        if p.design == "gated":
            ctx.step2_min_seconds = max(ctx.step2_min_seconds, p.t_step2_min)
        if not ctx.step1_timed_out:
            return self.skip(ctx, "Step 1 did not time out")
        step2_deadline = ctx.at_fraction(ctx.budget.step2_deadline_fraction)
        before_step2 = step2_deadline - ctx.clock()
        if p.design == "gated" and before_step2 < p.gate_seconds:
            return self.skip(ctx, f"{before_step2:.1f}s left before the Step 2 deadline < t_llm + t_replan_min + "
                                  f"t_step2_min = {p.gate_seconds:.1f}s")
        if p.design != "gated" and before_step2 <= 0:
            return self.skip(ctx, "the Step 2 deadline has passed")
        included = ctx.step1_timed_out | ctx.task.protected_objects  # O_cur: the set Step 1 timed out on
        excluded = sorted(set(ctx.task.objects) - included)
        if not excluded:
            return self.skip(ctx, "no excluded objects")
        llm_timeout = {"gated": p.t_llm, "shared": before_step2, "capped": None}[p.design]
        try:
            backend = self.backend_factory()
        except Exception as exc:  # noqa: BLE001 - a backend that cannot be built is a skipped recovery
            return self.skip(ctx, f"no LLM backend: {exc}")
        t0 = ctx.clock()
        advice = ask_for_blockers(backend, ctx.task, included, excluded, p, llm_timeout)
        latency = ctx.clock() - t0
        detail = (f"LLM {latency:.2f}s, prompt {advice.prompt_chars} chars, {len(advice.names)} object(s) proposed"
                  + (f", {advice.unknown} unknown or not excluded dropped" if advice.unknown else ""))
        if advice.error or not advice.names:
            ctx.record(self.name, len(included), Status.LLM_FAILED if advice.error else Status.NO_ADVICE, latency,
                       detail + (f": {advice.error}" if advice.error else ""), llm_seconds=latency)
            return None
        keep = included | set(advice.names)  # as the paper does: the model's objects alone, no rule expansion
        now = ctx.clock()
        if p.design == "shared":
            until = step2_deadline
        elif p.design == "capped":
            until = now + p.replan_cap_fraction * ctx.timeout
        else:
            until = min(now + p.replan_cap_fraction * ctx.timeout, step2_deadline - p.t_step2_min)
        until = min(until, ctx.deadline)
        if until - now < max(p.t_replan_min, MIN_CALL_SECONDS):
            ctx.record(self.name, len(keep), Status.SKIPPED, latency, detail + f"; only {until - now:.1f}s left to replan",
                       llm_seconds=latency)
            return None
        ctx.record(self.name, len(included), Status.ADVISED, latency, detail + f": {', '.join(advice.names[:10])}",
                   llm_seconds=latency)
        out, plan = ctx.subtask_attempt(self.name, keep, until, f"replan with {len(advice.names)} added")
        return plan


class DiagnosisRecovery(Step):
    """``diagnosis``: Stage 2 without a model.  When Step 1 timed out, add to the set it timed out
    on the excluded objects a relaxed plan of the full task needs: first those without which the
    set's own relaxation cannot reach the goal, else (the set is relaxed-solvable, so it failed
    beyond the relaxation) those a relaxed plan of the full task uses that the set lacks; the
    complementary rules are applied, and the task is replanned once under the ``gated`` budget
    (the gate needs no model latency: ``t_replan_min + t_step2_min``)."""

    name = "recovery"

    def __init__(self, backend_factory=None, policy: RecoveryPolicy = RecoveryPolicy(design="diagnosis")):
        self.policy = policy

    def run(self, ctx: Context):
        p = self.policy
        ctx.step2_min_seconds = max(ctx.step2_min_seconds, p.t_step2_min)
        if not ctx.step1_timed_out:
            return ctx.record(self.name, len(ctx.objects), Status.SKIPPED, 0.0, "Step 1 did not time out")
        step2_deadline = ctx.at_fraction(ctx.budget.step2_deadline_fraction)
        gate = p.t_replan_min + p.t_step2_min
        if step2_deadline - ctx.clock() < gate:
            return ctx.record(self.name, len(ctx.objects), Status.SKIPPED, 0.0,
                              f"{step2_deadline - ctx.clock():.1f}s left before the Step 2 deadline < t_replan_min + "
                              f"t_step2_min = {gate:.1f}s")
        included = ctx.step1_timed_out | ctx.task.protected_objects
        t0 = ctx.clock()
        limit = max(0.1, min(2.0, (step2_deadline - t0) / 10))
        needed, _ = missing_objects(ctx.task, included, limit)
        how = "the set's relaxation cannot reach the goal without them"
        if not needed:
            used, reachable = missing_objects(ctx.task, frozenset(), limit)
            needed = used - included
            how = "a relaxed plan of the full task uses them" if reachable else "the full task is relaxed-unsolvable"
        seconds = ctx.clock() - t0
        if not needed:
            return ctx.record(self.name, len(included), Status.NO_ADVICE, seconds, f"no excluded object found ({how})")
        keep = complementary_expand(ctx.task, included | needed, ctx.rules.complementary)
        now = ctx.clock()
        until = min(now + p.replan_cap_fraction * ctx.timeout, step2_deadline - p.t_step2_min, ctx.deadline)
        names = sorted(needed)
        ctx.record(self.name, len(included), Status.ADVISED, seconds,
                   f"diagnosis: {len(names)} object(s), {how}: {', '.join(names[:10])}")
        if until - now < max(p.t_replan_min, MIN_CALL_SECONDS):
            return ctx.record(self.name, len(keep), Status.SKIPPED, 0.0, f"only {until - now:.1f}s left to replan")
        out, plan = ctx.subtask_attempt(self.name, keep, until, f"replan with {len(keep) - len(included)} added")
        return plan

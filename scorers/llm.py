"""Stage 3: zero-shot object scores from a language model (``scorer: "llm"``).

One model call per problem (cached by the problem's content); ``train()`` does nothing.  Two
prompt designs, so they can be compared:

* ``mode="paper"`` — the LLM-Flax paper's: the goal, every object with its type and the first
  ``fact_cap`` (80) state facts in alphabetical order; the model returns ``{object: score}``.
  Unknown names are dropped, missing objects get ``missing_score``, values outside [0, 1] are
  clipped, and each is counted.  On 15x15 MazeNamo (240+ objects, ~1 500 facts) the cap hides
  most of the state and the 240-entry answer is long, which is where the paper's scorer collapses.
* ``mode="ranked"`` (default) — every fact, in the compact grouped encoding of
  :mod:`up_llmflax.task.text` (about 2 characters of prompt per fact argument), trimmed to
  ``max_prompt_chars`` with the facts about goal objects first; the model returns only a *ranking*
  of the ``top_k`` most relevant objects, a short answer whatever the problem size.  Ranks map to
  a smooth distribution (0.95 for the first down to 0.55 for the k-th), and objects the model did
  not rank get a score that falls with their distance, over shared facts, from the goal and
  ranked objects (0.5 next to them, decaying by 0.75 per step).  A binary top-K distribution
  would leave Step 1's threshold decay nothing to decay through; this one has many levels.

On any model failure every object gets 0.5 (the decay then still works, as with the uniform
scorer), and the failure is recorded.  The answer's ``info`` holds the accounting of the call:
mode, prompt size, latency, tokens, how many objects got scores, unknown/clipped/missing counts.
"""

from __future__ import annotations

import logging
import time
from typing import Any

from up_llmflax.errors import LLMError, ScorerError
from up_llmflax.llm import Message
from up_llmflax.task import Task
from up_llmflax.task.graph import bfs
from up_llmflax.task.text import facts_about, facts_text, goal_text, names_from_answer, names_schema, objects_text

from .base import Scorer, Scores

log = logging.getLogger(__name__)

MODES = ("ranked", "paper")

PAPER_PROMPT = """\
Score how likely each object is to be needed in a plan for this planning problem, from 0 (irrelevant) to 1
(certainly needed).

GOAL: {goal}

OBJECTS (by type):
{objects}

STATE (first {n} facts, alphabetical):
{facts}

Answer with one JSON object mapping every object name to a number between 0 and 1."""

RANKED_PROMPT = """\
A planner will keep only the objects of this planning problem that a plan needs. Rank the {k} objects most
likely to be needed (used, moved, or standing in the way), most important first.

GOAL: {goal}

OBJECTS (by type):
{objects}

STATE (all facts, grouped by predicate{cut}):
{facts}

Answer with one JSON object: {{"ranking": ["<object name>", ...]}} with up to {k} names."""


class LLMScorer(Scorer):
    name = "llm"

    def __init__(self, backend=None, *, mode: str = "ranked", fact_cap: int = 80, top_k: int = 40,
                 max_prompt_chars: int = 24000, missing_score: float = 0.1, failure_score: float = 0.5,
                 timeout: float | None = None, cache_size: int = 64):
        super().__init__(cache_size)
        if backend is None:
            raise ScorerError("the llm scorer needs an LLM: params={'scorer': 'llm', 'llm': {'backend': 'ollama', "
                              "'model': ...}} (or 'llama-cpp' for the embedded model)")
        if mode not in MODES:
            raise ScorerError(f"llm scorer: mode must be one of {MODES}, got {mode!r}")
        if top_k < 1 or fact_cap < 0:
            raise ScorerError(f"llm scorer: top_k must be >= 1 and fact_cap >= 0, got {top_k}, {fact_cap}")
        self.backend, self.mode = backend, mode
        self.fact_cap, self.top_k, self.max_prompt_chars = int(fact_cap), int(top_k), int(max_prompt_chars)
        self.missing_score, self.failure_score = float(missing_score), float(failure_score)
        self.timeout = timeout

    def _score(self, task: Task, time_limit: float | None) -> Scores:
        limit = min(x for x in (self.timeout, time_limit, self.backend.timeout) if x is not None)
        t0 = time.monotonic()
        scores, info = (self._paper if self.mode == "paper" else self._ranked)(task, limit)
        seconds = time.monotonic() - t0
        error = info.pop("error", None)
        info.update(mode=self.mode, seconds=round(seconds, 3))
        log.info("llm scorer (%s): %s", self.mode, ", ".join(f"{k}={v}" for k, v in info.items())
                 + (f"; failed: {error}" if error else ""))
        return Scores(scores, info, llm_seconds=seconds, error=error)

    # ------------------------------------------------------------------ the two designs
    def _call(self, prompt: str, schema: dict, limit: float, max_tokens: int):
        try:
            return self.backend.chat_json([Message("user", prompt)], schema=schema, timeout=limit,
                                          max_tokens=max_tokens) + (None,)
        except LLMError as exc:
            return None, None, None, str(exc)

    def _fail(self, task, info: dict, why: str):
        info["error"] = why
        info["scored"] = 0
        return dict.fromkeys(task.objects, self.failure_score), info

    def _paper(self, task, limit: float):
        facts = list(task.sorted_init()[: self.fact_cap])
        text, written, _ = facts_text(facts)
        prompt = PAPER_PROMPT.format(goal=goal_text(task), objects=objects_text(task, task.objects), n=written,
                                     facts=text)
        info: dict[str, Any] = {"prompt_chars": len(prompt), "facts_shown": written, "facts_total": len(task.init)}
        schema = {"type": "object", "additionalProperties": {"type": "number"}}
        data, why, reply, err = self._call(prompt, schema, limit, 8 * len(task.objects) + 16)
        if reply is not None:
            info.update(llm_seconds=round(reply.seconds, 3), prompt_tokens=reply.prompt_tokens,
                        completion_tokens=reply.completion_tokens)
        if err or not isinstance(data, dict):
            return self._fail(task, info, err or why or "the answer is not a JSON object")
        scores, unknown, clipped = {}, 0, 0
        for name, value in data.items():
            name = str(name).split("#")[0].strip().lower()
            if name not in task.objects:
                unknown += 1
                continue
            try:
                v = float(value)
            except (TypeError, ValueError):
                unknown += 1
                continue
            if not 0.0 <= v <= 1.0:
                clipped += 1
                v = min(1.0, max(0.0, v))
            scores[name] = v
        missing = [o for o in task.objects if o not in scores]
        for o in missing:
            scores[o] = self.missing_score
        info.update(scored=len(task.objects) - len(missing), unknown=unknown, clipped=clipped, missing=len(missing))
        return scores, info

    def _ranked(self, task, limit: float):
        goal_objs = task.goal_objects
        ordered = facts_about(task, goal_objs) + [f for f in task.sorted_init() if not set(f[1:]) & goal_objs]
        k = min(self.top_k, len(task.objects))
        head = RANKED_PROMPT.format(k=k, goal=goal_text(task), objects=objects_text(task, task.objects), cut="",
                                    facts="")
        text, written, left_out = facts_text(ordered, max(0, self.max_prompt_chars - len(head)))
        prompt = RANKED_PROMPT.format(k=k, goal=goal_text(task), objects=objects_text(task, task.objects),
                                      facts=text, cut=f"; {left_out} left out for length" if left_out else "")
        info: dict[str, Any] = {"prompt_chars": len(prompt), "facts_shown": written, "facts_total": len(task.init)}
        data, why, reply, err = self._call(prompt, names_schema("ranking", task.objects, k), limit, 12 * k + 32)
        if reply is not None:
            info.update(llm_seconds=round(reply.seconds, 3), prompt_tokens=reply.prompt_tokens,
                        completion_tokens=reply.completion_tokens)
        found = None if err else names_from_answer(data, "ranking", task.objects)
        if found is None:
            return self._fail(task, info, err or why or "the answer holds no ranking list")
        ranked, unknown = found
        scores = rank_scores(task, ranked[:k])
        info.update(scored=len(ranked[:k]), unknown=unknown)
        return scores, info


def rank_scores(task, ranked: list[str], top: float = 0.95, bottom: float = 0.55, near: float = 0.5,
                decay: float = 0.75, floor: float = 0.02) -> dict[str, float]:
    """Ranks to a smooth score distribution; unranked objects by distance over shared facts."""
    scores: dict[str, float] = {}
    n = len(ranked)
    for r, name in enumerate(ranked):
        scores[name] = top - (top - bottom) * (r / (n - 1) if n > 1 else 0.0)
    for g in task.goal_objects:
        scores[g] = max(scores.get(g, 0.0), top)
    adj = task.adjacency()
    dist = bfs(lambda o: adj.get(o, ()), list(scores))
    for o in task.objects:
        if o not in scores:
            d = dist.get(o)
            scores[o] = max(floor, near * decay ** (d - 1)) if d is not None else floor
    return scores

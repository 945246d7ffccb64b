"""What a rule source returns: the rules, why they are what they are, and the generation report."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from up_llmflax.rules import RuleSet


@dataclass(frozen=True)
class Generated:
    """A rule source's answer for one domain."""

    rules: RuleSet
    notes: tuple[str, ...] = ()        # e.g. the analysis' reasons, one line each
    report: Any = field(default=None)  # the LLM source's GenerationReport (attempts, quality table)

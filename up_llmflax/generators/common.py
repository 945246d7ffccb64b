"""Pieces shared by the per-domain problem generators (see :mod:`.generate`)."""

from __future__ import annotations

import hashlib
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..errors import LLMFlaxError, ProblemGenerationError
from .. import shipped

DIFFICULTIES = ("easy", "medium", "hard", "expert")
#: a class of its own, asked for by name only: plain FD did not finish within the time limit, so
#: the problem may be unsolvable (the cheap dead-end checks passed); what pruning exists for
BEYOND = "beyond"


class CandidateRejected(LLMFlaxError):
    """Raised by a family's ``draw`` when a candidate cannot be built (the reason is the message);
    the generation loop counts it like any other rejection."""


def derive_seed(run_seed: int, index: int, domain: str = "mazenamo") -> int:
    """The seed of candidate ``index`` of a run: stable across Python versions and platforms."""
    digest = hashlib.sha256(f"{domain}:{int(run_seed)}:{int(index)}".encode()).digest()
    return int.from_bytes(digest[:8], "big")


def classify(seconds: float, thresholds: Sequence[float]) -> str:
    """easy / medium / hard / expert for a plain-FD time; pure."""
    easy, medium, hard = thresholds
    if not easy <= medium <= hard:
        raise ProblemGenerationError(f"thresholds must be increasing, got {tuple(thresholds)}")
    if seconds < easy:
        return "easy"
    if seconds < medium:
        return "medium"
    if seconds < hard:
        return "hard"
    return "expert"


def scaled(base: Sequence[float], scale: float) -> tuple[float, float, float]:
    return tuple(round(t * scale, 2) for t in base)  # type: ignore[return-value]


def check_probability(name: str, value: float, *, below_one: bool = False) -> None:
    if not 0.0 <= value <= 1.0 or (below_one and value >= 1.0):
        raise ProblemGenerationError(f"{name} must be in [0, {'1)' if below_one else '1]'}, got {value}")


def check_at_least(name: str, value: Any, low: int) -> int:
    """An integer parameter of at least ``low``; the error names the parameter and the value."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ProblemGenerationError(f"{name} must be an integer of at least {low}, got {value!r}")
    return value


def fill(items: Sequence[str], first: str, indent: str = " ", width: int = 79) -> list[str]:
    """``first`` followed by ``items`` separated by spaces, broken into lines of at most ``width``
    characters (the continuation lines start with ``indent``), as the IPC problem files are."""
    lines, line = [], first
    for item in items:
        if len(line) + 1 + len(item) > width and line.strip():
            lines.append(line)
            line = indent + item
        else:
            line = f"{line} {item}" if line.strip() else line + item
    return lines + [line]


def check_range(name: str, value: Any, low: int) -> tuple[int, int]:
    """A (min, max) pair of integers with ``low <= min <= max``."""
    try:
        a, b = (int(x) for x in value)
    except (TypeError, ValueError):
        raise ProblemGenerationError(f"{name} must be a pair MIN,MAX of integers, got {value!r}") from None
    if a < low or b < a:
        raise ProblemGenerationError(f"{name} must satisfy {low} <= MIN <= MAX, got {a},{b}")
    return a, b


def check_count(name: str, value: Any, low: int) -> tuple[int, int]:
    """Like :func:`check_range`, but a single integer ``N`` also stands for ``N,N``."""
    if isinstance(value, int) and not isinstance(value, bool):
        value = (value, value)
    return check_range(name, value, low)


class ProblemFamily(ABC):
    """One domain's random problems: a pure ``draw(seed)``, its PDDL writer and a cheap filter.

    Subclasses set ``name`` and ``size_key`` (the parameter that names the size in messages) and
    implement the methods below; the shared loop in :func:`.generate.generate_family` does the planning, validation, labelling and bookkeeping.
    """

    name = ""
    size_key = "size"
    min_plan_length = 10
    #: the constructor's keyword parameters the command line may set (``--size``, ``--walls``, ...)
    FLAGS: tuple[str, ...] = ()

    @abstractmethod
    def parameters(self) -> dict:
        """The parameters recorded in index.json, in order."""

    @abstractmethod
    def draw(self, seed: int):
        """One random instance, a pure function of ``seed`` and the parameters; may raise
        :class:`CandidateRejected`."""

    def prefilter(self, instance) -> str:
        """'' when worth planning, else why the candidate is certainly unsolvable."""
        return ""

    @abstractmethod
    def to_pddl(self, instance) -> str:
        """The problem text in the shipped benchmarks' exact layout."""

    def known_plan(self, instance):
        """A plan known to solve ``instance`` (``(action, arg, ...)`` steps, built with it), or None.
        The generation loop validates it and writes it beside the problem."""
        return None

    def describe(self, instance) -> dict:
        """Per-problem fields for index.json (after plan_length, before sha256)."""
        return {}

    @abstractmethod
    def default_thresholds(self) -> tuple[float, float, float]:
        """(easy, medium, hard) upper bounds in FD seconds for these parameters."""

    def domain_file(self) -> Path:
        return shipped.domain_file(self.name)

"""The one exception hierarchy of the project (``up_llmflax``, ``scorers``, ``rulegen`` alike).

Every error the project raises derives from :class:`LLMFlaxError`, so a caller catches one
class.  Messages name the file, field and value involved.

* bad input: :class:`PDDLParseError`, :class:`UnsupportedProblemError`, :class:`RuleError`,
  :class:`ConfigError`, :class:`ScorerError`;
* a sub-task planner that cannot run or crashed: :class:`PlannerError`;
* a language model that cannot be used: :class:`LLMError` and its subclasses (Stages 1, 2 and 3);
* rule generation and tuning: :class:`RuleGenError`, :class:`GenerationFailed`, :class:`TuneError`;
* the tools on top: :class:`BenchError`, :class:`ProblemGenerationError`.
"""

from __future__ import annotations


class LLMFlaxError(Exception):
    """Root of every error raised by the project."""


class UnsupportedProblemError(LLMFlaxError):
    """The problem uses a feature the pipeline cannot handle (the message says which)."""


class PDDLParseError(LLMFlaxError):
    """A PDDL file could not be read."""


class RuleError(LLMFlaxError):
    """A rule file is malformed or does not match the domain.

    ``issues`` holds one human-readable line per problem found, each naming the rule and field.
    """

    #: at most this many issues are spelled out in the message (all are kept in ``issues``)
    SHOWN = 50

    def __init__(self, source: str, issues: list[str] | tuple[str, ...]):
        self.source = source
        self.issues = tuple(issues)
        if len(self.issues) == 1:  # one problem, one line
            super().__init__(f"{source}: {self.issues[0]}")
            return
        lines = "\n".join(f"  - {i}" for i in self.issues[: self.SHOWN])
        more = len(self.issues) - self.SHOWN
        if more > 0:
            lines += f"\n  ... and {more} more"
        super().__init__(f"{source}: {len(self.issues)} problem(s) in rule file:\n{lines}")


class PlannerError(LLMFlaxError):
    """A sub-task planner could not be run or crashed; the message carries the tail of its log."""


class ConfigError(LLMFlaxError):
    """An engine parameter or option is unknown or has a bad value."""


class ScorerError(LLMFlaxError):
    """An object scorer cannot be built or used (unknown name, bad model file, missing extra)."""


# ----------------------------------------------------------------------------- language models
class LLMError(LLMFlaxError):
    """A language-model call failed.  ``backend`` and ``url`` say which server."""

    def __init__(self, message: str, *, backend: str = "", url: str = "", status: int | None = None):
        prefix = f"{backend} at {url}: " if backend and url else (f"{backend}: " if backend else "")
        super().__init__(prefix + message)
        self.backend, self.url, self.status = backend, url, status


class LLMUnavailable(LLMError):
    """The server could not be reached (connection refused, DNS, reset) after the retries."""


class LLMTimeout(LLMError):
    """The call did not finish within its time limit."""


class LLMModelNotFound(LLMError):
    """The server answered that the requested model does not exist."""


class LLMServerError(LLMError):
    """The server answered with an HTTP error (5xx after retries, or a 4xx)."""


class LLMResponseError(LLMError):
    """The reply is not what the API promises: not JSON, streamed, empty, or missing fields."""


class LLMContextOverflow(LLMError):
    """The prompt does not fit the model's context window (refused, or truncated by the server)."""


class LLMMissingExtra(LLMError):
    """An optional dependency of the backend is not installed; the message says which extra."""


# ----------------------------------------------------------------------------- rule generation
class RuleGenError(LLMFlaxError):
    """Rule generation (Stage 1) or tuning was asked for something it cannot do."""


class GenerationFailed(RuleGenError):
    """No valid rule set after every attempt; ``report`` holds what each attempt produced."""

    def __init__(self, message: str, report=None):
        super().__init__(message)
        self.report = report


class TuneError(RuleGenError):
    """Bad input to rule tuning (rules, domain, problems) or nothing to measure."""


# ----------------------------------------------------------------------------- tools
class BenchError(LLMFlaxError):
    """A bad benchmark request: unknown configuration or preset, missing files, unreadable results."""


class ProblemGenerationError(LLMFlaxError):
    """Bad parameters for a problem generator, or a generator that cannot keep its promise."""

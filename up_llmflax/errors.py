"""Exception hierarchy of :mod:`up_llmflax`.

Every error raised by the package derives from :class:`LLMFlaxError`, so a caller can catch one
class.  Messages name the file, field and value involved.
"""

from __future__ import annotations


class LLMFlaxError(Exception):
    """Root of every error raised by up_llmflax."""


class UnsupportedProblemError(LLMFlaxError):
    """The problem uses a feature the pipeline cannot handle (the message says which)."""


class PDDLParseError(LLMFlaxError):
    """A PDDL file could not be read."""


class RuleError(LLMFlaxError):
    """A rule file is malformed or does not match the domain.

    ``issues`` holds one human-readable line per problem found, each naming the rule and field.
    """

    def __init__(self, source: str, issues: list[str] | tuple[str, ...]):
        self.source = source
        self.issues = tuple(issues)
        lines = "\n".join(f"  - {i}" for i in self.issues)
        super().__init__(f"{source}: {len(self.issues)} problem(s) in rule file:\n{lines}")


class PlannerError(LLMFlaxError):
    """Fast Downward could not be run or crashed; the message carries the tail of its log."""


class ConfigError(LLMFlaxError):
    """An engine parameter is unknown or has a bad value."""

"""Exception hierarchy of :mod:`rulegen`.

:class:`RuleGenError` is the root (it derives from :class:`up_llmflax.errors.LLMFlaxError`, so one
``except`` catches every error of the project).  :class:`LLMError` and its subclasses come from
talking to a language model; each carries the backend, the URL and, when there was one, the
server's own message.
"""

from __future__ import annotations

from up_llmflax.errors import LLMFlaxError


class RuleGenError(LLMFlaxError):
    """Root of every error raised by rulegen."""


class GenerationFailed(RuleGenError):
    """No valid rule set after every attempt; ``report`` holds what each attempt produced."""

    def __init__(self, message: str, report=None):
        super().__init__(message)
        self.report = report


class LLMError(RuleGenError):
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

"""What every backend shares: messages, the reply record, and the call wrapper."""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

from ..errors import LLMError, LLMResponseError
from .extract import extract_json
from .transport import public_url

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Message:
    role: str  # system | user | assistant
    content: str

    def to_json(self) -> dict:
        return {"role": self.role, "content": self.content}


@dataclass(frozen=True)
class LLMReply:
    """One model answer with its accounting."""

    text: str
    backend: str
    model: str
    seconds: float
    prompt_tokens: int | None = None
    completion_tokens: int | None = None
    http_attempts: int = 1
    finish_reason: str | None = None
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False)

    def accounting(self) -> dict:
        return {"seconds": round(self.seconds, 3), "prompt_tokens": self.prompt_tokens,
                "completion_tokens": self.completion_tokens, "http_attempts": self.http_attempts,
                "finish_reason": self.finish_reason}


def estimate_tokens(text: str) -> int:
    """A low estimate of the token count (4 characters per token; PDDL runs nearer 3).

    Used to refuse a prompt that surely cannot fit before sending it; a prompt that only nearly
    fits is caught from the server's own count instead.
    """
    return len(text) // 4 + 1


class LLMBackend:
    """A chat model reached by name.  Subclasses implement :meth:`_chat` and :meth:`check`.

    ``timeout`` bounds every call (a call may ask for less); ``retries``/``backoff`` apply to
    connection failures and 5xx answers only.  ``temperature``/``seed`` default to
    deterministic decoding, ``max_tokens`` caps the answer, ``num_ctx`` is the context window
    the prompt must fit in.
    """

    name = "base"

    def __init__(self, model: str | None = None, url: str | None = None, *, timeout: float = 120.0,
                 retries: int = 2, backoff: float = 0.5, temperature: float = 0.0, seed: int = 0,
                 max_tokens: int = 1024, num_ctx: int = 16384):
        if timeout <= 0:
            raise ValueError(f"timeout must be positive, got {timeout}")
        self.model = model
        self.endpoint = url             # what requests go to (credentials included)
        self.url = public_url(url)      # what is recorded and shown (credentials stripped)
        self.timeout, self.retries, self.backoff = float(timeout), int(retries), float(backoff)
        self.temperature, self.seed = float(temperature), int(seed)
        self.max_tokens, self.num_ctx = int(max_tokens), int(num_ctx)
        self.calls: list[dict] = []  # accounting of every call, for reports

    def chat(self, messages: Sequence[Message], *, schema: Mapping[str, Any] | None = None,
             timeout: float | None = None, max_tokens: int | None = None,
             temperature: float | None = None) -> LLMReply:
        """Send ``messages``; the model's answer.  ``schema`` asks for JSON of that shape;
        ``temperature`` overrides the backend's for this call."""
        limit = self.timeout if timeout is None else min(float(timeout), self.timeout)
        if limit <= 0:
            raise LLMError("no time left for the call", backend=self.name, url=self.url or "")
        start = time.monotonic()
        try:
            reply = self._chat(list(messages), schema, limit, max_tokens or self.max_tokens,
                               self.temperature if temperature is None else float(temperature))
        except LLMError as exc:
            self.calls.append({"ok": False, "seconds": round(time.monotonic() - start, 3), "error": str(exc)})
            raise
        if not reply.text.strip():
            self.calls.append({"ok": False, **reply.accounting(), "error": "empty answer"})
            raise LLMResponseError("the model returned an empty answer", backend=self.name, url=self.url or "")
        self.calls.append({"ok": True, **reply.accounting()})
        log.info("%s %s: %.2fs, %s prompt + %s completion tokens", self.name, self.model, reply.seconds,
                 reply.prompt_tokens, reply.completion_tokens)
        return reply

    def chat_json(self, messages: Sequence[Message], *, schema: Mapping[str, Any] | None = None,
                  timeout: float | None = None, max_tokens: int | None = None):
        """:meth:`chat`, then the JSON value of the answer: ``(data or None, why not or None, reply)``.

        Transport failures raise (an :class:`LLMError`); an answer without usable JSON does not.
        A bare JSON list is accepted too.
        """
        reply = self.chat(messages, schema=schema, timeout=timeout, max_tokens=max_tokens)
        text = reply.text.strip()
        if text.startswith("["):
            try:
                return json.loads(text), None, reply
            except ValueError:
                pass
        ex = extract_json(text)
        return ex.data, ex.error, reply

    def _chat(self, messages: list[Message], schema, timeout: float, max_tokens: int,
              temperature: float) -> LLMReply:
        raise NotImplementedError

    def check(self, timeout: float = 5.0) -> str:
        """Raise an :class:`LLMError` unless the server is up and has the model; a short description."""
        raise NotImplementedError

    def warm_up(self) -> None:
        """Do the slow one-time work (loading an in-process model) now, outside any call's budget."""

    def describe(self) -> dict:
        return {"backend": self.name, "model": self.model, **({"url": self.url} if self.url else {}),
                "temperature": self.temperature, "seed": self.seed}

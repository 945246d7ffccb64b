"""What every backend shares: messages, the reply record, and the call wrapper.

The wrapper (:meth:`LLMBackend.chat`) bounds the call's time, logs its progress at INFO (a
"waiting" line every :data:`PROGRESS_EVERY` seconds while a slow model works, then the seconds and
tokens of the answer), refuses an empty answer, and checks every answer given a JSON schema against
that schema *here*: servers fail open (one may take a schema with HTTP 200 and not enforce it), so
what the server promised is never trusted.  The result of the check is on the reply
(``schema_issues``) and in its accounting; :meth:`LLMBackend.chat_json` with ``strict=True``
raises :class:`LLMSchemaError` instead.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

from ..errors import LLMError, LLMResponseError
from .extract import Extracted, extract_json, schema_issues
from .transport import public_url

log = logging.getLogger(__name__)

#: seconds between the "waiting for the answer" progress lines (INFO) of one call; the environment
#: variable ``LLMFLAX_PROGRESS_EVERY`` and a backend's ``progress_every`` option override it, 0 turns
#: them off
PROGRESS_EVERY = 15.0
PROGRESS_ENV = "LLMFLAX_PROGRESS_EVERY"


def progress_every() -> float:
    """The default seconds between progress lines: ``LLMFLAX_PROGRESS_EVERY``, else :data:`PROGRESS_EVERY`."""
    raw = os.environ.get(PROGRESS_ENV, "").strip()
    if raw:
        try:
            value = float(raw)
        except ValueError:
            value = -1.0
        if value >= 0:
            return value
        log.warning("%s=%r is not a number of seconds >= 0; using %.0f", PROGRESS_ENV, raw, PROGRESS_EVERY)
    return PROGRESS_EVERY


class LLMSchemaError(LLMResponseError):
    """The answer does not match the JSON schema it was asked for (the server did not enforce it).
    ``issues`` lists what is wrong, ``"$.path: message"`` a line."""

    def __init__(self, message: str, *, issues: Sequence[str] = (), **kw):
        super().__init__(message, **kw)
        self.issues = list(issues)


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
    #: where the text came from: "content", or "thinking" when a thinking model left the content
    #: empty and wrote its answer into its reasoning (Ollama ``message.thinking``, vLLM ``reasoning``)
    answer_from: str = "content"
    thinking: str | None = field(default=None, repr=False)  # the model's reasoning, when it sent one
    constraint: str | None = None  # what constrained the answer: format=schema, json_schema, json_object, ...
    notes: tuple[str, ...] = ()  # what the backend had to work around (a refused response_format, ...)
    schema_checked: bool = False
    schema_issues: tuple[str, ...] = ()  # the answer against the schema it was asked for, checked locally

    def accounting(self) -> dict:
        out = {"seconds": round(self.seconds, 3), "prompt_tokens": self.prompt_tokens,
               "completion_tokens": self.completion_tokens, "http_attempts": self.http_attempts,
               "finish_reason": self.finish_reason, "answer_from": self.answer_from}
        if self.thinking:
            out["thinking_chars"] = len(self.thinking)
        if self.constraint is not None:
            out["constraint"] = self.constraint
        if self.notes:
            out["notes"] = list(self.notes)
        if self.schema_checked:
            out["schema_ok"] = not self.schema_issues
            if self.schema_issues:
                out["schema_issues"] = list(self.schema_issues)
        return out


THINK_OPEN, THINK_CLOSE = "<think>", "</think>"


def split_thinking(content: str) -> tuple[str, str | None]:
    """``content`` without a leading ``<think>...</think>`` block, and the block's text.

    Servers that do not separate reasoning (llama.cpp with ``--reasoning-format none``, LM Studio
    without its reasoning parser, vLLM without ``--reasoning-parser``) leave it in the content; the
    JSON answer follows it.  A block that is not closed is left alone (the answer was cut off
    while thinking; the caller sees that text).
    """
    text = content.lstrip()
    if not text.startswith(THINK_OPEN):
        return content, None
    end = text.find(THINK_CLOSE)
    if end < 0:
        return content, None
    return text[end + len(THINK_CLOSE):].lstrip(), text[len(THINK_OPEN):end].strip()


def pick_answer(content: str | None, thinking: str | None) -> tuple[str, str, str | None]:
    """``(text, answer_from, thinking)`` of one reply: the content (less a leading think block);
    the reasoning when the content is empty (a thinking model that put its answer there)."""
    content = content if isinstance(content, str) else ""
    thinking = thinking if isinstance(thinking, str) and thinking.strip() else None
    content, inline = split_thinking(content)
    thinking = thinking or inline
    if not content.strip() and thinking:
        return thinking, "thinking", thinking
    return content, "content", thinking


def answer_json(text: str) -> Extracted:
    """The JSON value of an answer: a bare JSON list as it is, else the first object in it."""
    stripped = text.strip()
    if stripped.startswith("["):
        try:
            return Extracted(json.loads(stripped))
        except ValueError:
            pass
    return extract_json(stripped)


class _Heartbeat:
    """A progress line at INFO every ``every`` seconds until the call ends (a slow model otherwise
    shows nothing for minutes)."""

    def __init__(self, backend: "LLMBackend", limit: float, prompt_tokens: int, max_tokens: int, every: float):
        self.backend, self.limit, self.prompt_tokens, self.max_tokens = backend, limit, prompt_tokens, max_tokens
        self.every = every
        self.start = time.monotonic()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self):
        if self.every > 0:
            self._thread = threading.Thread(target=self._run, daemon=True, name="llm-progress")
            self._thread.start()
        return self

    def _run(self):
        while not self._stop.wait(self.every):
            log.info("%s %s: waiting for the answer: %.0fs of %.0fs (prompt about %d tokens, answer up to %d)",
                     self.backend.name, self.backend.model, time.monotonic() - self.start, self.limit,
                     self.prompt_tokens, self.max_tokens)

    def __exit__(self, *exc):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)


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
    the prompt must fit in.  ``progress_every`` is the seconds between the INFO lines that show a
    call still waiting (default: :func:`progress_every`; 0 turns them off).
    """

    name = "base"

    def __init__(self, model: str | None = None, url: str | None = None, *, timeout: float = 120.0,
                 retries: int = 2, backoff: float = 0.5, temperature: float = 0.0, seed: int = 0,
                 max_tokens: int = 1024, num_ctx: int = 16384, progress_every: float | None = None):
        if timeout <= 0:
            raise ValueError(f"timeout must be positive, got {timeout}")
        if progress_every is not None and not progress_every >= 0:
            raise ValueError(f"progress_every must be at least 0 seconds, got {progress_every}")
        self.progress_every = progress_every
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
        messages = list(messages)
        tokens = max_tokens or self.max_tokens
        every = progress_every() if self.progress_every is None else self.progress_every
        try:
            with _Heartbeat(self, limit, estimate_tokens("".join(m.content for m in messages)), tokens, every):
                reply = self._chat(messages, schema, limit, tokens,
                                   self.temperature if temperature is None else float(temperature))
        except LLMError as exc:
            self.calls.append({"ok": False, "seconds": round(time.monotonic() - start, 3), "error": str(exc)})
            raise
        if not reply.text.strip():
            self.calls.append({"ok": False, **reply.accounting(), "error": "empty answer"})
            why = "the model returned an empty answer"
            if reply.finish_reason == "length":
                why += f" (cut off at the token limit, {reply.completion_tokens} tokens)"
            raise LLMResponseError(why, backend=self.name, url=self.url or "")
        if schema is not None:
            reply = self._checked(reply, schema)
        self.calls.append({"ok": True, **reply.accounting()})
        rate = (f" ({reply.completion_tokens / reply.seconds:.1f} tokens/s)"
                if reply.completion_tokens and reply.seconds > 0 else "")
        log.info("%s %s: answered in %.2fs, %s prompt + %s completion tokens%s, finish %s%s%s", self.name, self.model,
                 reply.seconds, reply.prompt_tokens, reply.completion_tokens, rate, reply.finish_reason,
                 ", answer taken from the model's thinking" if reply.answer_from == "thinking" else "",
                 "".join(f"; {n}" for n in reply.notes))
        return reply

    def _checked(self, reply: LLMReply, schema: Mapping[str, Any]) -> LLMReply:
        """``reply`` with the local check of its JSON against ``schema``; a warning when it fails."""
        ex = answer_json(reply.text)
        issues = ([f"$: {ex.error}"] if ex.data is None and ex.error else
                  schema_issues(ex.data, dict(schema)))
        if issues:
            why = ("it was cut off at the token limit" if reply.finish_reason == "length" else
                   f"{reply.constraint or 'the schema'} was sent; the server did not enforce it")
            log.warning("%s %s: the answer does not match the JSON schema it was asked for (%s): %s", self.name,
                        self.model, why, "; ".join(issues))
        return replace(reply, schema_checked=True, schema_issues=tuple(issues))

    def chat_json(self, messages: Sequence[Message], *, schema: Mapping[str, Any] | None = None,
                  timeout: float | None = None, max_tokens: int | None = None, strict: bool = False):
        """:meth:`chat`, then the JSON value of the answer: ``(data or None, why or None, reply)``.

        Transport failures raise (an :class:`LLMError`); an answer without usable JSON does not
        (``data`` is None and ``why`` says why).  A bare JSON list is accepted too.  With a
        ``schema`` the answer is checked against it locally (servers fail open): when it does not
        match, ``why`` names what is wrong (``"$.path: message"``) and ``data`` is still returned,
        for callers that keep the valid part of an answer (unknown object names dropped and
        counted); ``strict=True`` raises :class:`LLMSchemaError` instead.
        """
        reply = self.chat(messages, schema=schema, timeout=timeout, max_tokens=max_tokens)
        ex = answer_json(reply.text)
        why = ex.error
        if ex.data is not None and reply.schema_issues:
            why = "the answer does not match the schema: " + "; ".join(reply.schema_issues)
        if strict and reply.schema_issues:
            raise LLMSchemaError(why or "the answer does not match the schema", issues=reply.schema_issues,
                                 backend=self.name, url=self.url or "")
        return ex.data, why, reply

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

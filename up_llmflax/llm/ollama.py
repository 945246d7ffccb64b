"""Ollama's native REST API (``/api/chat``, ``/api/tags``, ``/api/version``).

Ollama cuts a prompt that is longer than the context window (``num_ctx``) without an error,
keeping only part of it, and reports the *kept* token count as ``prompt_eval_count``.  So the
backend (1) sends ``num_ctx`` explicitly, (2) refuses before sending a prompt whose estimated size
does not fit, and (3) after the answer compares ``prompt_eval_count`` with the smallest token count
the prompt can have: fewer tokens seen than that means the server dropped part of the prompt.
A small count far below the window is prompt caching, not truncation, and is not flagged.

Thinking models (Qwen 3, DeepSeek-R1, gpt-oss, ...) write into ``message.thinking`` and, with a
``format``, often leave ``message.content`` empty unless ``"think": false`` is sent.  The backend
sends ``think`` from its option of that name: ``False`` by default, ``True`` or a level (``"low"``,
``"medium"``, ``"high"``, for gpt-oss) to have the model think, ``None`` to send nothing (the
model's own default).  When the content is empty and the thinking is not, the answer is taken from
the thinking, and the reply says so (``answer_from="thinking"``, in every report's accounting).
A server that refuses ``think: false`` for a model without thinking gets the request again without it.
"""

from __future__ import annotations

import logging
import os
import time
from urllib.parse import urlsplit

from ..errors import LLMContextOverflow, LLMModelNotFound, LLMResponseError, LLMServerError, LLMTimeout
from .base import LLMBackend, LLMReply, Message, estimate_tokens, pick_answer
from .transport import request_json

log = logging.getLogger(__name__)

DEFAULT_HOST = "http://127.0.0.1:11434"
DEFAULT_MODEL = "gemma3:12b"
THINK_LEVELS = ("low", "medium", "high")


def ollama_url(value: str | None = None) -> str:
    """Normalise a host the way Ollama's clients do: ``OLLAMA_HOST`` when not given, default port
    11434.  Credentials (``user:pass@``, for an Ollama behind a proxy) are kept: they are sent as
    HTTP basic authentication, and stripped from everything recorded or shown."""
    raw = (value or os.environ.get("OLLAMA_HOST") or DEFAULT_HOST).strip().rstrip("/")
    if "://" not in raw:
        raw = "http://" + raw
    parts = urlsplit(raw)
    host = parts.hostname or "127.0.0.1"
    if host in ("0.0.0.0", "::"):
        host = "127.0.0.1"
    port = parts.port or (443 if parts.scheme == "https" else 11434)
    if ":" in host:
        host = f"[{host}]"
    auth = ""
    if parts.username is not None:
        auth = parts.username + (f":{parts.password}" if parts.password is not None else "") + "@"
    return f"{parts.scheme}://{auth}{host}:{port}{parts.path}"


def _truncated(seen: int, prompt_chars: int, num_ctx: int) -> bool:
    """Did the server cut the prompt?  See the module docstring.

    A cut prompt leaves a count at (about) a window size or half of one (``num_ctx/2 + 2`` is
    what Ollama keeps in some versions), and fewer tokens than the prompt can possibly have (no
    tokenizer packs more than ~8 characters of this text into one token).  Prompt caching also
    lowers the count, but to arbitrary values, so only counts near those marks are flagged.
    """
    least = prompt_chars // 8
    if seen >= least:
        return False
    windows = {num_ctx, *(2 ** k for k in range(11, 18))}
    marks = {m for w in windows for m in (w, w // 2 + 2)}
    return any(abs(seen - m) <= max(8, m // 100) for m in marks)


class OllamaBackend(LLMBackend):
    name = "ollama"

    def __init__(self, model: str | None = None, url: str | None = None, *, think: bool | str | None = False,
                 **options):
        if not (think is None or isinstance(think, bool) or think in THINK_LEVELS):
            raise ValueError(f"think must be true, false, null or one of {', '.join(THINK_LEVELS)}; got {think!r}")
        super().__init__(model or DEFAULT_MODEL, ollama_url(url), **options)
        self.think = think

    def payload(self, messages: list[Message], schema, max_tokens: int, temperature: float) -> dict:
        """The body of one ``/api/chat`` request (what the contract tests pin per server)."""
        payload = {
            "model": self.model, "messages": [m.to_json() for m in messages], "stream": False,
            "format": dict(schema) if schema else "json",
            "options": {"temperature": temperature, "seed": self.seed, "num_ctx": self.num_ctx,
                        "num_predict": max_tokens},
        }
        if self.think is not None:
            payload["think"] = self.think
        return payload

    def _chat(self, messages: list[Message], schema, timeout: float, max_tokens: int,
              temperature: float) -> LLMReply:
        prompt_chars = sum(len(m.content) for m in messages)
        estimate = estimate_tokens("".join(m.content for m in messages))
        if estimate + max_tokens > self.num_ctx:
            raise LLMContextOverflow(
                f"the prompt (about {estimate} tokens) plus the answer ({max_tokens} tokens) does not fit the "
                f"context window num_ctx={self.num_ctx}; raise num_ctx (the model must support it)",
                backend=self.name, url=self.url)
        t0 = time.monotonic()
        deadline = t0 + timeout
        notes: list[str] = []
        attempts = 0
        while True:
            payload = self.payload(messages, schema, max_tokens, temperature)
            left = deadline - time.monotonic()
            if left <= 0:
                raise LLMTimeout(f"chat: no answer within {timeout:.1f}s", backend=self.name, url=self.url)
            try:
                http = request_json("POST", self.endpoint + "/api/chat", payload=payload, timeout=left,
                                    retries=self.retries, backoff=self.backoff, backend=self.name, what="chat",
                                    not_found_hint=f"pull it first: ollama pull {self.model}")
            except LLMServerError as exc:
                attempts += 1
                if self.think is False and exc.status == 400 and "support thinking" in str(exc):
                    note = f"the server refused think=false for {self.model} ({exc}); sent again without think"
                    log.warning("%s", note)
                    notes.append(note)
                    self.think = None  # this model has no thinking to turn off: later calls do not send it
                    continue
                raise
            break
        data = http.data
        message = data.get("message") if isinstance(data, dict) else None
        if not isinstance(message, dict) or not (isinstance(message.get("content"), str)
                                                 or isinstance(message.get("thinking"), str)):
            raise LLMResponseError(f"chat: the answer has no message.content: {str(data)[:200]}",
                                   backend=self.name, url=self.url)
        text, answer_from, thinking = pick_answer(message.get("content"), message.get("thinking"))
        if answer_from == "thinking":
            note = ("message.content was empty: the answer was taken from message.thinking (think="
                    f"{'not sent' if 'think' not in payload else payload['think']})")
            log.info("%s %s: %s", self.name, self.model, note)
            notes.append(note)
        seen = data.get("prompt_eval_count")
        if isinstance(seen, int) and _truncated(seen, prompt_chars, self.num_ctx):
            raise LLMContextOverflow(
                f"the server read only {seen} prompt tokens of a prompt of at least {prompt_chars // 8} tokens: it truncated "
                f"the prompt to its context window; raise num_ctx (now {self.num_ctx})",
                backend=self.name, url=self.url)
        return LLMReply(text=text, backend=self.name, model=self.model,
                        seconds=time.monotonic() - t0 if attempts else http.seconds, prompt_tokens=seen, completion_tokens=data.get("eval_count"),
                        http_attempts=attempts + http.attempts, finish_reason=data.get("done_reason"), raw=data,
                        answer_from=answer_from, thinking=thinking,
                        constraint="format=schema" if schema else "format=json", notes=tuple(notes))

    def check(self, timeout: float = 5.0) -> str:
        version = request_json("GET", self.endpoint + "/api/version", timeout=timeout, retries=0,
                               backend=self.name, what="health check").data
        tags = request_json("GET", self.endpoint + "/api/tags", timeout=timeout, retries=0, backend=self.name,
                            what="model list").data
        names = [m.get("name", m.get("model", "")) for m in (tags.get("models") or []) if isinstance(m, dict)]
        wanted = self.model if ":" in self.model else self.model + ":latest"
        if self.model not in names and wanted not in names:
            raise LLMModelNotFound(f"model '{self.model}' is not pulled (have: {', '.join(names) or 'none'}); "
                                   f"run: ollama pull {self.model}", backend=self.name, url=self.url)
        return f"Ollama {version.get('version', '?') if isinstance(version, dict) else '?'}, model {self.model}"

    def describe(self) -> dict:
        return {**super().describe(), "think": self.think}

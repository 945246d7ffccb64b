"""Any OpenAI-compatible chat server: vLLM, llama.cpp's ``llama-server``, LM Studio,
llama-cpp-python's ``python -m llama_cpp.server``, ...

``POST /v1/chat/completions``, ``GET /v1/models`` as the health check.  The API key, when the
server needs one, comes from the environment variable named by ``api_key_env`` (default
``OPENAI_API_KEY``) and is never written to reports.  ``url`` is the server's base address, with
or without ``/v1``.

What constrains the answer is ``response_format``, chosen by ``json_mode``:

* ``"json_schema"`` (the default): ``{"type": "json_schema", "json_schema": {"name": "answer",
  "schema": S}}``, with the permissive ``S = {"type": "object"}`` when the caller has no schema.
  vLLM (which dropped ``guided_json`` for this), llama-server and LM Studio take it.
* ``"json_object"``: ``{"type": "json_object"}``, plus ``"schema": S`` when there is one (the
  spelling of llama-server and llama-cpp-python).  LM Studio refuses it (HTTP 400).
* ``"none"``: no ``response_format``; the prompt alone asks for JSON.

A server that refuses the mode (an HTTP 400, 422 or 500 whose message names ``response_format``,
``json_schema`` or ``json_object``: LM Studio's 400 for ``json_object``, llama-cpp-python's 500
for ``json_schema``) gets the same request once more in the next mode (``json_schema`` ->
``json_object`` -> ``none``; ``json_object`` -> ``json_schema`` -> ``none``), which is logged,
noted in the reply and kept for the backend's later calls.  Whatever was sent, the answer is
checked against the schema locally (:meth:`LLMBackend.chat`): servers fail open.

Reasoning models: the reply's ``message.reasoning`` (vLLM) or ``message.reasoning_content``
(llama-server, LM Studio, older vLLM) is kept as the reply's ``thinking``; when the content is
empty or null, the answer is taken from it (``answer_from="thinking"``).
"""

from __future__ import annotations

import logging
import os
import re
import time

from ..errors import LLMModelNotFound, LLMResponseError, LLMServerError, LLMTimeout
from .base import LLMBackend, LLMReply, Message, pick_answer
from .transport import request_json

log = logging.getLogger(__name__)

DEFAULT_URL = "http://127.0.0.1:8000/v1"
JSON_MODES = ("json_schema", "json_object", "none")
#: the modes tried after a refusal of each
FALLBACK = {"json_schema": ("json_object", "none"), "json_object": ("json_schema", "none"), "none": ()}
#: the schema sent in json_schema mode when the caller has none: any JSON object
ANY_OBJECT = {"type": "object"}
_REFUSAL = re.compile(r"response_format|json_schema|json_object", re.I)


def response_format(mode: str, schema) -> dict | None:
    """The ``response_format`` of ``mode`` for ``schema`` (None: the field is left out)."""
    if mode == "json_schema":
        return {"type": "json_schema", "json_schema": {"name": "answer", "schema": dict(schema) if schema
                                                       else dict(ANY_OBJECT)}}
    if mode == "json_object":
        return {"type": "json_object", **({"schema": dict(schema)} if schema else {})}
    if mode == "none":
        return None
    raise ValueError(f"json_mode must be one of {', '.join(JSON_MODES)}, got {mode!r}")


def refuses_format(status: int, message: str) -> bool:
    """Does an HTTP error say the server does not take the ``response_format`` sent?"""
    return status in (400, 422, 500) and bool(_REFUSAL.search(message))


class OpenAIBackend(LLMBackend):
    name = "openai"

    def __init__(self, model: str | None = None, url: str | None = None, *, api_key_env: str = "OPENAI_API_KEY",
                 json_mode: str = "json_schema", **options):
        if json_mode not in JSON_MODES:
            raise ValueError(f"json_mode must be one of {', '.join(JSON_MODES)}, got {json_mode!r}")
        base = (url or os.environ.get("OPENAI_BASE_URL") or DEFAULT_URL).rstrip("/")
        if "://" not in base:
            base = "http://" + base
        if not base.endswith("/v1"):
            base += "/v1"
        super().__init__(model, base, **options)
        self.api_key_env = api_key_env
        self.json_mode = json_mode    # as configured (recorded)
        self.json_mode_used = json_mode  # what the server takes, after a refusal

    def _headers(self) -> dict:
        key = os.environ.get(self.api_key_env)
        return {"Authorization": f"Bearer {key}"} if key else {}

    def payload(self, model: str, messages: list[Message], schema, max_tokens: int, temperature: float,
                mode: str | None = None) -> dict:
        """The body of one ``/chat/completions`` request (what the contract tests pin per server)."""
        payload = {"model": model, "messages": [m.to_json() for m in messages], "stream": False,
                   "temperature": temperature, "seed": self.seed, "max_tokens": max_tokens}
        fmt = response_format(mode or self.json_mode_used, schema)
        if fmt is not None:
            payload["response_format"] = fmt
        return payload

    def _chat(self, messages: list[Message], schema, timeout: float, max_tokens: int,
              temperature: float) -> LLMReply:
        t0 = time.monotonic()
        deadline = t0 + timeout
        model = self.model or self._only_model(timeout)
        mode = self.json_mode_used
        left_to_try = list(FALLBACK[mode])
        notes: list[str] = []
        refused = 0
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise LLMTimeout(f"chat completion: no answer within {timeout:.1f}s", backend=self.name, url=self.url)
            try:
                http = request_json("POST", self.endpoint + "/chat/completions",
                                    payload=self.payload(model, messages, schema, max_tokens, temperature, mode),
                                    timeout=left, retries=self.retries, backoff=self.backoff, headers=self._headers(),
                                    backend=self.name, what="chat completion",
                                    not_found_hint="list the served models with GET /v1/models",
                                    no_retry=refuses_format if mode != "none" else None)
            except LLMServerError as exc:
                if mode == "none" or not left_to_try or exc.status is None or not refuses_format(exc.status, str(exc)):
                    raise
                refused += 1
                nxt = left_to_try.pop(0)
                note = f"the server refused response_format {mode} (HTTP {exc.status}); sent {nxt} instead"
                log.warning("%s: %s", self.url, note + f": {exc}")
                notes.append(note)
                mode = self.json_mode_used = nxt
                continue
            break
        data = http.data
        try:
            choice = data["choices"][0]
            message = choice["message"]
            content = message.get("content")
            reasoning = message.get("reasoning") or message.get("reasoning_content")
            if not (isinstance(content, str) or content is None and isinstance(reasoning, str)):
                raise TypeError
        except (KeyError, IndexError, TypeError, AttributeError):
            raise LLMResponseError(f"chat completion: no choices[0].message.content in {str(data)[:200]}",
                                   backend=self.name, url=self.url) from None
        text, answer_from, thinking = pick_answer(content, reasoning)
        if answer_from == "thinking":
            note = "message.content was empty: the answer was taken from the model's reasoning"
            log.info("%s %s: %s", self.name, model, note)
            notes.append(note)
        usage = data.get("usage") or {}
        return LLMReply(text=text, backend=self.name, model=str(data.get("model", model)),
                        seconds=time.monotonic() - t0 if refused else http.seconds,
                        prompt_tokens=usage.get("prompt_tokens"), completion_tokens=usage.get("completion_tokens"),
                        http_attempts=refused + http.attempts, finish_reason=choice.get("finish_reason"), raw=data,
                        answer_from=answer_from, thinking=thinking,
                        constraint=_constraint(mode, schema), notes=tuple(notes))

    def _models(self, timeout: float) -> list[str]:
        data = request_json("GET", self.endpoint + "/models", timeout=timeout, retries=0, headers=self._headers(),
                            backend=self.name, what="model list").data
        return [m.get("id", "") for m in (data.get("data") or []) if isinstance(m, dict)] if isinstance(data, dict) else []

    def _only_model(self, timeout: float) -> str:
        names = self._models(min(timeout, 10.0))
        if len(names) != 1:
            raise LLMModelNotFound(f"no model given and the server serves {len(names)} ({', '.join(names) or 'none'});"
                                   " pass --model", backend=self.name, url=self.url)
        self.model = names[0]
        return self.model

    def check(self, timeout: float = 5.0) -> str:
        names = self._models(timeout)
        if self.model is None:
            return f"OpenAI-compatible server, models: {', '.join(names) or 'none'}"
        if self.model not in names:
            raise LLMModelNotFound(f"model '{self.model}' is not served (served: {', '.join(names) or 'none'})",
                                   backend=self.name, url=self.url)
        return f"OpenAI-compatible server, model {self.model}"

    def describe(self) -> dict:
        d = {**super().describe(), "json_mode": self.json_mode}
        if self.json_mode_used != self.json_mode:
            d["json_mode_used"] = self.json_mode_used
        return d


def _constraint(mode: str, schema) -> str:
    if mode == "json_schema":
        return "json_schema" if schema else "json_schema (any object)"
    if mode == "json_object":
        return "json_object+schema" if schema else "json_object"
    return "none"

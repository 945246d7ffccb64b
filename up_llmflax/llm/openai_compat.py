"""Any OpenAI-compatible chat server: vLLM, llama.cpp's ``llama-server``, LM Studio, ...

``POST /v1/chat/completions`` with ``response_format`` (a JSON schema when one is given, else
``json_object``), ``GET /v1/models`` as the health check.  The API key, when the server needs
one, comes from the environment variable named by ``api_key_env`` (default ``OPENAI_API_KEY``)
and is never written to reports.  ``url`` is the server's base address, with or without ``/v1``.
"""

from __future__ import annotations

import os

from ..errors import LLMModelNotFound, LLMResponseError
from .base import LLMBackend, LLMReply, Message
from .transport import request_json

DEFAULT_URL = "http://127.0.0.1:8000/v1"


class OpenAIBackend(LLMBackend):
    name = "openai"

    def __init__(self, model: str | None = None, url: str | None = None, *, api_key_env: str = "OPENAI_API_KEY",
                 **options):
        base = (url or os.environ.get("OPENAI_BASE_URL") or DEFAULT_URL).rstrip("/")
        if "://" not in base:
            base = "http://" + base
        if not base.endswith("/v1"):
            base += "/v1"
        super().__init__(model, base, **options)
        self.api_key_env = api_key_env

    def _headers(self) -> dict:
        key = os.environ.get(self.api_key_env)
        return {"Authorization": f"Bearer {key}"} if key else {}

    def _chat(self, messages: list[Message], schema, timeout: float, max_tokens: int,
              temperature: float) -> LLMReply:
        model = self.model or self._only_model(timeout)
        fmt = ({"type": "json_schema", "json_schema": {"name": "answer", "schema": dict(schema)}}
               if schema else {"type": "json_object"})
        payload = {"model": model, "messages": [m.to_json() for m in messages], "stream": False,
                   "temperature": temperature, "seed": self.seed, "max_tokens": max_tokens,
                   "response_format": fmt}
        http = request_json("POST", self.endpoint + "/chat/completions", payload=payload, timeout=timeout,
                            retries=self.retries, backoff=self.backoff, headers=self._headers(),
                            backend=self.name, what="chat completion",
                            not_found_hint="list the served models with GET /v1/models")
        data = http.data
        try:
            choice = data["choices"][0]
            text = choice["message"]["content"]
            if not isinstance(text, str):
                raise TypeError
        except (KeyError, IndexError, TypeError):
            raise LLMResponseError(f"chat completion: no choices[0].message.content in {str(data)[:200]}",
                                   backend=self.name, url=self.url) from None
        usage = data.get("usage") or {}
        return LLMReply(text=text, backend=self.name, model=str(data.get("model", model)), seconds=http.seconds,
                        prompt_tokens=usage.get("prompt_tokens"), completion_tokens=usage.get("completion_tokens"),
                        http_attempts=http.attempts, finish_reason=choice.get("finish_reason"), raw=data)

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

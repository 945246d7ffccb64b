"""A scripted LLM server for pytest-httpserver: speaks Ollama's and the OpenAI chat API.

``FakeLLM(httpserver, api="ollama", script=[...])`` answers chat calls in order from
``script``; each entry is the assistant's text, or a :class:`Fault` (HTTP status, delay, raw
body, content type).  ``script`` entries may also be callables ``(request_json) -> str`` to
answer by the prompt's content (e.g. by rule type).  Every request body is kept in
``requests`` so tests can check the prompts and correction turns sent.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass
from typing import Callable

from werkzeug.wrappers import Response


@dataclass
class Fault:
    status: int = 200
    delay: float = 0.0
    body: str | None = None
    content_type: str = "application/json"
    trickle: float = 0.0  # seconds between single bytes of the body


class FakeLLM:
    def __init__(self, httpserver, api: str = "ollama", script=None, models=("gemma3:12b",),
                 prompt_eval_count: Callable[[dict], int] | None = None):
        self.server, self.api = httpserver, api
        self.script = list(script or [])
        self.models = list(models)
        self.requests: list[dict] = []
        self.headers: list[dict] = []
        self.prompt_eval_count = prompt_eval_count
        self._lock = threading.Lock()
        self._busy = 0
        self.url = httpserver.url_for("").rstrip("/")
        if api == "ollama":
            httpserver.expect_request("/api/chat", method="POST").respond_with_handler(self._chat)
            httpserver.expect_request("/api/version").respond_with_json({"version": "0.12.0"})
            httpserver.expect_request("/api/tags").respond_with_handler(
                lambda r: Response(json.dumps({"models": [{"name": m} for m in self.models]}),
                                   content_type="application/json"))
        else:
            httpserver.expect_request("/v1/chat/completions", method="POST").respond_with_handler(self._chat)
            httpserver.expect_request("/v1/models").respond_with_handler(
                lambda r: Response(json.dumps({"object": "list", "data": [{"id": m} for m in self.models]}),
                                   content_type="application/json"))

    def _next(self, body: dict):
        with self._lock:
            self.requests.append(body)
            if not self.script:
                return Fault(500, body=json.dumps({"error": "script exhausted"}))
            entry = self.script.pop(0)
        return entry(body) if callable(entry) else entry

    def settle(self, limit: float = 10.0) -> None:
        """Wait until no handler is still sleeping (the server answers one request at a time, so a
        handler left sleeping would delay the next test's requests)."""
        end = time.monotonic() + limit
        while self._busy and time.monotonic() < end:
            time.sleep(0.05)

    def _chat(self, request) -> Response:
        with self._lock:
            self._busy += 1
        try:
            return self._answer(request)
        finally:
            with self._lock:
                self._busy -= 1

    def _answer(self, request) -> Response:
        body = json.loads(request.data or b"{}")
        self.headers.append(dict(request.headers))
        entry = self._next(body)
        fault = entry if isinstance(entry, Fault) else Fault()
        if fault.delay:
            time.sleep(fault.delay)
        if fault.body is not None:
            if fault.trickle:
                def gen():
                    for ch in fault.body:
                        time.sleep(fault.trickle)
                        yield ch.encode()
                return Response(gen(), status=fault.status, content_type=fault.content_type)
            return Response(fault.body, status=fault.status, content_type=fault.content_type)
        text = entry if isinstance(entry, str) else ""
        model = body.get("model", "?")
        if model not in self.models:
            msg = f"model '{model}' not found" if self.api == "ollama" else f"The model `{model}` does not exist."
            err = {"error": msg} if self.api == "ollama" else {"error": {"message": msg, "type": "NotFoundError"}}
            return Response(json.dumps(err), status=404, content_type="application/json")
        prompt_chars = sum(len(m.get("content", "")) for m in body.get("messages", []))
        if self.api == "ollama":
            count = self.prompt_eval_count(body) if self.prompt_eval_count else prompt_chars // 4
            data = {"model": model, "message": {"role": "assistant", "content": text}, "done": True,
                    "done_reason": "stop", "prompt_eval_count": count, "eval_count": max(1, len(text) // 4),
                    "total_duration": 1000}
        else:
            data = {"id": "x", "object": "chat.completion", "model": model,
                    "choices": [{"index": 0, "message": {"role": "assistant", "content": text}, "finish_reason": "stop"}],
                    "usage": {"prompt_tokens": prompt_chars // 4, "completion_tokens": max(1, len(text) // 4)}}
        return Response(json.dumps(data), status=fault.status, content_type="application/json")

    def by_kind(self, relaxation: list, complementary: list):
        """Script entries that answer by the rule type named in the opening prompt."""
        queues = {"relaxation": list(relaxation), "complementary": list(complementary)}

        def answer(body):
            opening = next(m["content"] for m in body["messages"] if m["role"] == "user")
            kind = "relaxation" if "RELAXATION RULES" in opening else "complementary"
            if not queues[kind]:
                return Fault(500, body=json.dumps({"error": f"no scripted {kind} answer left"}))
            entry = queues[kind].pop(0)
            return entry(body) if callable(entry) else entry

        self.script = [answer] * (len(relaxation) + len(complementary))
        return self

"""A scripted stand-in LLM server on loopback, speaking Ollama's and the OpenAI chat API.

Experiments use it where a real model would blur what is measured (the recovery budget designs
against a model of known latency), and the tests use it for the faults a real server will not
produce on demand.  It is a real HTTP server (``http.server`` in a thread on ``127.0.0.1``)::

    with StandInLLM("ollama", script=['{"objects": []}']) as server:
        backend = make_backend("ollama", model="gemma3:12b", url=server.url)

``script`` entries are answered in order: the assistant's text, a :class:`Fault` (HTTP status,
delay, raw body, content type, bytes trickled one by one), or a callable ``(request_json) -> entry``
that answers by the request's content.  When the script is exhausted, ``default`` answers (a
callable or a text), else a 500.  Every request body and its headers are kept in ``requests`` and
``headers``.  ``latency`` delays every chat answer.

Two server conventions can be switched on.  ``thinking_model=True`` answers as a thinking model
does: unless the request says ``"think": false``, the text goes to ``message.thinking`` (Ollama)
or ``message.reasoning`` (OpenAI API, content null) and the content is empty.
``refuse_formats={"json_object": Fault(400, body=...)}`` answers a request whose
``response_format.type`` is a key (``"none"``: no ``response_format``) with that fault instead,
without using up a script entry, as LM Studio refuses ``json_object`` and llama-cpp-python's server
``json_schema``.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Callable


@dataclass
class Fault:
    status: int = 200
    delay: float = 0.0
    body: str | None = None
    content_type: str = "application/json"
    trickle: float = 0.0  # seconds between single bytes of the body


class StandInLLM:
    def __init__(self, api: str = "ollama", script=None, models=("gemma3:12b",), *,
                 prompt_eval_count: Callable[[dict], int] | None = None, latency: float = 0.0, default=None,
                 thinking_model: bool = False, refuse_formats: dict[str, Fault] | None = None):
        if api not in ("ollama", "openai"):
            raise ValueError(f"api must be 'ollama' or 'openai', got {api!r}")
        self.api = api
        self.script = list(script or [])
        self.models = list(models)
        self.prompt_eval_count = prompt_eval_count
        self.latency = latency
        self.default = default
        self.thinking_model = thinking_model
        self.refuse_formats = dict(refuse_formats or {})
        self.requests: list[dict] = []
        self.headers: list[dict] = []
        self._lock = threading.Lock()
        self._busy = 0
        self._server = ThreadingHTTPServer(("127.0.0.1", 0), self._handler())
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True, name="standin-llm")
        self._thread.start()
        self.url = f"http://127.0.0.1:{self._server.server_address[1]}"

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        self._server.shutdown()
        self._server.server_close()

    def __enter__(self) -> StandInLLM:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def settle(self, limit: float = 10.0) -> None:
        """Wait until no handler is still sleeping or trickling (bounded by ``limit`` seconds)."""
        end = time.monotonic() + limit
        while self._busy and time.monotonic() < end:
            time.sleep(0.05)

    # ------------------------------------------------------------------ scripting
    def by_kind(self, relaxation: list, complementary: list) -> StandInLLM:
        """Script entries that answer by the rule type named in the opening prompt (rule generation)."""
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

    def _next(self, body: dict):
        with self._lock:
            self.requests.append(body)
            if self.script:
                entry = self.script.pop(0)
            elif self.default is not None:
                entry = self.default
            else:
                return Fault(500, body=json.dumps({"error": "script exhausted"}))
        return entry(body) if callable(entry) else entry

    # ------------------------------------------------------------------ answers
    def _reply(self, body: dict) -> tuple[int, str, str | bytes | None, float, Fault]:
        """(status, content type, body, delay, fault) for one chat request."""
        if self.api == "openai" and self.refuse_formats:
            fmt = body.get("response_format")
            kind = fmt.get("type", "?") if isinstance(fmt, dict) else "none"
            if kind in self.refuse_formats:
                with self._lock:
                    self.requests.append(body)
                refusal = self.refuse_formats[kind]
                return refusal.status, refusal.content_type, refusal.body or "", self.latency + refusal.delay, refusal
        entry = self._next(body)
        fault = entry if isinstance(entry, Fault) else Fault()
        delay = self.latency + fault.delay
        if fault.body is not None:
            return fault.status, fault.content_type, fault.body, delay, fault
        text = entry if isinstance(entry, str) else ""
        model = body.get("model", "?")
        if model not in self.models:
            msg = f"model '{model}' not found" if self.api == "ollama" else f"The model `{model}` does not exist."
            err = {"error": msg} if self.api == "ollama" else {"error": {"message": msg, "type": "NotFoundError"}}
            return 404, "application/json", json.dumps(err), delay, fault
        prompt_chars = sum(len(m.get("content", "")) for m in body.get("messages", []))
        thinks = self.thinking_model and body.get("think") is not False
        if self.api == "ollama":
            count = self.prompt_eval_count(body) if self.prompt_eval_count else prompt_chars // 4
            message = {"role": "assistant", "content": "", "thinking": text} if thinks else \
                {"role": "assistant", "content": text}
            data = {"model": model, "message": message, "done": True,
                    "done_reason": "stop", "prompt_eval_count": count, "eval_count": max(1, len(text) // 4),
                    "total_duration": 1000}
        else:
            message = {"role": "assistant", "content": None, "reasoning": text} if thinks else \
                {"role": "assistant", "content": text}
            data = {"id": "x", "object": "chat.completion", "model": model,
                    "choices": [{"index": 0, "message": message, "finish_reason": "stop"}],
                    "usage": {"prompt_tokens": prompt_chars // 4, "completion_tokens": max(1, len(text) // 4)}}
        return fault.status, "application/json", json.dumps(data), delay, fault

    def _get(self, path: str) -> tuple[int, Any]:
        if self.api == "ollama" and path == "/api/version":
            return 200, {"version": "0.12.0"}
        if self.api == "ollama" and path == "/api/tags":
            return 200, {"models": [{"name": m} for m in self.models]}
        if self.api == "openai" and path == "/v1/models":
            return 200, {"object": "list", "data": [{"id": m} for m in self.models]}
        return 404, {"error": f"no route {path}"}

    def _handler(self):
        server = self
        chat_path = "/api/chat" if self.api == "ollama" else "/v1/chat/completions"

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args):  # keep test and benchmark output readable
                pass

            def _send(self, status: int, ctype: str, payload: str | bytes, trickle: float = 0.0) -> None:
                data = payload.encode() if isinstance(payload, str) else payload
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", ctype)
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    if trickle:
                        for i in range(len(data)):
                            time.sleep(trickle)
                            self.wfile.write(data[i:i + 1])
                            self.wfile.flush()
                    else:
                        self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up at its deadline

            def do_GET(self):
                status, data = server._get(self.path.split("?")[0])
                self._send(status, "application/json", json.dumps(data))

            def do_POST(self):
                length = int(self.headers.get("Content-Length", 0) or 0)
                raw = self.rfile.read(length) if length else b""
                if self.path.split("?")[0] != chat_path:
                    return self._send(404, "application/json", json.dumps({"error": f"no route {self.path}"}))
                with server._lock:
                    server._busy += 1
                try:
                    body = json.loads(raw or b"{}")
                    server.headers.append(dict(self.headers.items()))
                    status, ctype, payload, delay, fault = server._reply(body)
                    if delay:
                        time.sleep(delay)
                    self._send(status, ctype, payload or "", fault.trickle)
                finally:
                    with server._lock:
                        server._busy -= 1

        return Handler

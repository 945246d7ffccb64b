"""The one place where HTTP happens: JSON over ``requests`` with a hard deadline.

Every backend call goes through :func:`request_json`, which

* bounds the *whole* call by ``timeout`` seconds (``requests``' own timeout only bounds each
  socket read, so a server that trickles bytes could hold a call forever; the body is read in
  chunks against a deadline instead);
* retries connection failures and 5xx answers only, at most ``retries`` times, with exponential
  backoff, never past the deadline (a read timeout is not retried: a hanging server would
  otherwise cost the timeout several times over; nor is a 5xx that ``no_retry`` recognises as a
  refusal of the request itself, such as a server that answers 500 to a ``response_format`` it
  does not know);
* maps every failure to an :class:`~rulegen.errors.LLMError` subclass with the server's own
  message (``{"error": "..."}`` as Ollama writes it, ``{"error": {"message": ...}}`` as
  OpenAI-compatible servers do);
* refuses a streamed answer (NDJSON or server-sent events) and a body that is not one JSON
  document, saying which.
"""

from __future__ import annotations

import json
import logging
import re
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping
from urllib.parse import urlsplit, urlunsplit

import requests

from ..errors import (LLMContextOverflow, LLMError, LLMModelNotFound, LLMResponseError, LLMServerError, LLMTimeout,
                      LLMUnavailable)

log = logging.getLogger(__name__)

_CONTEXT_WORDS = re.compile(r"context (length|window|size)|too many tokens|maximum context|exceeds? the", re.I)
MAX_BODY_BYTES = 32 * 1024 * 1024
CONNECT_TIMEOUT = 5.0


def public_url(url: str | None) -> str:
    """``url`` without its credentials (``http://user:pass@host`` -> ``http://***@host``): what is
    recorded in artifacts and reports and shown in messages."""
    if not url:
        return url or ""
    parts = urlsplit(url)
    if parts.username is None and parts.password is None:
        return url
    host = parts.hostname or ""
    if ":" in host:
        host = f"[{host}]"
    netloc = "***@" + host + (f":{parts.port}" if parts.port else "")
    return urlunsplit((parts.scheme, netloc, parts.path, parts.query, parts.fragment))


_BEARER = re.compile(r"(Bearer|Basic)\s+[A-Za-z0-9._~+/=\-]+", re.I)


def redact(text: str, secrets=()) -> str:
    """``text`` with authorization tokens and the given secrets blanked out (servers echo headers)."""
    text = _BEARER.sub(lambda m: m.group(1) + " ***", text)
    for secret in secrets:
        if secret and len(secret) >= 4:
            text = text.replace(secret, "***")
    return text


@dataclass(frozen=True)
class HTTPReply:
    data: Any
    status: int
    seconds: float
    attempts: int


def server_message(body: bytes | str) -> str:
    """The error text a server put in its body, or the body's start."""
    text = body.decode("utf-8", "replace") if isinstance(body, bytes) else body
    try:
        data = json.loads(text)
    except ValueError:
        return text.strip()[:300] or "(empty body)"
    if isinstance(data, dict):
        err = data.get("error", data.get("detail", data.get("message")))
        if isinstance(err, dict):
            err = err.get("message", err)
        if err is not None:
            return str(err)[:500]
    return text.strip()[:300]


def _read_body(resp: requests.Response, deadline: float, what: str, backend: str, url: str) -> bytes:
    """The whole body, or :class:`LLMTimeout` at the deadline.

    A timer shuts the socket down at the deadline: a blocked read then returns at once, however
    slowly the server trickles bytes (a per-read timeout alone would never fire).
    """
    cut = threading.Event()

    def shutdown():
        cut.set()
        try:
            resp.raw.shutdown()
        except Exception:  # noqa: BLE001 - older urllib3 without shutdown(): fall back to close
            resp.close()

    timer = threading.Timer(max(0.0, deadline - time.monotonic()), shutdown)
    timer.daemon = True
    timer.start()
    chunks, size = [], 0
    try:
        for chunk in resp.iter_content(chunk_size=65536):
            chunks.append(chunk)
            size += len(chunk)
            if size > MAX_BODY_BYTES:
                raise LLMResponseError(f"{what}: answer larger than {MAX_BODY_BYTES // 2**20} MiB; refusing it",
                                       backend=backend, url=url)
    except requests.exceptions.RequestException:
        if not cut.is_set() and time.monotonic() < deadline:
            raise
    finally:
        timer.cancel()
    if cut.is_set() or time.monotonic() > deadline:
        raise LLMTimeout(f"{what}: the server was still sending its answer when the time limit ran out",
                         backend=backend, url=url)
    return b"".join(chunks)


def _parse(body: bytes, content_type: str, what: str, backend: str, url: str) -> Any:
    ctype = content_type.split(";")[0].strip().lower()
    if ctype in ("application/x-ndjson", "text/event-stream"):
        raise LLMResponseError(f"{what}: the server streamed its answer ({ctype}) although a single JSON "
                               "reply was requested (stream: false)", backend=backend, url=url)
    text = body.decode("utf-8", "replace").strip()
    if not text:
        raise LLMResponseError(f"{what}: empty answer (HTTP 200 with no body)", backend=backend, url=url)
    try:
        return json.loads(text)
    except ValueError:
        lines = [ln for ln in text.splitlines() if ln.strip()]
        if text.startswith("data:") or len(lines) > 1 and all(ln.lstrip().startswith("{") for ln in lines[:3]):
            raise LLMResponseError(f"{what}: the server streamed its answer ({len(lines)} JSON lines) although "
                                   "a single JSON reply was requested", backend=backend, url=url) from None
        raise LLMResponseError(f"{what}: the answer is not JSON (content type {ctype or 'none'}): "
                               f"{text[:200]!r}", backend=backend, url=url) from None


def request_json(method: str, url: str, *, payload: Mapping[str, Any] | None = None, timeout: float,
                 retries: int = 2, backoff: float = 0.5, headers: Mapping[str, str] | None = None,
                 backend: str = "", what: str = "request", session: requests.Session | None = None,
                 not_found_hint: str = "", no_retry: Callable[[int, str], bool] | None = None) -> HTTPReply:
    """``method url`` with a JSON body; the decoded JSON answer.  See the module docstring.

    Credentials in ``url`` (``user:pass@``) go to the server as HTTP basic authentication and
    never into a message; tokens of ``headers`` are blanked out of anything a server echoes."""
    shown = public_url(url)
    secrets = [v.split(" ", 1)[-1] for v in (headers or {}).values()]
    secrets += [x for x in (urlsplit(url).password,) if x]
    try:
        return _request(method, url, shown, secrets, payload=payload, timeout=timeout, retries=retries,
                        backoff=backoff, headers=headers, backend=backend, what=what, session=session,
                        not_found_hint=not_found_hint, no_retry=no_retry)
    except LLMError as exc:
        message = redact(str(exc), secrets)
        if message != str(exc):
            exc.args = (message,)
        raise


def _request(method: str, url: str, shown: str, secrets, *, payload, timeout: float, retries: int, backoff: float,
             headers, backend: str, what: str, session, not_found_hint: str, no_retry=None) -> HTTPReply:
    start = time.monotonic()
    deadline = start + timeout
    http = session or requests
    attempt = 0
    while True:
        attempt += 1
        left = deadline - time.monotonic()
        if left <= 0:
            raise LLMTimeout(f"{what}: no answer within {timeout:.1f}s", backend=backend, url=shown)
        try:
            with http.request(method, url, json=payload, headers=dict(headers or {}), stream=True,
                              timeout=(min(CONNECT_TIMEOUT, left), left)) as resp:
                if resp.status_code >= 500:
                    msg = server_message(_read_body(resp, deadline, what, backend, shown))
                    if no_retry is not None and no_retry(resp.status_code, msg):
                        raise LLMServerError(f"{what}: HTTP {resp.status_code}: {msg}", backend=backend, url=shown,
                                             status=resp.status_code)
                    raise _Retryable(resp.status_code, msg)
                if resp.status_code >= 400:
                    msg = server_message(_read_body(resp, deadline, what, backend, shown))
                    cls = LLMModelNotFound if resp.status_code == 404 else LLMServerError
                    if resp.status_code in (400, 413) and _CONTEXT_WORDS.search(msg):
                        cls = LLMContextOverflow
                    hint = f" ({not_found_hint})" if resp.status_code == 404 and not_found_hint else ""
                    raise cls(f"{what}: HTTP {resp.status_code}: {msg}{hint}", backend=backend, url=shown,
                              status=resp.status_code)
                body = _read_body(resp, deadline, what, backend, shown)
                data = _parse(body, resp.headers.get("Content-Type", ""), what, backend, shown)
                return HTTPReply(data, resp.status_code, time.monotonic() - start, attempt)
        except _Retryable as exc:
            failure: Exception = LLMServerError(f"{what}: HTTP {exc.status}: {exc.message}", backend=backend,
                                                url=shown, status=exc.status)
        except requests.exceptions.ReadTimeout:
            raise LLMTimeout(f"{what}: no answer within {timeout:.1f}s", backend=backend, url=shown) from None
        except requests.exceptions.ConnectionError as exc:
            failure = LLMUnavailable(f"{what}: cannot connect ({_reason(exc)})", backend=backend, url=shown)
        except requests.exceptions.RequestException as exc:
            raise LLMServerError(f"{what}: {exc}", backend=backend, url=shown) from exc
        if attempt > retries:
            raise failure
        pause = backoff * 2 ** (attempt - 1)
        if time.monotonic() + pause >= deadline:
            raise failure
        log.info("%s: %s; retry %d of %d in %.1fs", what, failure, attempt, retries, pause)
        time.sleep(pause)


class _Retryable(Exception):
    def __init__(self, status: int, message: str):
        self.status, self.message = status, message


def _reason(exc: Exception) -> str:
    text = str(exc)
    for marker in ("Connection refused", "Name or service not known", "No route to host",
                   "Connection reset", "Remote end closed", "Failed to resolve", "timed out"):
        if marker.lower() in text.lower():
            return marker.lower()
    return text[:200]

"""LLM backends against a real HTTP server on loopback (pytest-llm_server): success, accounting,
and every failure a user meets — down, 5xx, 404 model, hang, trickle, stream, non-JSON,
truncation — each a clear error within the time limit, never a hang."""

from __future__ import annotations

import json
import socket
import time

import pytest

from up_llmflax.bench.standin_llm import Fault
from up_llmflax.errors import (LLMContextOverflow, LLMError, LLMModelNotFound, LLMResponseError, LLMServerError,
                            LLMTimeout, LLMUnavailable, RuleGenError, ConfigError, LLMFlaxError)
from up_llmflax.llm import Message, make_backend
from up_llmflax.llm.ollama import ollama_url

MSGS = [Message("system", "answer in JSON"), Message("user", "give {}")]


def closed_port_url() -> str:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return f"http://127.0.0.1:{port}"


# ----------------------------------------------------------------------------- Ollama
def test_ollama_chat_sends_native_request_and_records_accounting(llm_server):
    fake = llm_server("ollama", ['{"a": 1}'])
    b = make_backend("ollama", model="gemma3:12b", url=fake.url, temperature=0.0, seed=7, num_ctx=4096)
    schema = {"type": "object"}
    reply = b.chat(MSGS, schema=schema)
    assert reply.text == '{"a": 1}'
    body = fake.requests[0]
    assert body["stream"] is False and body["format"] == schema and body["model"] == "gemma3:12b"
    assert body["options"]["seed"] == 7 and body["options"]["num_ctx"] == 4096 and body["options"]["temperature"] == 0
    assert body["messages"][0] == {"role": "system", "content": "answer in JSON"}
    assert reply.prompt_tokens and reply.completion_tokens and reply.seconds >= 0 and reply.http_attempts == 1
    assert b.calls[-1]["ok"] is True


def test_ollama_without_schema_asks_for_json(llm_server):
    fake = llm_server("ollama", ['{}'])
    make_backend("ollama", model="gemma3:12b", url=fake.url).chat(MSGS)
    assert fake.requests[0]["format"] == "json"


def test_ollama_health_check_and_missing_model(llm_server):
    fake = llm_server("ollama", [], models=("qwen2.5:14b",))
    assert "qwen2.5:14b" in make_backend("ollama", model="qwen2.5:14b", url=fake.url).check()
    with pytest.raises(LLMModelNotFound, match=r"ollama pull gemma3:12b"):
        make_backend("ollama", model="gemma3:12b", url=fake.url).check()


def test_ollama_404_for_missing_model_names_it_and_the_fix(llm_server):
    fake = llm_server("ollama", ['{}'], models=("other",))
    with pytest.raises(LLMModelNotFound) as err:
        make_backend("ollama", model="gemma3:12b", url=fake.url).chat(MSGS)
    assert "model 'gemma3:12b' not found" in str(err.value) and "ollama pull gemma3:12b" in str(err.value)
    assert err.value.status == 404


def test_ollama_host_normalisation(monkeypatch):
    monkeypatch.setenv("OLLAMA_HOST", "0.0.0.0:9999")
    assert ollama_url() == "http://127.0.0.1:9999"
    monkeypatch.delenv("OLLAMA_HOST")
    assert ollama_url() == "http://127.0.0.1:11434"
    assert ollama_url("gpu-box") == "http://gpu-box:11434"
    assert ollama_url("https://llm.example.org/") == "https://llm.example.org:443"


def test_ollama_truncated_prompt_is_detected(llm_server):
    # Ollama keeps about half the window of an over-long prompt and reports the kept count
    # (here the server runs a 4096-token window although 8192 was asked for)
    fake = llm_server("ollama", ['{}'], prompt_eval_count=lambda body: 4096 // 2 + 2)
    b = make_backend("ollama", model="gemma3:12b", url=fake.url, num_ctx=8192, max_tokens=64)
    long = [Message("user", "(define (domain d) " + "xy " * 8000 + ")")]
    with pytest.raises(LLMContextOverflow, match="truncated the prompt"):
        b.chat(long)


def test_server_refusing_an_overlong_prompt_is_a_context_error(llm_server):
    body = json.dumps({"error": "the input length exceeds the context length (4096)"})
    fake = llm_server("ollama", [Fault(400, body=body)])
    with pytest.raises(LLMContextOverflow, match="exceeds the context length"):
        make_backend("ollama", model="gemma3:12b", url=fake.url).chat(MSGS)


def test_prompt_that_cannot_fit_is_refused_before_sending(llm_server):
    fake = llm_server("ollama", ['{}'])
    b = make_backend("ollama", model="gemma3:12b", url=fake.url, num_ctx=1024, max_tokens=256)
    with pytest.raises(LLMContextOverflow, match="num_ctx=1024"):
        b.chat([Message("user", "word " * 4000)])
    assert fake.requests == []


def test_prompt_caching_is_not_mistaken_for_truncation(llm_server):
    fake = llm_server("ollama", ['{}'], prompt_eval_count=lambda body: 3)
    b = make_backend("ollama", model="gemma3:12b", url=fake.url, num_ctx=8192)
    assert b.chat([Message("user", "y " * 3000)]).prompt_tokens == 3


# ----------------------------------------------------------------------------- failures (both APIs)
@pytest.mark.parametrize("api", ["ollama", "openai"])
def test_server_down_is_unavailable_after_bounded_retries(api):
    url = closed_port_url()
    b = make_backend(api, model="m", url=url, retries=2, backoff=0.05, timeout=5)
    t0 = time.monotonic()
    with pytest.raises(LLMUnavailable, match="cannot connect") as err:
        b.chat(MSGS)
    assert time.monotonic() - t0 < 3
    assert url.split("//")[1] in str(err.value)


@pytest.mark.parametrize("api", ["ollama", "openai"])
def test_5xx_is_retried_then_succeeds(llm_server, api):
    err = json.dumps({"error": "loading model"})
    fake = llm_server(api, [Fault(503, body=err), Fault(502, body=err), '{"ok": true}'], models=("m",))
    reply = make_backend(api, model="m", url=fake.url, retries=2, backoff=0.01).chat(MSGS)
    assert reply.text == '{"ok": true}' and reply.http_attempts == 3


@pytest.mark.parametrize("api", ["ollama", "openai"])
def test_persistent_5xx_carries_the_server_message(llm_server, api):
    body = json.dumps({"error": {"message": "CUDA out of memory"}} if api == "openai" else {"error": "CUDA out of memory"})
    fake = llm_server(api, [Fault(500, body=body)] * 3, models=("m",))
    with pytest.raises(LLMServerError, match="HTTP 500: CUDA out of memory") as err:
        make_backend(api, model="m", url=fake.url, retries=2, backoff=0.01).chat(MSGS)
    assert len(fake.requests) == 3 and err.value.status == 500


def test_4xx_is_not_retried(llm_server):
    fake = llm_server("ollama", [Fault(400, body=json.dumps({"error": "invalid format schema"}))])
    with pytest.raises(LLMServerError, match="HTTP 400: invalid format schema"):
        make_backend("ollama", model="gemma3:12b", url=fake.url, retries=3, backoff=0.01).chat(MSGS)
    assert len(fake.requests) == 1


@pytest.mark.parametrize("api", ["ollama", "openai"])
def test_hanging_server_times_out_without_retry(llm_server, api):
    fake = llm_server(api, [Fault(delay=2.0, body="{}")], models=("m",))
    t0 = time.monotonic()
    with pytest.raises(LLMTimeout, match="within 0.5s"):
        make_backend(api, model="m", url=fake.url, timeout=0.5, retries=3).chat(MSGS)
    assert time.monotonic() - t0 < 1.5
    fake.settle()
    assert len(fake.requests) == 1


def test_trickling_server_is_cut_at_the_deadline(llm_server):
    body = json.dumps({"message": {"role": "assistant", "content": "{}"}, "done": True})
    fake = llm_server("ollama", [Fault(body=body, trickle=0.1)])
    t0 = time.monotonic()
    with pytest.raises(LLMTimeout, match="still sending"):
        make_backend("ollama", model="gemma3:12b", url=fake.url, timeout=1.0).chat(MSGS)
    assert time.monotonic() - t0 < 2.0
    fake.settle()


def test_call_timeout_is_capped_by_the_callers_limit(llm_server):
    fake = llm_server("ollama", [Fault(delay=1.5, body="{}")])
    t0 = time.monotonic()
    with pytest.raises(LLMTimeout):
        make_backend("ollama", model="gemma3:12b", url=fake.url, timeout=60).chat(MSGS, timeout=0.3)
    assert time.monotonic() - t0 < 1.2
    fake.settle()


@pytest.mark.parametrize("ctype,body,match", [
    ("application/x-ndjson", '{"message":{"content":"{"}}\n{"message":{"content":"}"}}\n', "streamed"),
    ("application/json", '{"message":{"content":"{"}}\n{"message":{"content":"}"}}\n', "streamed"),
    ("text/event-stream", 'data: {"choices": []}\n\n', "streamed"),
    ("text/html", "<html><body>502 Bad Gateway</body></html>", "not JSON"),
    ("application/json", "", "empty answer"),
    ("application/json", '{"done": true}', "no message.content"),
])
def test_malformed_replies_are_clear_errors(llm_server, ctype, body, match):
    fake = llm_server("ollama", [Fault(body=body, content_type=ctype)])
    with pytest.raises(LLMResponseError, match=match):
        make_backend("ollama", model="gemma3:12b", url=fake.url).chat(MSGS)


def test_empty_model_answer_is_an_error(llm_server):
    fake = llm_server("ollama", ["   "])
    with pytest.raises(LLMResponseError, match="empty answer"):
        make_backend("ollama", model="gemma3:12b", url=fake.url).chat(MSGS)


# ----------------------------------------------------------------------------- OpenAI-compatible
def test_openai_chat_with_schema_key_and_usage(llm_server, monkeypatch):
    monkeypatch.setenv("MY_KEY", "sk-test")
    fake = llm_server("openai", ['{"x": 1}'], models=("qwen",))
    b = make_backend("openai", model="qwen", url=fake.url, api_key_env="MY_KEY", max_tokens=99)
    reply = b.chat(MSGS, schema={"type": "object"})
    body = fake.requests[0]
    assert body["response_format"]["type"] == "json_schema" and body["max_tokens"] == 99 and body["stream"] is False
    assert fake.headers[0]["Authorization"] == "Bearer sk-test"
    assert reply.prompt_tokens and reply.completion_tokens and reply.finish_reason == "stop"
    assert "sk-test" not in json.dumps(b.describe())
    assert b.url.endswith("/v1")


def test_openai_without_model_uses_the_only_served_one(llm_server):
    fake = llm_server("openai", ['{}'], models=("only-one",))
    b = make_backend("openai", url=fake.url + "/v1")
    b.chat(MSGS)
    assert fake.requests[0]["model"] == "only-one" and b.model == "only-one"


def test_openai_missing_model(llm_server):
    fake = llm_server("openai", ['{}'], models=("a", "b"))
    with pytest.raises(LLMModelNotFound, match="served: a, b"):
        make_backend("openai", model="c", url=fake.url).check()
    with pytest.raises(LLMModelNotFound, match="does not exist"):
        make_backend("openai", model="c", url=fake.url).chat(MSGS)


def test_unknown_backend_and_bad_option():
    with pytest.raises(ConfigError, match="choose one of: ollama, openai, llama-cpp"):
        make_backend("gpt5")
    with pytest.raises(ConfigError, match="bad option"):
        make_backend("ollama", colour="red")
    with pytest.raises(ConfigError):
        make_backend("ollama", timeout=0)
    # raised at planning time too (Stages 2 and 3): under the one root, not under rule generation's
    assert issubclass(LLMError, LLMFlaxError) and not issubclass(LLMError, RuleGenError)

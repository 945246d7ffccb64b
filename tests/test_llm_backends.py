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


# ----------------------------------------------------------------------------- thinking models (Ollama)
def test_ollama_sends_think_false_by_default_so_a_thinking_model_answers_in_content(llm_server):
    fake = llm_server("ollama", ['{"a": 1}'], thinking_model=True)
    b = make_backend("ollama", model="gemma3:12b", url=fake.url)
    reply = b.chat(MSGS)
    assert fake.requests[0]["think"] is False
    assert reply.text == '{"a": 1}' and reply.answer_from == "content" and reply.thinking is None
    assert b.calls[-1]["answer_from"] == "content" and b.describe()["think"] is False


@pytest.mark.parametrize("think", [None, True])
def test_ollama_reads_thinking_when_the_content_is_empty_and_says_so(llm_server, think):
    fake = llm_server("ollama", ['{"a": 1}'], thinking_model=True)
    b = make_backend("ollama", model="gemma3:12b", url=fake.url, think=think)
    reply = b.chat(MSGS, schema={"type": "object"})
    sent = fake.requests[0]
    assert ("think" not in sent) if think is None else (sent["think"] is True)
    assert reply.text == '{"a": 1}' and reply.answer_from == "thinking" and reply.thinking == '{"a": 1}'
    acc = b.calls[-1]
    assert acc["answer_from"] == "thinking" and acc["thinking_chars"] == 8
    assert any("taken from message.thinking" in n for n in acc["notes"])


def test_ollama_keeps_content_and_records_the_thinking_beside_it(llm_server):
    body = json.dumps({"model": "qwen3:8b", "message": {"role": "assistant", "content": '{"a": 2}',
                                                        "thinking": "The user wants a."},
                       "done": True, "done_reason": "stop", "prompt_eval_count": 9, "eval_count": 30})
    fake = llm_server("ollama", [Fault(body=body)])
    reply = make_backend("ollama", model="qwen3:8b", url=fake.url, think=True).chat(MSGS)
    assert reply.text == '{"a": 2}' and reply.answer_from == "content" and reply.thinking == "The user wants a."


def test_ollama_model_without_thinking_refusing_think_false_is_asked_again_without_it(llm_server):
    refusal = Fault(400, body=json.dumps({"error": '"gemma3:12b" does not support thinking'}))
    fake = llm_server("ollama", [refusal, '{"a": 1}', '{"b": 2}'])
    b = make_backend("ollama", model="gemma3:12b", url=fake.url)
    reply = b.chat(MSGS)
    assert [r.get("think", "absent") for r in fake.requests] == [False, "absent"]
    assert reply.text == '{"a": 1}' and reply.http_attempts == 2 and "refused think=false" in reply.notes[0]
    b.chat(MSGS)  # remembered: the next call does not send think at all
    assert "think" not in fake.requests[2]


def test_ollama_think_true_refused_is_an_error_not_silently_dropped(llm_server):
    fake = llm_server("ollama", [Fault(400, body=json.dumps({"error": '"gemma3:12b" does not support thinking'}))])
    with pytest.raises(LLMServerError, match="does not support thinking"):
        make_backend("ollama", model="gemma3:12b", url=fake.url, think=True).chat(MSGS)
    assert len(fake.requests) == 1


def test_think_option_is_checked_and_reaches_the_backend_through_the_llm_dict():
    from up_llmflax.planner import LLMFlaxPlanner

    with pytest.raises(ConfigError, match="think must be"):
        make_backend("ollama", think="yes")
    assert make_backend("ollama", think="high").think == "high"
    planner = LLMFlaxPlanner(scorer="uniform", llm={"backend": "ollama", "think": None})
    assert planner.backend().think is None
    planner = LLMFlaxPlanner(scorer="uniform", llm={"backend": "openai", "json_mode": "none"})
    assert planner.backend().json_mode == "none"


# ----------------------------------------------------------------------------- servers fail open
SCHEMA = {"type": "object", "required": ["objects"],
          "properties": {"objects": {"type": "array", "items": {"type": "string"}, "maxItems": 2}}}


@pytest.mark.parametrize("api", ["ollama", "openai"])
def test_a_server_that_ignores_the_schema_is_caught_locally(llm_server, api, caplog):
    # the stand-in, like a server that fails open, answers 200 whatever schema it was sent
    fake = llm_server(api, ['{"objects": "o1", "extra": 1}'], models=("m",))
    b = make_backend(api, model="m", url=fake.url)
    with caplog.at_level("WARNING", logger="up_llmflax.llm.base"):
        reply = b.chat(MSGS, schema=SCHEMA)
    assert reply.schema_issues == ("$.objects: 'o1' is not of type 'array'",)
    assert b.calls[-1]["schema_ok"] is False and b.calls[-1]["schema_issues"] == list(reply.schema_issues)
    assert "does not match the JSON schema" in caplog.text and "did not enforce it" in caplog.text


def test_chat_json_names_the_violation_and_strict_raises(llm_server):
    from up_llmflax.llm import LLMSchemaError

    fake = llm_server("openai", ['{"objects": ["a", "b", 3]}'] * 2, models=("m",))
    b = make_backend("openai", model="m", url=fake.url)
    data, why, reply = b.chat_json(MSGS, schema=SCHEMA)
    assert data == {"objects": ["a", "b", 3]}  # kept for callers that keep the valid part (names dropped, counted)
    assert why.startswith("the answer does not match the schema: ")
    assert "$.objects: ['a', 'b', 3] is too long" in why and "$.objects[2]: 3 is not of type 'string'" in why
    with pytest.raises(LLMSchemaError, match=r"\$\.objects\[2\]: 3 is not of type 'string'") as err:
        b.chat_json(MSGS, schema=SCHEMA, strict=True)
    assert isinstance(err.value, LLMResponseError) and len(err.value.issues) == 2


def test_an_answer_that_matches_is_marked_ok_and_no_schema_means_no_check(llm_server):
    fake = llm_server("ollama", ['{"objects": ["o1"]}', "{}"])
    b = make_backend("ollama", model="gemma3:12b", url=fake.url)
    assert b.chat(MSGS, schema=SCHEMA).schema_issues == () and b.calls[-1]["schema_ok"] is True
    reply = b.chat(MSGS)
    assert not reply.schema_checked and "schema_ok" not in b.calls[-1]


def test_schema_violations_reach_rule_generation_as_format_errors(llm_server):
    """Stage 1's own validation is the schema's local check: a fail-open server's violating answer
    becomes the correction turn's error list, never an accepted rule."""
    from conftest import MAZE_DOMAIN
    from rulegen.generate import generate_rules
    from up_llmflax.errors import GenerationFailed

    bad = json.dumps({"rule0": {"precond": {"islight": ["x0"]}, "pre_compute": {}, "delete_objects": [0],
                                "delete_effects": {}, "add_effects": {}}})
    fake = llm_server("ollama").by_kind([bad, bad], [])
    b = make_backend("ollama", model="gemma3:12b", url=fake.url)
    with pytest.raises(GenerationFailed) as err:
        generate_rules(MAZE_DOMAIN, b, attempts=2, kinds=("relaxation",))
    attempts = err.value.report.kinds["relaxation"].attempts
    assert [a.counts["format_ok"] for a in attempts] == [False, False]
    assert all(a.llm["schema_ok"] is False for a in attempts)
    assert any("'x0' is not of type 'integer'" in i for i in attempts[0].llm["schema_issues"])
    correction = fake.requests[1]["messages"][-1]["content"]
    assert "x0" in correction


# ----------------------------------------------------------------------------- response_format (OpenAI API)
LMSTUDIO_REFUSAL = Fault(400, body=json.dumps({"error": "'response_format.type' must be 'json_schema' or 'text'"}))
LLAMA_CPP_PYTHON_REFUSAL = Fault(500, body=json.dumps({"error": {
    "message": "1 validation error:\n  {'type': 'literal_error', 'loc': ('body', 'response_format', 'type'), "
               "'msg': \"Input should be 'text' or 'json_object'\", 'input': 'json_schema'}",
    "type": "internal_server_error", "param": None, "code": None}}))


def test_openai_default_sends_a_permissive_json_schema_when_there_is_no_schema(llm_server):
    fake = llm_server("openai", ["{}"], models=("m",))
    reply = make_backend("openai", model="m", url=fake.url).chat(MSGS)
    assert fake.requests[0]["response_format"] == {"type": "json_schema",
                                                   "json_schema": {"name": "answer", "schema": {"type": "object"}}}
    assert reply.constraint == "json_schema (any object)"


@pytest.mark.parametrize("mode,schema,expected", [
    ("json_object", None, {"type": "json_object"}),
    ("json_object", SCHEMA, {"type": "json_object", "schema": SCHEMA}),
    ("json_schema", SCHEMA, {"type": "json_schema", "json_schema": {"name": "answer", "schema": SCHEMA}}),
    ("none", SCHEMA, None),
])
def test_openai_json_modes(llm_server, mode, schema, expected):
    fake = llm_server("openai", ['{"objects": []}'], models=("m",))
    make_backend("openai", model="m", url=fake.url, json_mode=mode).chat(MSGS, schema=schema)
    assert fake.requests[0].get("response_format") == expected


def test_lm_studio_refusing_json_object_gets_json_schema_once_and_from_then_on(llm_server, caplog):
    fake = llm_server("openai", ["{}", "{}"], models=("m",), refuse_formats={"json_object": LMSTUDIO_REFUSAL})
    b = make_backend("openai", model="m", url=fake.url, json_mode="json_object", retries=2)
    with caplog.at_level("WARNING", logger="up_llmflax.llm.openai_compat"):
        reply = b.chat(MSGS)
    assert [r["response_format"]["type"] for r in fake.requests] == ["json_object", "json_schema"]
    assert reply.http_attempts == 2 and "refused response_format json_object (HTTP 400); sent json_schema" in reply.notes[0]
    assert "must be 'json_schema' or 'text'" in caplog.text
    b.chat(MSGS)
    assert fake.requests[2]["response_format"]["type"] == "json_schema"  # remembered, not refused again
    assert b.describe()["json_mode"] == "json_object" and b.describe()["json_mode_used"] == "json_schema"


def test_a_500_refusing_json_schema_is_not_retried_and_falls_back_to_json_object_with_the_schema(llm_server):
    fake = llm_server("openai", ['{"objects": []}'], models=("m",),
                      refuse_formats={"json_schema": LLAMA_CPP_PYTHON_REFUSAL})
    reply = make_backend("openai", model="m", url=fake.url, retries=3, backoff=0.5).chat(MSGS, schema=SCHEMA)
    assert [r["response_format"] for r in fake.requests] == [
        {"type": "json_schema", "json_schema": {"name": "answer", "schema": SCHEMA}},
        {"type": "json_object", "schema": SCHEMA}]
    assert reply.constraint == "json_object+schema" and reply.schema_issues == ()


def test_a_server_refusing_every_format_gets_none_and_the_answer_is_still_checked(llm_server):
    fake = llm_server("openai", ['{"objects": 5}'], models=("m",),
                      refuse_formats={"json_schema": LLAMA_CPP_PYTHON_REFUSAL, "json_object": LMSTUDIO_REFUSAL})
    reply = make_backend("openai", model="m", url=fake.url).chat(MSGS, schema=SCHEMA)
    assert [r.get("response_format", {}).get("type") for r in fake.requests] == ["json_schema", "json_object", None]
    assert reply.constraint == "none" and reply.schema_issues == ("$.objects: 5 is not of type 'array'",)


def test_other_errors_do_not_trigger_a_fallback(llm_server):
    fake = llm_server("openai", [Fault(400, body=json.dumps({"error": {"message": "temperature must be <= 2"}}))] +
                      [Fault(500, body=json.dumps({"error": {"message": "CUDA out of memory"}}))] * 3, models=("m",))
    b = make_backend("openai", model="m", url=fake.url, retries=2, backoff=0.01)
    with pytest.raises(LLMServerError, match="temperature"):
        b.chat(MSGS)
    with pytest.raises(LLMServerError, match="CUDA out of memory"):
        b.chat(MSGS)
    assert len(fake.requests) == 4 and all(r["response_format"]["type"] == "json_schema" for r in fake.requests)
    with pytest.raises(ConfigError, match="json_mode must be one of json_schema, json_object, none"):
        make_backend("openai", json_mode="guided_json")


def test_openai_reasoning_field_is_read_when_content_is_null(llm_server):
    fake = llm_server("openai", ['{"a": 1}'], models=("m",), thinking_model=True)
    reply = make_backend("openai", model="m", url=fake.url).chat(MSGS)
    assert fake.requests[0]["messages"] and reply.text == '{"a": 1}' and reply.answer_from == "thinking"


# ----------------------------------------------------------------------------- progress of a long call
def test_a_slow_call_logs_progress_with_elapsed_time_then_tokens(llm_server, caplog):
    fake = llm_server("ollama", [Fault(delay=1.3, body=json.dumps({
        "message": {"role": "assistant", "content": '{"a": 1}'}, "done": True, "done_reason": "stop",
        "prompt_eval_count": 12, "eval_count": 5}))])
    b = make_backend("ollama", model="gemma3:12b", url=fake.url, progress_every=0.4)
    with caplog.at_level("INFO", logger="up_llmflax.llm.base"):
        b.chat(MSGS)
    waiting = [r.getMessage() for r in caplog.records if "waiting for the answer" in r.getMessage()]
    assert 2 <= len(waiting) <= 4 and waiting[0].startswith("ollama gemma3:12b: waiting for the answer: 0s of 120s")
    done = [r.getMessage() for r in caplog.records if "answered in" in r.getMessage()]
    assert len(done) == 1 and "12 prompt + 5 completion tokens" in done[0] and "finish stop" in done[0]
    time.sleep(0.6)
    caplog.clear()
    with caplog.at_level("INFO", logger="up_llmflax.llm.base"):
        time.sleep(0.5)  # the heartbeat stopped with the call
    assert not caplog.records
    with pytest.raises(ConfigError, match="progress_every"):
        make_backend("ollama", progress_every=-1)

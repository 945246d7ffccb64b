"""Today's server conventions, as contracts: for each server, recorded request/reply pairs
(``tests/data/llm_replies/<server>/<case>.json``, written from each server's API documentation;
llama-cpp-python's recorded from the real server) are replayed through a loopback stand-in.

Each case pins (a) exactly what we send that server (every key; ``response_format``, ``format``,
``think``, ``options`` by value) and (b) what we read from its reply (the text, token counts,
finish reason, where the answer came from, the thinking, the constraint used, the local schema
check).  A change in either shows up as a failure of that server's case.  Then: ``llmflax rules
generate`` on a slow model shows per-attempt progress with elapsed time and tokens.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import DATA, MAZE_DOMAIN, REPO
from up_llmflax.bench.standin_llm import Fault
from up_llmflax.llm import Message, make_backend

REPLIES = DATA / "llm_replies"
CASES = sorted(REPLIES.glob("*/*.json"))
MSGS = [Message("system", "Answer in JSON."), Message("user", "Which excluded objects block the goal?")]
#: the servers the README's table promises a contract for
SERVERS = {"ollama", "vllm", "llama.cpp", "lmstudio", "llama-cpp-python"}
#: what every request carries besides the messages, per API
KEYS = {"ollama": {"model", "stream", "format", "options"},
        "openai": {"model", "stream", "temperature", "seed", "max_tokens"}}


def load(path: Path) -> dict:
    return json.loads(path.read_text())


def test_every_server_has_cases_and_every_case_is_complete():
    assert {p.parent.name for p in CASES} == SERVERS
    for path in CASES:
        case = load(path)
        assert case["server"] == path.parent.name and case["backend"] in KEYS and case["source"] and case["what"]
        assert case["exchanges"] and case["exchanges"][-1]["reply"]["status"] == 200
        assert all(ex["reply"]["status"] != 200 for ex in case["exchanges"][:-1])  # only refusals before it
        for ex in case["exchanges"]:
            assert KEYS[case["backend"]] <= set(ex["request"]) and "messages" not in ex["request"]
        assert set(case["parsed"]) == {"text", "prompt_tokens", "completion_tokens", "finish_reason", "answer_from",
                                       "thinking", "constraint", "schema_issues", "http_attempts"}


@pytest.mark.parametrize("path", CASES, ids=[f"{p.parent.name}/{p.stem}" for p in CASES])
def test_server_contract(llm_server, path):
    case = load(path)
    options = dict(case["options"])
    model = options.pop("model")
    script = [Fault(status=ex["reply"]["status"], body=json.dumps(ex["reply"]["body"])) for ex in case["exchanges"]]
    fake = llm_server(case["backend"], script, models=(model,))
    backend = make_backend(case["backend"], model=model, url=fake.url, temperature=0.0, seed=0, max_tokens=64,
                           num_ctx=4096, backoff=0.01, **options)
    reply = backend.chat(MSGS, schema=case["schema"])

    # (a) what we send: exactly the recorded request, one per exchange (a refusal is not retried as it was)
    assert len(fake.requests) == len(case["exchanges"])
    for sent, ex in zip(fake.requests, case["exchanges"]):
        assert sent["messages"] == [m.to_json() for m in MSGS]
        body = {k: v for k, v in sent.items() if k != "messages"}
        assert set(body) == set(ex["request"]), f"keys sent to {case['server']}"
        for key, value in ex["request"].items():
            assert body[key] == value, f"{key} sent to {case['server']}"

    # (b) what we read from the server's reply
    want = case["parsed"]
    got = {"text": reply.text, "prompt_tokens": reply.prompt_tokens, "completion_tokens": reply.completion_tokens,
           "finish_reason": reply.finish_reason, "answer_from": reply.answer_from, "thinking": reply.thinking,
           "constraint": reply.constraint, "schema_issues": list(reply.schema_issues),
           "http_attempts": reply.http_attempts}
    assert got == want
    accounting = backend.calls[-1]
    assert accounting["ok"] and accounting["answer_from"] == want["answer_from"]
    assert accounting["completion_tokens"] == want["completion_tokens"]
    if case["schema"] is not None:
        assert accounting["schema_ok"] is (not want["schema_issues"])
    if len(case["exchanges"]) > 1:  # the fallback is on record
        assert accounting["notes"] and "refused response_format" in accounting["notes"][0]


def test_a_changed_request_would_fail_its_contract():
    """The matrix is only worth something if a different request is caught: the pinned bodies of
    two servers differ exactly where their conventions do."""
    vllm = load(REPLIES / "vllm" / "any_object_without_schema.json")["exchanges"][0]["request"]
    lmstudio = load(REPLIES / "lmstudio" / "json_object_refused.json")["exchanges"]
    assert lmstudio[0]["request"]["response_format"] == {"type": "json_object"}
    assert lmstudio[1]["request"]["response_format"] == vllm["response_format"]
    ollama = {p.stem: load(p)["exchanges"][0]["request"] for p in (REPLIES / "ollama").glob("*.json")}
    assert ollama["schema_think_false"]["think"] is False and "think" not in ollama["thinking_model_think_unset"]


# ----------------------------------------------------------------------------- progress of a long generation
def test_rules_generate_on_a_slow_model_shows_progress_with_elapsed_time_and_tokens(llm_server, tmp_path):
    from test_rulegen import GOOD_COMP, GOOD_RELAX

    fake = llm_server("ollama", latency=1.6).by_kind([GOOD_RELAX], [GOOD_COMP])
    env = {**__import__("os").environ, "LLMFLAX_PROGRESS_EVERY": "0.5"}
    out = subprocess.run([sys.executable, "-m", "up_llmflax.cli", "rules", "generate", str(MAZE_DOMAIN),
                          "--llm-url", fake.url, "-o", str(tmp_path), "-v"],
                         capture_output=True, text=True, cwd=REPO, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    err = out.stderr.splitlines()
    for kind in ("relaxation", "complementary"):
        start = next(i for i, ln in enumerate(err) if f"{kind}: attempt 1 of 3 ..." in ln)
        end = next(i for i, ln in enumerate(err) if f"{kind}: attempt 1: format OK" in ln)
        between = err[start + 1:end]
        waiting = [ln for ln in between if "waiting for the answer" in ln]
        assert len(waiting) >= 2, out.stderr  # every 0.5 s of the 1.6 s call
        seconds = [int(re.search(r"waiting for the answer: (\d+)s of 300s", ln).group(1)) for ln in waiting]
        assert seconds == sorted(seconds) and seconds[-1] >= 1
        done = [ln for ln in between if "answered in" in ln]
        assert len(done) == 1 and re.search(r"answered in 1\.[6-9]\d*s|answered in [2-9]\.\d+s", done[0])
        assert re.search(r"\d+ prompt \+ \d+ completion tokens", done[0]), done[0]
        assert re.search(r"^\[\s*\d+\.\d+s\] " + kind, err[end])  # the per-attempt line keeps its elapsed time

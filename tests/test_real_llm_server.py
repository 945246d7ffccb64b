"""A real OpenAI-compatible server in the tests: llama-cpp-python's ``python -m llama_cpp.server``
serving the embedded Gemma 3 270M (the ``llm-embedded`` extra: llama-cpp-python with its
``server`` extra, and the model package), on a free loopback port.

End to end against it: Stage 1 (``llmflax rules generate --llm-backend openai``), the ``llm``
scorer and recovery through ``LLMFlaxPlanner``.  The 270M model is weak, so the assertions are on
what can be checked whatever it writes: the exit code and the files written, replies with tokens
recorded in the reports, valid plans, and that the server was really asked (and answered).  This
server also exercises a convention for real: it refuses ``response_format`` ``json_schema`` with
HTTP 500, so the backend falls back to ``json_object`` with the schema.

Skipped, with the reason, only when llama_cpp, its server's dependencies or the model package
are missing.  The server is always killed (its whole process group), whatever the test did.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
import requests

from conftest import DATA, MAZE_DOMAIN, REPO, FirstCallTimesOut, assert_artifact_plans

pytestmark = pytest.mark.slow
log = logging.getLogger(__name__)

ALIAS = "gemma3-270m"
N_CTX = 8192  # the MazeNamo rule prompt is about 6 000 tokens
SERVER_DEPS = ("llama_cpp", "fastapi", "uvicorn", "sse_starlette", "pydantic_settings", "starlette_context", "yaml")


def gguf_or_skip() -> Path:
    """The packaged model's GGUF file, or a skip naming what is missing."""
    for module in SERVER_DEPS:
        if importlib.util.find_spec(module) is None:
            pytest.skip(f"{module} is not installed: llama-cpp-python's server needs the llm-embedded extra "
                        "(llama-cpp-python[server]; see DEVELOPERS.md)")
    from up_llmflax.errors import LLMError
    from up_llmflax.llm.llama_cpp import default_model_path

    try:
        return default_model_path()
    except LLMError as exc:
        pytest.skip(f"the embedded model's GGUF is not available: {exc}")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class RealServer:
    url: str  # base address with /v1
    proc: subprocess.Popen
    log_file: Path

    def log_tail(self, n: int = 3000) -> str:
        return self.log_file.read_text(errors="replace")[-n:]


def stop(proc: subprocess.Popen) -> None:
    """End the server's whole process group: SIGTERM, then SIGKILL after 10 s."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, 0)  # anything left in its group?
        os.killpg(proc.pid, signal.SIGKILL)


@contextlib.contextmanager
def llama_server(gguf: Path, folder: Path, startup: float = 180.0):
    """``python -m llama_cpp.server`` on a free loopback port, ready (GET /v1/models answers), then killed."""
    port = free_port()
    log_file = folder / "llama-server.log"
    # the GGUF has no chat template (a base model): Gemma's turn format, which drops the (one-line)
    # system message; flash attention reads the long rule prompt faster on the CPU
    cmd = [sys.executable, "-m", "llama_cpp.server", "--model", str(gguf), "--model_alias", ALIAS,
           "--chat_format", "gemma", "--flash_attn", "true", "--host", "127.0.0.1", "--port", str(port),
           "--n_ctx", str(N_CTX), "--n_threads", "2", "--seed", "0"]
    with open(log_file, "wb") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True, cwd=folder)
    server = RealServer(f"http://127.0.0.1:{port}/v1", proc, log_file)
    try:
        t0 = time.monotonic()
        while True:
            if proc.poll() is not None:
                pytest.fail(f"llama_cpp.server exited with {proc.returncode} before it was ready:\n{server.log_tail()}")
            try:
                if requests.get(server.url + "/models", timeout=2).status_code == 200:
                    break
            except requests.RequestException:
                pass
            if time.monotonic() - t0 > startup:
                pytest.fail(f"llama_cpp.server not ready within {startup:.0f}s:\n{server.log_tail()}")
            time.sleep(0.3)
        log.info("llama_cpp.server ready at %s in %.1fs", server.url, time.monotonic() - t0)
        yield server
    finally:
        stop(proc)


@pytest.fixture(scope="module")
def real_server(tmp_path_factory):
    gguf = gguf_or_skip()
    with llama_server(gguf, tmp_path_factory.mktemp("llama-server")) as server:
        yield server
    assert server.proc.poll() is not None


def test_the_server_is_killed_whatever_the_test_does(tmp_path):
    import psutil

    gguf = gguf_or_skip()
    with pytest.raises(RuntimeError, match="the test failed"):
        with llama_server(gguf, tmp_path) as server:
            pid = server.proc.pid
            models = requests.get(server.url + "/models", timeout=5).json()
            assert [m["id"] for m in models["data"]] == [ALIAS]
            raise RuntimeError("the test failed")
    assert server.proc.returncode is not None
    assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    with pytest.raises(requests.ConnectionError):
        requests.get(server.url + "/models", timeout=2)


@pytest.mark.timeout(1800)
def test_rules_generate_against_the_real_server(real_server, tmp_path):
    out_dir = tmp_path / "out"
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-m", "up_llmflax.cli", "rules", "generate", str(MAZE_DOMAIN),
                          "--llm-backend", "openai", "--llm-url", real_server.url, "--llm-model", ALIAS,
                          "--attempts", "1", "--max-tokens", "32", "--max-rules", "1", "--timeout", "600",
                          "-o", str(out_dir), "-v"],
                         capture_output=True, text=True, cwd=REPO, timeout=1500)
    log.info("rules generate against llama_cpp.server: exit %d in %.0fs", out.returncode, time.monotonic() - t0)
    assert out.returncode in (0, 2), out.stderr[-3000:] + "\n--- server log:\n" + real_server.log_tail()
    assert "Traceback" not in out.stderr
    report_file = out_dir / f"llm-{ALIAS}.report.json"
    report = json.loads(report_file.read_text())
    assert report["backend"]["backend"] == "openai" and report["backend"]["url"] == real_server.url
    assert report["backend"]["model"] == ALIAS and report["backend"]["json_mode"] == "json_schema"
    attempts = [a for k in report["kinds"].values() for a in k["attempts"]]
    log.info("attempts: %s", [(a["llm"], a["answer"][:120]) for a in attempts])
    assert list(report["kinds"]) == ["relaxation", "complementary"]  # a failed rule type does not stop the other
    assert attempts and report["tokens"]["prompt_tokens"] > 1000  # the MazeNamo prompt was read by the server
    for a in attempts:
        llm = a["llm"]
        assert a["answer"].strip() and llm["completion_tokens"] and llm["prompt_tokens"] and llm["seconds"] > 0
        # this server refuses json_schema (HTTP 500): the first call fell back to json_object with the schema
        assert llm["constraint"] == "json_object+schema" and isinstance(llm["schema_ok"], bool)
    first = attempts[0]["llm"]
    assert first["http_attempts"] == 2 and "refused response_format json_schema (HTTP 500)" in first["notes"][0]
    assert "answered in" in out.stderr and "completion tokens" in out.stderr  # -v: per-call progress
    artifact = out_dir / f"llm-{ALIAS}.json"
    if out.returncode == 0:
        assert report["ok"] is True
        assert_artifact_plans(artifact, timeout=30)
    else:
        assert "no valid rules" in out.stderr and report["ok"] is False and not artifact.exists()
        assert any(k["failure"] for k in report["kinds"].values())


def _planner(real_server, **params):
    from up_llmflax.planner import LLMFlaxPlanner

    return LLMFlaxPlanner(llm={"backend": "openai", "url": real_server.url, "model": ALIAS, "timeout": 300,
                               "retries": 0}, **params)


def test_llm_scorer_against_the_real_server(real_server):
    from up_llmflax.results import Status
    from up_llmflax.task.from_pddl import task_from_pddl
    from up_llmflax.task.validate import check_plan

    task = task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    # the scorer's call gets half of T (not a quarter): the 270M model reads slowly on a loaded CPU
    planner = _planner(real_server, scorer="llm", scorer_options={"top_k": 3}, full_first_seconds=0,
                       scorer_time_fraction=0.5)
    res = planner.solve_task(task, timeout=300)
    assert res.plan is not None and check_plan(task, res.plan).valid and res.scorer == "llm"
    scoring = next(a for a in res.attempts if a.stage == "scoring")
    log.info("llm scorer against llama_cpp.server: %s: %s", scoring.status, scoring.detail)
    assert scoring.status in (Status.SCORED, Status.LLM_FAILED)
    assert "completion_tokens=" in scoring.detail and "completion_tokens=None" not in scoring.detail, scoring.detail
    calls = planner.backend().calls
    assert len(calls) == 1 and calls[0]["ok"] and calls[0]["completion_tokens"] > 0
    assert calls[0]["constraint"] == "json_object+schema" and "schema_ok" in calls[0]


def test_recovery_asks_the_real_server(real_server):
    from up_llmflax.task.from_pddl import task_from_pddl
    from up_llmflax.task.validate import check_plan

    task = task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    planner = _planner(real_server, rules="manual", scorer="uniform", recovery=True, full_first_seconds=0,
                       recovery_t_llm=150.0)
    planner.subtask_planner = FirstCallTimesOut()
    res = planner.solve_task(task, timeout=400)  # the gate: 150 + 1 + 5 s left before Step 2's deadline, T/2
    assert res.plan is not None and check_plan(task, res.plan).valid
    recovery = [a for a in res.attempts if a.stage == "recovery"]
    assert recovery and recovery[0].status != "skipped", [(a.stage, a.status, a.detail) for a in res.attempts]
    calls = planner.backend().calls
    log.info("recovery against llama_cpp.server: %s: %s; %s", recovery[0].status, recovery[0].detail, calls)
    assert len(calls) == 1, calls
    assert calls[0]["ok"] and calls[0]["completion_tokens"] > 0, calls  # the server answered
    assert recovery[0].status in ("advised", "llm-failed") and recovery[0].seconds > 0

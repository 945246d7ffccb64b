"""Bad input, every way a user gives it, through the command line and the API alike: one error
class, one message naming the file, field or value, no traceback, nothing lost."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from conftest import DATA, MAZE_DOMAIN, REPO
from up_llmflax.errors import ConfigError, LLMError, RuleError, ScorerError
from up_llmflax.planner import LLMFlaxPlanner
from up_llmflax.rules import load_rules
from up_llmflax.task.from_pddl import task_from_pddl

MAZE3 = DATA / "maze3" / "problem.pddl"


def cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "up_llmflax.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=REPO, timeout=timeout)


def no_traceback(out) -> None:
    assert "Traceback" not in out.stderr and "Traceback" not in out.stdout, out.stderr


# ----------------------------------------------------------------------------- rule files
def _deep(path):
    path.write_text("[" * 100_000 + "]" * 100_000)


def _latin1(path):
    path.write_bytes('{"rule0": {"precond": {"islight": [0]}}, "note": "caf\xe9"}'.encode("latin-1"))


def _huge(path):
    rule = {"precond": {"islight": [0]}, "delete_objects": [0]}
    path.write_text(json.dumps({f"rule{i}": rule for i in range(40_000)}))


def _many_issues(path):
    rule = {"precond": {"islight": [0]}, "delete_objects": [0]}  # two required fields missing in each
    path.write_text(json.dumps({f"rule{i}": rule for i in range(300)}))


@pytest.mark.parametrize("make,message", [(_deep, "nested too deeply"), (_latin1, "not UTF-8 text: byte 0xe9"),
                                          (_huge, "larger than 1024 KiB"), (_many_issues, "and 550 more")])
def test_a_bad_rule_file_is_a_rule_error_everywhere(tmp_path, make, message):
    bad = tmp_path / "bad.json"
    make(bad)
    with pytest.raises(RuleError, match=message) as err:
        load_rules(bad)
    assert len(str(err.value).splitlines()) <= 52
    with pytest.raises(RuleError, match=message):
        LLMFlaxPlanner(rules=str(bad))
    t0 = time.monotonic()
    out = cli("rules", "validate", bad)
    assert out.returncode == 1 and message in out.stdout and time.monotonic() - t0 < 60
    assert len(out.stdout.splitlines()) <= 60
    no_traceback(out)
    out = cli("solve", MAZE_DOMAIN, MAZE3, "--rules", bad)
    assert out.returncode == 1 and message in out.stderr
    no_traceback(out)


def test_a_rules_path_that_does_not_exist_says_so(tmp_path):
    task = task_from_pddl(MAZE_DOMAIN, MAZE3)
    with pytest.raises(RuleError, match="no such rule file"):
        LLMFlaxPlanner(rules=str(tmp_path / "rules" / "mine")).solve_task(task, 10)
    with pytest.raises(RuleError, match="no shipped artifact tagged 'mine'"):
        LLMFlaxPlanner(rules="mine").solve_task(task, 10)


def test_a_up_problem_names_its_domain_in_words():
    from conftest import up_problem
    from up_llmflax.task.from_up import task_from_up

    task, _ = task_from_up(up_problem(MAZE_DOMAIN, MAZE3))
    with pytest.raises(RuleError, match="for this problem's domain"):
        LLMFlaxPlanner(rules="mine").solve_task(task, 10)


# ----------------------------------------------------------------------------- the plan file
@pytest.mark.parametrize("where", ["missing/plan.txt", "."])
def test_a_plan_file_that_cannot_be_written_is_refused_before_solving(tmp_path, where):
    target = tmp_path / where
    t0 = time.monotonic()
    out = cli("solve", MAZE_DOMAIN, MAZE3, "-o", target)
    assert out.returncode == 1 and "--output" in out.stderr and time.monotonic() - t0 < 30
    assert "does not exist" in out.stderr or "is a directory" in out.stderr
    no_traceback(out)


def test_a_plan_that_cannot_be_written_after_solving_goes_to_stdout(tmp_path, monkeypatch):
    from up_llmflax.cli import solve

    target = tmp_path / "plan.txt"
    target.write_text("")
    original = solve.Path.write_text

    def refuse(self, *a, **k):
        if self == target:
            raise PermissionError(13, "Permission denied")
        return original(self, *a, **k)

    monkeypatch.setattr(solve.Path, "write_text", refuse)
    from up_llmflax.cli import build_parser

    args = build_parser().parse_args(["solve", str(MAZE_DOMAIN), str(MAZE3), "--timeout", "20", "-o", str(target)])
    assert solve.cmd_solve(args) == 0  # the plan is printed instead of lost


# ----------------------------------------------------------------------------- parameters
@pytest.mark.parametrize("params,message", [
    ({"timeout": -1}, "timeout: must be a positive"), ({"timeout": float("nan")}, "timeout: must be a positive"),
    ({"margin": -0.5}, "margin: must be a non-negative"), ({"seed": "7"}, "seed: must be an integer"),
    ({"seed": 1.5}, "seed: must be an integer"), ({"fd_alias": "lama-frist"}, "no alias 'lama-frist'"),
    ({"fd_search": "astar(blindd())", "fd_alias": None}, "fd_search: Fast Downward refuses"),
    ({"scorer": "relaxed", "scorer_options": {"seed": 3}}, "seed"),
    ({"scorer": "gnn", "scorer_options": {"colour": "red"}}, "colour"),
    ({"scorer": "sharpest"}, "scorer: expected 'auto', a Scorer or one of"),
])
def test_bad_parameters_are_refused_when_the_planner_is_built(params, message):
    with pytest.raises((ConfigError, ScorerError), match=message):
        LLMFlaxPlanner(**params)


def test_a_bad_timeout_per_solve_and_a_margin_larger_than_the_timeout():
    task = task_from_pddl(MAZE_DOMAIN, MAZE3)
    planner = LLMFlaxPlanner(margin=5.0)
    for bad in (-1, float("nan"), 0):
        with pytest.raises(ConfigError, match="timeout"):
            planner.solve_task(task, bad)
    res = planner.solve_task(task, 3.0)  # a margin that would leave nothing is shrunk, with a warning
    assert res.plan is not None
    out = cli("solve", MAZE_DOMAIN, MAZE3, "--timeout", "-1")
    assert out.returncode == 1 and "timeout" in out.stderr
    no_traceback(out)


def test_the_timeout_message_names_the_timeout_asked_for(tmp_path):
    from conftest import shared_path

    task = task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "dev_15x15_hard", "problem_0.pddl"))
    res = LLMFlaxPlanner(config="pure").solve_task(task, 2.0)
    assert res.status == "timeout" and res.message == "no plan within 2s"


def test_a_junk_model_file_says_what_is_wrong_with_it(tmp_path):
    junk = tmp_path / "model.npz"
    junk.write_bytes(b"\x80\x04not a numpy archive")
    with pytest.raises(ScorerError) as err:
        LLMFlaxPlanner(scorer="gnn", scorer_model=str(junk))
    assert "not a numpy .npz archive" in str(err.value) and "allow_pickle" not in str(err.value)


def test_usage_errors_are_not_no_plan():
    out = cli("solve", MAZE_DOMAIN)  # the problem is missing
    assert out.returncode == 64 and "usage:" in out.stderr
    out = cli("solve", MAZE_DOMAIN, MAZE3, "--no-such-option")
    assert out.returncode == 64


# ----------------------------------------------------------------------------- credentials
def test_credentials_in_a_server_url_are_sent_as_basic_auth_and_never_recorded(llm_server, tmp_path):
    import base64

    from up_llmflax.bench.standin_llm import Fault
    from up_llmflax.llm import Message, make_backend

    fake = llm_server("ollama", ['{"a": 1}', Fault(500, body=json.dumps({"error": "bad header Bearer sk-SECRET1 and "
                                                                                 "user:hunter22"}))] * 2)
    url = fake.url.replace("http://", "http://alice:hunter22@")
    backend = make_backend("ollama", model="gemma3:12b", url=url, retries=0)
    backend.chat([Message("user", "hi")])
    assert fake.headers[0]["Authorization"] == "Basic " + base64.b64encode(b"alice:hunter22").decode()
    assert "hunter22" not in json.dumps(backend.describe()) and "alice" not in backend.url
    with pytest.raises(LLMError) as err:
        backend.chat([Message("user", "hi")])
    assert "hunter22" not in str(err.value) and "sk-SECRET1" not in str(err.value) and "***" in str(err.value)

"""The README's bad-input contract as a table: each bad input goes through ``llmflax solve`` and
through the API, and both give the same one-line message (the API: as the documented error
class; the CLI: after ``llmflax: error:``, exit code 1, no traceback)."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass, field

import pytest
from conftest import DATA, MAZE_DOMAIN, REPO

from up_llmflax.errors import (ConfigError, LLMFlaxError, PDDLParseError, RuleError, ScorerError,
                               UnsupportedProblemError)
from up_llmflax.planner import LLMFlaxPlanner
from up_llmflax.task.from_pddl import task_from_pddl

PROBLEM = REPO / "domains" / "mazenamo" / "problems" / "10x10_easy_problem_0.pddl"
FEATURES = DATA / "features"


@dataclass
class Case:
    name: str
    error: type
    fragment: str                 # in both messages
    domain: str = str(MAZE_DOMAIN)
    problem: str = str(PROBLEM)
    params: dict = field(default_factory=dict)   # planner parameters (CLI: the matching flags)
    timeout: float = 10.0
    files: dict = field(default_factory=dict)    # name -> bytes, written to the test's folder


CASES = [
    Case("missing domain", PDDLParseError, "cannot read the domain: No such file", domain="{tmp}/none.pddl"),
    Case("unbalanced problem", PDDLParseError, "cannot parse the problem: line 1: '(' not closed",
         problem="{tmp}/p.pddl", files={"p.pddl": b"(define (problem p) (:domain mazenamo) (:objects"}),
    Case("problem not UTF-8", PDDLParseError, "the problem is not UTF-8 text", problem="{tmp}/p.pddl",
         files={"p.pddl": b"(define (problem \xff"}),
    Case("unknown predicate", PDDLParseError, "unknown predicate q", domain="{tmp}/d.pddl",
         files={"d.pddl": b"(define (domain d) (:predicates (p))\n (:action a :parameters () :precondition (q) "
                          b":effect (p)))"}, problem="{tmp}/p.pddl",
         ),
    Case("numeric fluents", UnsupportedProblemError, "unsupported: numeric fluents (beyond action costs)",
         domain=str(FEATURES / "numeric_domain.pddl"), problem=str(FEATURES / "numeric_problem.pddl")),
    Case("durative actions", UnsupportedProblemError, "unsupported: durative actions",
         domain=str(FEATURES / "durative_domain.pddl"), problem=str(FEATURES / "durative_problem.pddl")),
    Case("rule file not UTF-8", RuleError, "not UTF-8 text", params={"rules": "{tmp}/r.json"},
         files={"r.json": b"\xff\xfe{}"}),
    Case("rule file nested deeply", RuleError, "JSON nested too deeply", params={"rules": "{tmp}/r.json"},
         files={"r.json": b"[" * 100000 + b"]" * 100000}),
    Case("rule file missing", RuleError, "no such rule file", params={"rules": "{tmp}/gone/r"}),
    Case("rule tag unknown", RuleError, "no shipped artifact tagged 'nope'", params={"rules": "nope"}),
    Case("junk GNN model", ScorerError, "not a GNN model file", params={"scorer_model": "{tmp}/m.npz"},
         files={"m.npz": b"junk"}),
    Case("unknown FD alias", ConfigError, "fd_alias: Fast Downward has no alias 'nope'",
         params={"fd_alias": "nope"}),
    Case("negative timeout", ConfigError, "timeout: must be a positive finite number of seconds", timeout=-1),
]
# the unknown-predicate case needs a problem of its domain
CASES[3].files["p.pddl"] = b"(define (problem p) (:domain d) (:init) (:goal (p)))"

FLAGS = {"rules": "--rules", "scorer_model": "--scorer-model", "fd_alias": "--fd-alias"}


def _fill(value, tmp):
    return value.replace("{tmp}", str(tmp)) if isinstance(value, str) else value


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_gives_the_same_one_line_error_through_the_cli_and_the_api(case, tmp_path):
    for name, data in case.files.items():
        (tmp_path / name).write_bytes(data)
    domain, problem = _fill(case.domain, tmp_path), _fill(case.problem, tmp_path)
    params = {k: _fill(v, tmp_path) for k, v in case.params.items()}

    with pytest.raises(LLMFlaxError) as caught:
        task = task_from_pddl(domain, problem)
        LLMFlaxPlanner(**params).solve_task(task, case.timeout)
    assert type(caught.value) is case.error, caught.value
    api_message = str(caught.value)
    assert case.fragment in api_message and "\n" not in api_message, api_message

    flags = [x for k, v in params.items() for x in (FLAGS[k], str(v))]
    out = subprocess.run([sys.executable, "-m", "up_llmflax.cli", "solve", domain, problem,
                          "--timeout", str(case.timeout), *flags], capture_output=True, text=True, cwd=REPO)
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert out.returncode == 1, out.stderr
    assert "Traceback" not in out.stderr and out.stdout == ""
    assert lines[-1] == f"llmflax: error: {api_message}", (lines, api_message)

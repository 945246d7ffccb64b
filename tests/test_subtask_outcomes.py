"""benchmarks/subtask_outcomes.py: the loop's calls recorded and rerun with more time."""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import pytest

from conftest import DATA, MAZE_DOMAIN, REPO, fd_processes, fd_temp_dirs
from up_llmflax.planners import PlanOutcome
from up_llmflax.results import Status

_spec = importlib.util.spec_from_file_location("subtask_outcomes", REPO / "benchmarks" / "subtask_outcomes.py")
outcomes = importlib.util.module_from_spec(_spec)
sys.modules["subtask_outcomes"] = outcomes  # its dataclass looks its module up there
_spec.loader.exec_module(outcomes)


def _out(status, search=None):
    return PlanOutcome(status, (("a",),) if status == Status.SOLVED else None, 1.0, 0, "", 10, 0.1, search)


@pytest.mark.parametrize("loop, rerun, expected", [
    (Status.TIMEOUT, Status.SOLVED, "solvable"),                  # it needed more search
    (Status.TIMEOUT, Status.UNSOLVABLE_PROVEN, "unsolvable"),     # proven with more time
    (Status.UNSOLVABLE_PROVEN, Status.TIMEOUT, "unsolvable"),     # the loop's own proof counts
    (Status.TIMEOUT, Status.TIMEOUT, "undecided"),
])
def test_a_call_is_judged_by_the_longer_rerun(loop, rerun, expected):
    assert outcomes.verdict(_out(loop), _out(rerun)) == expected


def test_every_call_of_the_loop_is_recorded_and_rerun():
    problem = DATA / "maze3" / "problem.pddl"
    rows = outcomes.rows_for(problem, MAZE_DOMAIN, 20.0, 10.0, {"full_first_seconds": 0})
    assert rows and all(r["problem"] == "problem" for r in rows)
    assert [r["call"] for r in rows] == list(range(len(rows)))
    assert all(r["verdict"] in ("solvable", "unsolvable", "undecided") for r in rows)
    assert rows[0]["problem_solved"] and any(r["loop_status"] == str(Status.SOLVED) for r in rows)
    lines = outcomes.summary(rows)
    assert lines[0].startswith(f"{len(rows)} calls on 1 problems")
    assert fd_processes() == [] and fd_temp_dirs() == []


def test_dev_sets_are_refused(tmp_path):
    dev = tmp_path / "dev_10x10_easy"
    dev.mkdir()
    out = subprocess.run([sys.executable, str(REPO / "benchmarks" / "subtask_outcomes.py"), "--domain",
                          str(MAZE_DOMAIN), "--problems", str(dev)], capture_output=True, text=True, timeout=120)
    assert out.returncode != 0 and "a dev set" in out.stderr


def test_calls_are_named_by_the_stage_that_made_them_and_the_room_by_its_own_name():
    from types import SimpleNamespace as NS

    from up_llmflax.results import Attempt

    sets = [frozenset("ab"), frozenset("abc"), frozenset("abcd")]
    calls = [outcomes.Call(NS(objects=dict.fromkeys(s)), 1.0, _out(Status.TIMEOUT)) for s in (*sets, "xyz")]
    attempts = [Attempt("step1", 2, Status.TIMEOUT, 1.0, kept=sets[0]),
                Attempt("step3", 0, Status.SKIPPED, 0.0, "no rough plan"),  # names no set: not a call
                Attempt("step3", 3, Status.TIMEOUT, 1.0, kept=sets[1]),
                Attempt("step3", 4, Status.TIMEOUT, 1.0, "the relaxation's room, 1 objects left as they are",
                        kept=sets[2])]
    assert outcomes.call_stages(calls, attempts) == ["step1", "step3", "room", "?"]


def test_full_adds_the_full_task_alone_and_says_which_sets_solved_sooner():
    problem = DATA / "maze3" / "problem.pddl"
    rows = outcomes.rows_for(problem, MAZE_DOMAIN, 20.0, 10.0, {"full_first_seconds": 0}, full=True)
    *calls, full = rows
    assert full["stage"] == "full" and full["objects"] == full["of"] and full["rerun_status"] == str(Status.SOLVED)
    assert calls and all(r["stage"] not in ("?", "full") for r in calls)
    lines = outcomes.summary(rows)
    assert lines[0].startswith(f"{len(calls)} calls on 1 problems")  # the full task is not a loop call
    assert lines[-2] == "full tasks alone:" and lines[-1].startswith("  problem: full task alone solved in ")
    assert fd_processes() == [] and fd_temp_dirs() == []

"""CPU-second caps on a planner call's processes (``Budget.cpu_caps``, :mod:`up_llmflax.planners.cpu_cap`):
the cap counts the CPU its processes use, not the seconds that pass, and a capped call ends as
timed out with nothing left behind."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from conftest import MAZE_DOMAIN, fd_processes, fd_temp_dirs, shared_path, up_problem, up_validate
from up_llmflax.loop import CAP_WALL_FACTOR, Budget
from up_llmflax.errors import ConfigError
from up_llmflax.planner import LLMFlaxPlanner
from up_llmflax.planners import cpu_cap
from up_llmflax.planners.child import run_forked
from up_llmflax.planners.fast_downward import FastDownward
from up_llmflax.planners import PlanOutcome
from up_llmflax.results import Status
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.validate import check_plan


def _burn(seconds: float) -> float:
    """Busy for ``seconds`` of this process's CPU time; returns the CPU seconds it used."""
    t0 = time.process_time()
    while time.process_time() - t0 < seconds:
        pass
    return time.process_time() - t0


def test_a_process_trees_seconds_count_its_children_live_and_reaped(tmp_path):
    script = tmp_path / "tree.py"
    script.write_text(
        "import subprocess, sys, time\n"
        "def burn(s):\n"
        "    t = time.process_time()\n"
        "    while time.process_time() - t < s: pass\n"
        "if sys.argv[1:] == ['child']:\n"  # live when read
        "    burn(0.4); open(sys.argv[0] + '.burnt', 'w').close(); time.sleep(60)\n"
        "elif sys.argv[1:] == ['reaped']:\n"  # ended and reaped by its parent when read
        "    burn(0.2)\n"
        "else:\n"
        "    subprocess.run([sys.executable, sys.argv[0], 'reaped'])\n"
        "    subprocess.Popen([sys.executable, sys.argv[0], 'child'])\n"
        "    burn(0.3); time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, str(script)], start_new_session=True)
    try:
        end = time.monotonic() + 60
        while not (tmp_path / "tree.py.burnt").exists() and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(0.5)  # the parent's own 0.3 s as well
        seconds = cpu_cap.process_tree_seconds(proc.pid)
        assert seconds is not None and seconds >= 0.85, seconds  # 0.3 + 0.4 + 0.2, and the start-ups
    finally:
        os.killpg(proc.pid, 9)
        proc.wait()
    assert cpu_cap.process_tree_seconds(proc.pid) is None  # reaped: gone


def test_the_cap_ends_a_busy_child_as_timed_out_not_as_stopped(tmp_path):
    with cpu_cap.capped(0.3) as cap:
        run = run_forked(lambda: {"used": _burn(30.0)}, str(tmp_path), hard_deadline=time.monotonic() + 60)
    assert cap.reached and run.timed_out and not run.stopped and run.result is None
    assert 0.3 <= cap.used() < 30
    assert run.seconds < 60  # ended by its cap, long before its deadline


def test_the_cap_counts_cpu_seconds_not_the_seconds_that_pass(tmp_path):
    """A child that waits (no CPU) for four times its cap is not ended by it."""
    def work():
        time.sleep(1.2)
        return {"used": _burn(0.05)}

    with cpu_cap.capped(0.3) as cap:
        run = run_forked(work, str(tmp_path), hard_deadline=time.monotonic() + 60)
    assert not cap.reached and run.result is not None and not run.timed_out
    assert run.seconds >= 1.2 and cap.used() < 0.3


def test_no_cap_outside_the_block_and_none_for_a_forked_child(tmp_path):
    with cpu_cap.capped(None) as cap:
        assert cap is None and cpu_cap.current() is None
    with cpu_cap.capped(5.0) as cap:
        assert cpu_cap.current() is cap
        run = run_forked(lambda: {"inherited": cpu_cap.current() is not None}, str(tmp_path),
                         hard_deadline=time.monotonic() + 60)
    assert run.result == {"inherited": False} and cpu_cap.current() is None


@pytest.fixture(scope="module")
def train_task():
    return task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "train_10x10", "problem_300.pddl"))


@pytest.mark.parametrize("grounder", ["direct", "translator"])
def test_fast_downward_capped_in_cpu_seconds(train_task, grounder):
    fd = FastDownward(alias="lama-first-typed", grounder=grounder)
    with cpu_cap.capped(120.0) as cap:
        out = fd.solve(train_task, 120)
    assert out.status == Status.SOLVED and check_plan(train_task, out.plan).valid and not cap.reached
    assert cap.used() > 0.05  # its grounding and search were counted
    with cpu_cap.capped(0.1) as cap:
        out = fd.solve(train_task, 120)
    assert out.status == Status.TIMEOUT and cap.reached and out.seconds < 60
    assert fd_processes() == [] and fd_temp_dirs() == []


def test_the_parameter_reaches_the_budget_and_a_capped_run_plans_validly():
    assert LLMFlaxPlanner(cpu_caps=True).budget.cpu_caps
    assert not LLMFlaxPlanner(cpu_caps=False).budget.cpu_caps
    with pytest.raises(ConfigError, match="cpu_caps: must be true or false"):
        Budget(cpu_caps="yes")
    assert CAP_WALL_FACTOR >= 1
    domain = MAZE_DOMAIN
    problem = shared_path("benchmarks", "mazenamo", "dev_10x10_hard", "problem_0.pddl")
    from unified_planning.shortcuts import OneshotPlanner

    up = up_problem(domain, problem)
    with OneshotPlanner(name="llmflax", params={"cpu_caps": True}) as engine:
        res = engine.solve(up, timeout=60)
    assert res.plan is not None and up_validate(up, res.plan)
    assert fd_processes() == [] and fd_temp_dirs() == []


class Capture:
    """A sub-task planner that records the wall-clock limit and the CPU cap of every call."""

    name = "capture"

    def __init__(self):
        self.calls = []

    def solve(self, task, time_limit):
        cap = cpu_cap.current()
        self.calls.append((len(task.objects), time_limit, None if cap is None else cap.seconds))
        return PlanOutcome(Status.TIMEOUT, None, time_limit, None, "")


@pytest.mark.parametrize("cpu_caps", [True, False])
def test_a_pruned_call_gets_its_cap_in_cpu_seconds_and_twice_that_on_the_clock(train_task, cpu_caps):
    from test_cost_model import Table, growing_sets
    from up_llmflax.loop import CAP_FACTOR, CAP_WALL_SLACK, Context
    from up_llmflax.rules import EMPTY_RULES

    planner = Capture()
    ctx = Context(task=train_task, given_scores=dict.fromkeys(train_task.objects, 0.5), rules=EMPTY_RULES,
                  planner=planner, budget=Budget(cpu_caps=cpu_caps), start=0.0, timeout=100.0, clock=lambda: 0.0,
                  cost=Table(train_task, pruned=1.0, full=500.0))
    small = growing_sets(train_task, 2)[0]
    ctx.subtask_attempt("step1", small, until=100.0)
    ((objects, limit, cap),) = planner.calls
    assert objects == len(small)
    if cpu_caps:
        assert cap == CAP_FACTOR * 1.0 and limit == pytest.approx(CAP_WALL_FACTOR * cap + CAP_WALL_SLACK)
        assert list(ctx.tried.values()) == [cap]  # tried with its cap: again only with more than that
    else:
        assert cap is None and limit == CAP_FACTOR * 1.0 and list(ctx.tried.values()) == [limit]


def test_a_capped_calls_phase_seconds_are_its_processes_cpu_seconds(train_task):
    """What the cost model learns from is what the cap counts: the phases' CPU seconds add up to
    what the cap saw, within the reading of the last tick."""
    fd = FastDownward(alias="lama-first-typed", grounder="direct")
    with cpu_cap.capped(120.0) as cap:
        out = fd.solve(train_task, 120)
    assert out.status == Status.SOLVED
    assert out.translate_seconds > 0 and out.search_seconds > 0
    assert out.translate_seconds + out.search_seconds == pytest.approx(cap.used(), abs=0.02)


def test_without_proc_the_loop_caps_on_the_clock(train_task, monkeypatch):
    """Where CPU seconds cannot be read, a CPU cap would never be reached: the loop falls back to
    wall-clock caps rather than to twice their length."""
    from test_cost_model import Table, growing_sets
    from up_llmflax.loop import CAP_FACTOR, Context
    from up_llmflax.rules import EMPTY_RULES

    assert cpu_cap.available()  # here: the other tests rely on it
    monkeypatch.setattr(cpu_cap, "available", lambda: False)
    planner = Capture()
    ctx = Context(task=train_task, given_scores=dict.fromkeys(train_task.objects, 0.5), rules=EMPTY_RULES,
                  planner=planner, budget=Budget(cpu_caps=True), start=0.0, timeout=100.0, clock=lambda: 0.0,
                  cost=Table(train_task, pruned=1.0, full=500.0))
    ctx.subtask_attempt("step1", growing_sets(train_task, 2)[0], until=100.0)
    ((_, limit, cap),) = planner.calls
    assert cap is None and limit == CAP_FACTOR * 1.0

"""A paused full-task call (``Budget.full_task_resume``): its processes are stopped while the loop
plans pruned sets, it goes on from where it was when resumed, and nothing of it outlives the solve."""

from __future__ import annotations

import os
import threading
import time
from types import SimpleNamespace

import pytest

from conftest import MAZE_DOMAIN, fd_processes, fd_temp_dirs, shared_path, up_problem, up_validate
from test_cost_model import SearchBoundClocked, Table, growing_sets
from up_llmflax.loop import Budget, Context, Grow
from up_llmflax.planner import LLMFlaxPlanner
from up_llmflax.planners import PlanOutcome
from up_llmflax.planners.child import run_forked
from up_llmflax.planners.fast_downward import FastDownward
from up_llmflax.planners.gate import Gate, PausableCall, gated
from up_llmflax.results import Status
from up_llmflax.rules import EMPTY_RULES
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.validate import check_plan


def state(pid: int) -> str:
    """The process's state letter from /proc (R running, S sleeping, T stopped, ...)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:  # it has ended and was reaped
        return "gone"


def becomes(pid: int, states: str, within: float = 10.0) -> bool:
    """True once the process is in one of ``states`` (a signal takes effect soon, not at once)."""
    end = time.monotonic() + within
    while time.monotonic() < end:
        if state(pid) in states:
            return True
        time.sleep(0.01)
    return False


def test_a_closed_gate_stops_the_groups_of_its_calls_and_an_open_one_lets_them_go_on(tmp_path):
    gate = Gate(is_open=False)
    seen = {}
    release = threading.Event()

    def work():
        while not os.path.exists(tmp_path / "go"):  # a child that only ends when told to
            pass
        return {"ok": True}

    def call():
        with gated(gate):
            seen["run"] = run_forked(work, str(tmp_path), hard_deadline=time.monotonic() + 60)
        release.set()

    thread = threading.Thread(target=call)
    thread.start()
    try:
        for _ in range(200):
            if gate.groups:
                break
            release.wait(0.02)
        (pid,) = gate.groups
        assert becomes(pid, "T")  # started while closed: stopped at once
        gate.open()
        assert becomes(pid, "RS")
        gate.close()
        assert becomes(pid, "T")
        (tmp_path / "go").touch()
        assert not release.wait(0.3)  # stopped: it cannot see the file, so it cannot end
        gate.open()
        assert release.wait(30)
    finally:
        (tmp_path / "go").touch()
        gate.open()
        thread.join(60)
    assert seen["run"].result == {"ok": True} and not gate.groups


@pytest.fixture(scope="module")
def train_task():
    return task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "train_10x10", "problem_300.pddl"))


def test_fast_downward_paused_in_short_turns_goes_on_and_its_plan_is_valid(train_task):
    call = PausableCall(FastDownward(alias="lama-first-typed", grounder="direct"), train_task, 120)
    stopped_seen = False
    for _ in range(2000):
        out = call.run_for(0.05)
        if call.done:
            break
        assert out.status == Status.TIMEOUT and "progress is kept" in out.log
        groups = call.gate.groups
        stopped_seen |= bool(groups) and all(becomes(g, "T", 2.0) for g in groups)
        time.sleep(0.2)  # paused meanwhile: about four times as long stopped as running
    call.finish()
    assert call.done and call.slices > 3, call.slices
    assert stopped_seen  # its processes waited stopped between the turns
    assert out.status == Status.SOLVED and check_plan(train_task, out.plan).valid
    assert out.ground_operators  # the call's costs come with its end
    # its phases count the time they ran, not the pauses (over twice as long as the turns here)
    paused = call.gate.closed_seconds()
    assert paused > 2 * call.given
    assert out.translate_seconds + out.search_seconds < call.given + 0.5 * paused, (out, call.given, paused)
    assert fd_processes() == [] and fd_temp_dirs() == []


def test_finishing_a_paused_call_leaves_nothing_behind(train_task):
    call = PausableCall(FastDownward(alias="lama-first-typed", grounder="direct"), train_task, 120)
    out = call.run_for(0.1)
    assert out.status == Status.TIMEOUT and not call.done
    call.finish()
    assert call.done and call.outcome.status == Status.TIMEOUT  # stopped by finish: no plan
    assert fd_processes() == [] and fd_temp_dirs() == []
    with pytest.raises(ValueError, match="cannot be paused"):
        PausableCall(SimpleNamespace(name="plain", stoppable=False), train_task, 10)


class ClockedPausable:
    """A paused call on the test's clock that never ends: each turn takes all its seconds."""

    made: list["ClockedPausable"] = []

    def __init__(self, planner, task, time_limit, clock):
        self.now, self.turns, self.done, self.finished = planner.now, [], False, False
        self.outcome = None
        ClockedPausable.made.append(self)

    def run_for(self, seconds):
        self.now.t += seconds
        self.turns.append(seconds)
        return PlanOutcome(Status.TIMEOUT, None, seconds, None, "paused; its progress is kept")

    def finish(self):  # ended at the loop's end: its costs come now
        self.finished, self.done = True, True
        self.outcome = PlanOutcome(Status.TIMEOUT, None, sum(self.turns), None, "", 123_456, 9.0, 60.0)


class StoppableClocked(SearchBoundClocked):
    stoppable = True


@pytest.mark.parametrize("share", [0.5, 0.75])
def test_a_resumed_full_task_keeps_its_share_of_the_time_after_its_first_turn(train_task, share):
    maze = train_task
    now = SimpleNamespace(t=0.0)
    planner = StoppableClocked(maze, now)
    ClockedPausable.made = []
    ctx = Context(task=maze, given_scores=dict.fromkeys(maze.objects, 0.5), rules=EMPTY_RULES, planner=planner,
                  budget=Budget(search_bound_share=share, full_task_resume=True, cut_retries=0), start=0.0, timeout=100.0,
                  clock=lambda: now.t, cost=Table(maze, 1.0, 5.0), pausable=ClockedPausable)
    ctx.last = growing_sets(maze, 8)[0]
    Grow().run(ctx)
    ctx.finish()
    (run,) = ClockedPausable.made  # one call for the full task, however many turns it had
    assert run.finished
    n = len(maze.objects)
    assert all(size < n for size in planner.sizes)  # the planner itself never saw the full task
    assert run.turns[0] == pytest.approx(share * (100.0 - 1.7))  # its share of the time left, as before
    full = [a for a in ctx.attempts if a.objects == n]
    pruned_after = [a for a in ctx.attempts[ctx.attempts.index(full[0]) + 1:] if a.objects < n]
    assert pruned_after  # pruned sets went on after the full task's first turn
    for before, turn in zip(pruned_after, run.turns[1:]):  # and each was followed by the full task's turn
        assert turn == pytest.approx(min(before.seconds * share / (1 - share), turn))
    assert all("progress is kept" in a.detail for a in full)
    # the call's costs, known at its end, are on its last turn only (not counted once a turn)
    assert [a.ground_operators for a in full] == [None] * (len(full) - 1) + [123_456]
    assert full[-1].search_seconds == 60.0 and "ended unfinished when the loop ended" in full[-1].detail
    assert sum(run.turns) >= share * (100.0 - 1.7) - 1e-6
    assert now.t == pytest.approx(100.0, abs=0.1)  # the time was used to the end


def test_the_engine_takes_the_parameter_and_its_plan_is_valid_on_the_problem():
    from unified_planning.shortcuts import OneshotPlanner  # the engine is registered by importing up_llmflax

    problem = up_problem(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "train_10x10", "problem_301.pddl"))
    with OneshotPlanner(name="llmflax", params={"full_task_resume": True, "search_bound_share": 0.5}) as engine:
        result = engine.solve(problem, timeout=30)
    assert result.plan is not None and up_validate(problem, result.plan)
    assert fd_processes() == [] and fd_temp_dirs() == []
    assert LLMFlaxPlanner(full_task_resume=True).budget.full_task_resume
    assert not LLMFlaxPlanner(full_task_resume=False).budget.full_task_resume  # the default is true: off must reach it

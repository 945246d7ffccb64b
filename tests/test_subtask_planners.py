"""The sub-task planners behind one interface: Fast Downward, Mimir (the ``mimir`` extra) and any
installed unified-planning OneshotPlanner (``up:<engine>``).  Each solves small tasks with plans
both validators accept, reports the unsolvable one, stops at a tight limit, leaves no process
and no folder behind however a call ends, and runs the whole loop."""

from __future__ import annotations

import functools
import glob
import importlib.util
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import threading
import time

import psutil
import pytest

from conftest import DATA, MAZE_DOMAIN, REPO, fd_processes, shared_path, up_problem, up_validate
from up_llmflax.errors import ConfigError
from up_llmflax.planners import PLANNERS, UPEnginePlanner, make_planner
from up_llmflax.planners import child, up_engine
from up_llmflax.planners.fast_downward import FastDownward, parse_plan
from up_llmflax.results import Status
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.validate import check_plan

HAVE_MIMIR = importlib.util.find_spec("pymimir") is not None
needs_mimir = pytest.mark.skipif(not HAVE_MIMIR, reason="pymimir is not installed (the 'mimir' extra)")

#: every planner under test; Mimir's cases are skipped without pymimir
PLANNER_NAMES = ["fast-downward", pytest.param("mimir", marks=needs_mimir), "up:fast-downward"]
CHILD_PLANNERS = [pytest.param("mimir", marks=needs_mimir), "up:fast-downward"]

FIXTURES = {"doors": (DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl"),
            "maze3": (MAZE_DOMAIN, DATA / "maze3" / "problem.pddl"),
            "unsolvable": (DATA / "unsolvable" / "domain.pddl", DATA / "unsolvable" / "problem.pddl")}
HARD = ("benchmarks", "mazenamo", "dev_15x15_hard", "problem_0.pddl")  # every planner grinds on it for minutes

#: the watchdog of planners/reaper.py (one per process, lives as long as the process): not a leftover
WATCHDOG_MARK = "groups, dirs = set(), set()"


def live_children() -> set[int]:
    """Processes descended from this one that are running, the reaper's watchdog left out."""
    out = set()
    for p in psutil.Process().children(recursive=True):
        try:
            if p.status() == psutil.STATUS_ZOMBIE or WATCHDOG_MARK in " ".join(p.cmdline()):
                continue
            out.add(p.pid)
        except psutil.Error:
            continue
    return out


def working_in_temp_dir() -> list[psutil.Process]:
    """Any process on the machine whose command line names this test's temp dir: a planner a
    killed child left behind (it is no descendant of ours any more) would be one."""
    tmp = tempfile.gettempdir()
    out = []
    for p in psutil.process_iter(["cmdline"]):
        try:
            if p.status() != psutil.STATUS_ZOMBIE and tmp in " ".join(p.info["cmdline"] or ()):
                out.append(p)
        except psutil.Error:
            continue
    return out


def our_temp_dirs() -> list[str]:
    """Call folders of any sub-task planner left in this test's temp dir."""
    return glob.glob(os.path.join(tempfile.gettempdir(), "llmflax-*"))


def assert_nothing_left(before: set[int]) -> None:
    deadline = time.monotonic() + 2.0  # a killed process may take a moment to be gone from the table
    while (live_children() - before) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert live_children() - before == set()
    assert fd_processes() == []
    assert working_in_temp_dir() == []
    assert our_temp_dirs() == []


def gone(pid: int, seconds: float = 2.0) -> bool:
    """The process ``pid`` has ended (a zombie waiting for its new parent counts as ended)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                return True
        except psutil.NoSuchProcess:
            return True
        time.sleep(0.05)
    return False


def plan_text(plan) -> str:
    return "\n".join("(" + " ".join(step) + ")" for step in plan)


def fixture_task(name: str):
    return task_from_pddl(*FIXTURES[name])


@pytest.fixture(scope="module")
def hard_task():
    return task_from_pddl(MAZE_DOMAIN, shared_path(*HARD))


# ------------------------------------------------------------------------------- outcomes
@pytest.mark.parametrize("name", PLANNER_NAMES)
@pytest.mark.parametrize("fixture", ["doors", "maze3"])
def test_each_planner_solves_with_a_plan_both_validators_accept(name, fixture):
    task = fixture_task(fixture)
    before = live_children()
    out = make_planner(name).solve(task, 60)
    assert out.status == Status.SOLVED, out.log_tail()
    assert out.exit_code == 0 and 0 < out.seconds < 60
    assert all(isinstance(step, tuple) and all(isinstance(s, str) and s == s.lower() for s in step)
               for step in out.plan)
    assert check_plan(task, out.plan).valid
    problem = up_problem(*FIXTURES[fixture])
    from unified_planning.io import PDDLReader
    assert up_validate(problem, PDDLReader().parse_plan_string(problem, plan_text(out.plan)))
    # every planner's plan of the doors task has the known plan's length (greedy searches agree here)
    if fixture == "doors":
        assert len(out.plan) == len(parse_plan((DATA / "doors" / "plan.txt").read_text()))
    assert out.ground_operators is not None and out.ground_operators > 0
    assert_nothing_left(before)


@pytest.mark.parametrize("name", PLANNER_NAMES)
def test_each_planner_reports_the_unsolvable_fixture_proven_unsolvable(name):
    out = make_planner(name).solve(fixture_task("unsolvable"), 60)
    assert out.status == Status.UNSOLVABLE_PROVEN and out.plan is None, out.log_tail()


@needs_mimir
def test_mimir_says_a_task_unsolvable_in_the_relaxation_is_so_and_costs_are_its_own():
    out = make_planner("mimir").solve(fixture_task("unsolvable"), 60)
    assert out.relaxed_unsolvable  # FF finds the initial state a dead end: no relaxed plan either
    solved = make_planner("mimir").solve(fixture_task("maze3"), 60)
    assert "Num actions: 99" in solved.log and solved.ground_operators == 99
    assert solved.translate_seconds is not None and solved.search_seconds is not None
    assert solved.translate_seconds + solved.search_seconds <= solved.seconds
    assert "(rat r p6)" not in solved.log  # the grounder's atom listing is left out of the log


@needs_mimir
def test_mimir_eager_search_and_bad_options():
    out = make_planner("mimir", search="gbfs-eager").solve(fixture_task("doors"), 60)
    assert out.status == Status.SOLVED and check_plan(fixture_task("doors"), out.plan).valid
    assert "gbfs-eager: solved" in out.log
    with pytest.raises(ConfigError, match="gbfs-lazy, gbfs-eager"):
        make_planner("mimir", search="astar")


@pytest.mark.parametrize("name", PLANNER_NAMES)
def test_a_tight_limit_on_a_hard_task_ends_in_timeout_with_nothing_left(name, hard_task):
    planner = make_planner(name)
    before = live_children()
    t0 = time.monotonic()
    out = planner.solve(hard_task, 1.0)
    elapsed = time.monotonic() - t0
    assert out.status == Status.TIMEOUT and out.plan is None, out.log_tail()
    assert elapsed < 1.0 + 0.6  # Mimir answers at most 0.2 s late; killing and reaping take milliseconds
    assert_nothing_left(before)


@pytest.mark.parametrize("name", CHILD_PLANNERS)
def test_a_set_stop_event_ends_the_call_at_once(name, hard_task):
    planner = make_planner(name)
    before = live_children()
    stop = threading.Event()
    threading.Timer(0.3, stop.set).start()
    t0 = time.monotonic()
    out = planner.solve(hard_task, 30, stop=stop)
    assert out.status == Status.TIMEOUT and time.monotonic() - t0 < 1.5
    assert_nothing_left(before)


@pytest.mark.parametrize("name", CHILD_PLANNERS)
def test_an_exception_in_the_caller_during_the_call_kills_the_child(name, hard_task, monkeypatch):
    planner = make_planner(name)
    before = live_children()
    started = []

    def interrupted(pid, deadline, stop):
        started.append(pid)
        assert psutil.pid_exists(pid)
        time.sleep(0.3)
        raise KeyboardInterrupt

    monkeypatch.setattr(child, "wait_pid", interrupted)
    with pytest.raises(KeyboardInterrupt):
        planner.solve(hard_task, 30)
    assert started and not psutil.pid_exists(started[0])
    assert_nothing_left(before)


@needs_mimir
def test_a_crashing_or_raising_mimir_child_is_an_error_with_its_log(monkeypatch):
    from up_llmflax.planners import mimir

    planner = make_planner("mimir")
    before = live_children()

    def raises(*args):
        print("about to fail", flush=True)
        raise RuntimeError("mimir could not parse this")

    monkeypatch.setattr(mimir, "_search", raises)
    out = planner.solve(fixture_task("doors"), 30)
    assert out.status == Status.ERROR and out.exit_code == child.WORK_FAILED
    assert "RuntimeError: mimir could not parse this" in out.log and "about to fail" in out.log

    monkeypatch.setattr(mimir, "_search", lambda *args: os.kill(os.getpid(), signal.SIGSEGV))
    out = planner.solve(fixture_task("doors"), 30)
    assert out.status == Status.ERROR and out.exit_code == -signal.SIGSEGV
    assert "ended by SIGSEGV" in out.log
    assert_nothing_left(before)


def test_run_forked_reports_exit_codes_results_and_kills_what_the_work_started(tmp_path):
    before = live_children()
    run = child.run_forked(lambda: {"answer": 42}, str(tmp_path), time.monotonic() + 10)
    assert run.result == {"answer": 42} and run.exit_code == 0 and not run.timed_out

    def leaves_a_grandchild():  # a process in the child's group that would outlive it
        return {"pid": subprocess.Popen(["sleep", "60"]).pid}

    run = child.run_forked(leaves_a_grandchild, str(tmp_path), time.monotonic() + 10)
    assert run.exit_code == 0 and gone(run.result["pid"])
    run = child.run_forked(lambda: time.sleep(60) or {}, str(tmp_path), time.monotonic() + 0.3)
    assert run.timed_out and run.result is None and run.exit_code is None and run.seconds < 1.0
    assert live_children() - before == set()


def test_the_up_child_keeps_a_new_session_asked_for_in_its_own_group(tmp_path):
    """UP's PDDL planners start the planner with start_new_session=True; in our child that
    process stays in the child's group, which the kill at the limit reaches."""
    def work():
        up_engine._keep_children_in_our_group()
        proc = subprocess.Popen(["sleep", "60"], start_new_session=True)
        return {"same_group": os.getpgid(proc.pid) == os.getpgid(0), "pid": proc.pid}

    run = child.run_forked(work, str(tmp_path), time.monotonic() + 10)
    assert run.result["same_group"] is True and gone(run.result["pid"])


# ------------------------------------------------------------------------------- names and errors
def test_make_planner_knows_the_registry_and_up_engines_and_lists_them_when_wrong():
    assert isinstance(make_planner("fast-downward"), FastDownward)
    up = make_planner("up:fast-downward")
    assert isinstance(up, UPEnginePlanner) and up.name == "up:fast-downward" and up.engine == "fast-downward"
    with pytest.raises(ConfigError, match=r"no unified-planning OneshotPlanner named 'pyperplan-x'.*"
                                          r"installed: .*up:fast-downward"):
        make_planner("up:pyperplan-x")
    with pytest.raises(ConfigError, match="would run the whole loop"):
        make_planner("up:llmflax")
    with pytest.raises(ConfigError, match=r"unknown sub-task planner 'lama'; choose one of: fast-downward, mimir, "
                                          r"or up:<engine> .*up:fast-downward"):
        make_planner("lama")
    assert "mimir" in PLANNERS.names()


def test_up_engine_params_reach_the_engine():
    out = make_planner("up:fast-downward", params={"fast_downward_search_config": "astar(blind())"}).solve(
        fixture_task("doors"), 60)
    assert out.status == Status.SOLVED and len(out.plan) == 4
    assert "astar(blind())" in out.log  # Fast Downward's driver echoes the search it runs
    with pytest.raises(ConfigError, match="must be a dict"):
        make_planner("up:fast-downward", params=["astar"])


def test_without_pymimir_the_error_names_the_extra_and_importing_the_module_needs_no_pymimir(monkeypatch):
    monkeypatch.setitem(sys.modules, "pymimir", None)  # what an import of a missing package raises
    with pytest.raises(ConfigError, match=r"pip install 'up-llmflax\[mimir\]'"):
        make_planner("mimir")
    with pytest.raises(ConfigError, match=r"up-llmflax\[mimir\]"):
        PLANNERS.create("mimir")
    check = subprocess.run([sys.executable, "-c", "import sys, up_llmflax.planners, up_llmflax.planners.mimir; "
                            "assert 'pymimir' not in sys.modules"], capture_output=True, text=True, cwd=REPO)
    assert check.returncode == 0, check.stderr


# ------------------------------------------------------------------------------- the loop
@pytest.fixture
def up_fd_registered():
    """``up:fast-downward`` in PLANNERS, as planner.py reaches it once it builds planners with
    make_planner (see the report of this change); removed afterwards."""
    PLANNERS.register("up:fast-downward", functools.partial(make_planner, "up:fast-downward"))
    yield
    PLANNERS.unregister("up:fast-downward")


@pytest.mark.slow
@pytest.mark.parametrize("name", [pytest.param("mimir", marks=needs_mimir), "up:fast-downward"])
def test_the_loop_runs_end_to_end_with_each_planner(name, request):
    from up_llmflax.planner import LLMFlaxPlanner

    if name.startswith("up:"):
        request.getfixturevalue("up_fd_registered")
    domain, problem_file = MAZE_DOMAIN, REPO / "domains" / "mazenamo" / "problems" / "10x10_easy_problem_0.pddl"
    task = task_from_pddl(domain, problem_file)
    before = live_children()
    planner = LLMFlaxPlanner(planner=name, rules="manual")
    assert planner.subtask_planner.name == name
    result = planner.solve_task(task, 120)
    assert result.status == Status.SOLVED, result.message
    assert check_plan(task, result.plan).valid
    problem = up_problem(domain, problem_file)
    from unified_planning.io import PDDLReader
    assert up_validate(problem, PDDLReader().parse_plan_string(problem, plan_text(result.plan)))
    assert any(a.status == Status.SOLVED for a in result.attempts)
    assert_nothing_left(before)


@needs_mimir
@pytest.mark.slow
def test_a_killed_process_leaves_no_mimir_child_and_no_folder(tmp_path):
    """SIGKILL runs no handler: the reaper's watchdog kills the forked child's group and removes
    the call's folder."""
    script = textwrap.dedent(f"""
        from up_llmflax.planners import make_planner
        from up_llmflax.task.from_pddl import task_from_pddl
        task = task_from_pddl({str(MAZE_DOMAIN)!r}, {str(shared_path(*HARD))!r})
        make_planner("mimir").solve(task, 120)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], env={**os.environ, "TMPDIR": str(tmp_path)}, cwd=REPO)
    try:
        deadline = time.monotonic() + 60
        child = None
        while child is None and time.monotonic() < deadline:
            kids = [p for p in psutil.Process(proc.pid).children()
                    if WATCHDOG_MARK not in " ".join(p.cmdline()) and p.cmdline()[:2] == [sys.executable, "-c"]]
            if kids and glob.glob(str(tmp_path / "llmflax-mimir-*")):
                child = kids[0]
            time.sleep(0.1)
        assert child is not None, "the Mimir child never started"
        time.sleep(0.5)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        assert psutil.wait_procs([child], timeout=10)[1] == []
        end = time.monotonic() + 10
        while glob.glob(str(tmp_path / "llmflax-*")) and time.monotonic() < end:
            time.sleep(0.1)
        assert glob.glob(str(tmp_path / "llmflax-*")) == []
    finally:
        if proc.poll() is None:
            proc.kill()

"""Whatever ends a process that plans, nothing it started outlives it: SIGINT, SIGTERM and SIGKILL
to ``llmflax solve``, SIGTERM and SIGKILL to a Python process using the engine, the losing engine
of a UP portfolio, and a killed benchmark runner.  Each leaves no Fast Downward process and no
temporary folder behind, and the command line says what happened instead of a traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import psutil
import pytest

from conftest import REPO, is_fast_downward, shared_path

BIG = ("benchmarks", "mazenamo", "dev_15x15_hard", "problem_0.pddl")  # plain FD grinds on it for minutes


def _ours(tmp: Path) -> list[psutil.Process]:
    """Processes working in ``tmp`` (Fast Downward runs in its call's folder there)."""
    out = []
    for p in psutil.process_iter(["cwd", "cmdline"]):
        try:
            cwd = p.info["cwd"] or ""
            cmd = " ".join(p.info["cmdline"] or ())
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        if cwd.startswith(str(tmp)) or str(tmp) in cmd:
            out.append(p)
    return out


def _alive(pid: int) -> bool:
    """True while the process exists and is not a zombie."""
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _leftovers(tmp: Path) -> list[str]:
    return sorted(str(p) for p in tmp.glob("llmflax-*"))


def _wait_for(cond, seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.1)
    return cond()


def _as_from_a_terminal() -> None:
    """SIGINT as a terminal's foreground job has it.  A test run started in the background of a
    non-interactive shell (``pytest &``) has SIGINT ignored, every child inherits that, and Python
    (rightly) keeps an inherited SIG_IGN: Ctrl-C is not meant for background jobs."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(cmd: list[str], tmp: Path) -> subprocess.Popen:
    env = {**os.environ, "TMPDIR": str(tmp)}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
                            preexec_fn=_as_from_a_terminal)
    assert _wait_for(lambda: any(is_fast_downward(p) for p in _ours(tmp) if p.is_running()), 60), \
        "Fast Downward never started"
    time.sleep(0.5)
    return proc


def _solve_cmd() -> list[str]:
    domain = shared_path("benchmarks", "mazenamo", "domain.pddl")
    return [sys.executable, "-m", "up_llmflax.cli", "solve", str(domain), str(shared_path(*BIG)), "--config", "pure",
            "--timeout", "120"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupting_solve_stops_fast_downward_and_says_so(tmp_path, sig):
    proc = _start(_solve_cmd(), tmp_path)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert _wait_for(lambda: not _ours(tmp_path), 10), [p.cmdline() for p in _ours(tmp_path)]
    assert _leftovers(tmp_path) == []


def test_sigkill_of_solve_leaves_no_process_and_no_folder(tmp_path):
    proc = _start(_solve_cmd(), tmp_path)
    proc.kill()
    proc.wait(timeout=10)
    assert _wait_for(lambda: not _ours(tmp_path), 10), [p.cmdline() for p in _ours(tmp_path)]
    assert _wait_for(lambda: not _leftovers(tmp_path), 10), _leftovers(tmp_path)


API = textwrap.dedent("""
    import sys
    from unified_planning.io import PDDLReader
    from unified_planning.shortcuts import OneshotPlanner
    import up_llmflax
    problem = PDDLReader().parse_problem(sys.argv[1], sys.argv[2])
    with OneshotPlanner(name="llmflax", params={"config": "pure"}) as planner:
        planner.solve(problem, timeout=120)
""")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_killed_api_user_leaves_no_fast_downward_behind(tmp_path, sig):
    domain = shared_path("benchmarks", "mazenamo", "domain.pddl")
    proc = _start([sys.executable, "-c", API, str(domain), str(shared_path(*BIG))], tmp_path)
    proc.send_signal(sig)
    proc.wait(timeout=10)
    assert _wait_for(lambda: not _ours(tmp_path), 10), [p.cmdline() for p in _ours(tmp_path)]
    assert _wait_for(lambda: not _leftovers(tmp_path), 10), _leftovers(tmp_path)


PAUSED = textwrap.dedent("""
    import sys, time
    from up_llmflax.planners.fast_downward import FastDownward
    from up_llmflax.planners.gate import PausableCall
    from up_llmflax.task.from_pddl import task_from_pddl
    call = PausableCall(FastDownward(alias="lama-first-typed", grounder="direct"), task_from_pddl(sys.argv[1], sys.argv[2]), 120)
    call.run_for(1.0)
    print(*sorted(call.gate.groups), flush=True)
    time.sleep(120)
""")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_killed_process_leaves_no_paused_fast_downward_behind(tmp_path, sig):
    # a paused full-task call (full_task_resume): its processes wait stopped, and stopped
    # processes must die with their owner as running ones do
    domain = shared_path("benchmarks", "mazenamo", "domain.pddl")
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    proc = subprocess.Popen([sys.executable, "-c", PAUSED, str(domain), str(shared_path(*BIG))], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
    groups = [int(g) for g in proc.stdout.readline().split()]
    assert groups, proc.stderr.read() if proc.poll() is not None else "no process group was paused"
    # SIGSTOP takes effect asynchronously: on a busy machine the status can lag the pause a little
    assert _wait_for(lambda: all(psutil.Process(g).status() == psutil.STATUS_STOPPED for g in groups), 5)
    proc.send_signal(sig)
    proc.wait(timeout=10)
    assert _wait_for(lambda: not any(_alive(g) for g in groups), 10)
    assert _wait_for(lambda: not _ours(tmp_path), 10), [p.cmdline() for p in _ours(tmp_path)]
    assert _wait_for(lambda: not _leftovers(tmp_path), 10), _leftovers(tmp_path)


PORTFOLIO = textwrap.dedent("""
    import sys, time
    from unified_planning.io import PDDLReader
    from unified_planning.shortcuts import OneshotPlanner
    import up_llmflax
    problem = PDDLReader().parse_problem(sys.argv[1], sys.argv[2])
    t0 = time.monotonic()
    with OneshotPlanner(names=["llmflax", "fast-downward"], params=[{"config": "pure"}, {}]) as planner:
        result = planner.solve(problem, timeout=60)
    print(result.engine_name, result.status.name, round(time.monotonic() - t0, 1))
""")


def test_the_losing_engine_of_a_up_portfolio_leaves_nothing_behind(tmp_path):
    # a problem the plain FD engine solves in a second or two: llmflax (here plain FD too, in a
    # slower configuration of its own) may lose; whichever loses is terminated by UP
    domain = shared_path("benchmarks", "mazenamo", "domain.pddl")
    problem = shared_path("benchmarks", "mazenamo", "dev_10x10_easy", "problem_0.pddl")
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", PORTFOLIO, str(domain), str(problem)], env=env, capture_output=True,
                         text=True, timeout=120, cwd=REPO)
    assert out.returncode == 0, out.stderr
    assert "SOLVED" in out.stdout
    assert _wait_for(lambda: not _ours(tmp_path), 10), [p.cmdline() for p in _ours(tmp_path)]
    assert _wait_for(lambda: not _leftovers(tmp_path), 10), _leftovers(tmp_path)


def test_a_killed_benchmark_runner_leaves_no_worker_and_no_job_folder(tmp_path):
    domain = shared_path("benchmarks", "mazenamo", "domain.pddl")
    problems = tmp_path / "problems"
    problems.mkdir()
    (problems / "problem_0.pddl").write_text(shared_path(*BIG).read_text())
    cmd = [sys.executable, str(REPO / "tools" / "bench"), "--domain", str(domain), "--problems", str(problems),
           "--configs", "pure-fd", "--timeout", "100", "-o", str(tmp_path / "out"), "--no-progress"]
    proc = _start(cmd, tmp_path)
    proc.kill()
    proc.wait(timeout=10)
    assert _wait_for(lambda: not _ours(tmp_path), 15), [p.cmdline() for p in _ours(tmp_path)]
    assert _wait_for(lambda: not _leftovers(tmp_path), 15), _leftovers(tmp_path)


def _kill_fast_downward_when_it_starts(tmp: Path, stop) -> None:
    """Kill the first Fast Downward process that works in ``tmp`` (a planner crash, as FD sees it)."""
    while not stop.is_set():
        for p in _ours(tmp):
            try:
                if is_fast_downward(p):
                    time.sleep(0.3)
                    p.kill()
                    return
            except psutil.NoSuchProcess:
                continue
        time.sleep(0.05)


@pytest.mark.slow
def test_soak_200_solves_and_40_killed_ones_grow_nothing_and_leave_nothing(tmp_path, private_tempdir):
    import threading

    from up_llmflax.planner import LLMFlaxPlanner
    from up_llmflax.task.from_pddl import task_from_pddl

    doors = REPO / "tests" / "data" / "doors"
    domain = shared_path("benchmarks", "mazenamo", "domain.pddl")
    hard = shared_path("benchmarks", "mazenamo", "dev_10x10_hard", "problem_0.pddl")
    planner = LLMFlaxPlanner()
    me = psutil.Process()

    def solve_small():
        result = planner.solve_task(task_from_pddl(doors / "domain.pddl", doors / "problem.pddl"), 20)
        assert result.plan is not None, result.message

    for _ in range(10):  # warm-up: imports, caches, the watchdog
        solve_small()
    fds, rss = len(os.listdir("/proc/self/fd")), me.memory_info().rss
    for _ in range(190):
        solve_small()
    # 20 solves in this process whose Fast Downward dies mid-call
    pure = LLMFlaxPlanner(config="pure")
    task = task_from_pddl(domain, hard)
    for _ in range(20):
        stop = threading.Event()
        killer = threading.Thread(target=_kill_fast_downward_when_it_starts, args=(private_tempdir, stop))
        killer.start()
        result = pure.solve_task(task, 30)
        stop.set()
        killer.join()
        assert result.plan is None and result.status == "error", result.status
    # 20 solves in processes of their own, SIGKILLed while Fast Downward runs
    for _ in range(20):
        proc = _start(_solve_cmd(), tmp_path)
        proc.kill()
        proc.communicate(timeout=10)
    assert _wait_for(lambda: not _ours(tmp_path) and not _ours(private_tempdir), 15), \
        [p.cmdline() for p in _ours(tmp_path) + _ours(private_tempdir)]
    assert _wait_for(lambda: not _leftovers(tmp_path) and not _leftovers(private_tempdir), 15), \
        _leftovers(tmp_path) + _leftovers(private_tempdir)
    fds_after, rss_after = len(os.listdir("/proc/self/fd")), me.memory_info().rss
    assert fds_after <= fds * 1.05, (fds, fds_after)
    assert rss_after <= rss * 1.05, (rss / 2**20, rss_after / 2**20)

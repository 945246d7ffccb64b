"""A lead search run first on the full task for a share of its call's time (``fd_lead``)."""

from __future__ import annotations

import sys
import threading
import time

import pytest

from conftest import DATA, MAZE_DOMAIN, fd_processes, fd_temp_dirs, up_problem, up_validate
from up_llmflax.errors import ConfigError
from up_llmflax.loop import Budget, Context
from up_llmflax.planner import DEFAULTS, LLMFlaxPlanner
from up_llmflax.planners import PlanOutcome, SubtaskPlanner
from up_llmflax.planners import fast_downward as fd
from up_llmflax.planners import gate
from up_llmflax.results import Status
from up_llmflax.rules import EMPTY_RULES
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.validate import check_plan

DOORS = (DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")
#: a search that ends at once without settling anything: a cost bound of 1 keeps it at the initial
#: state, "unsolvable within the bound" (exit code 13; the planner refuses it by name, so tests set it by hand)
STUCK = ["--search", "eager_greedy([ff()],bound=1)"]


def _up_valid(plan) -> bool:
    from unified_planning.io import PDDLReader

    problem = up_problem(*DOORS)
    text = "\n".join(f"({' '.join(step)})" for step in plan)
    return up_validate(problem, PDDLReader().parse_plan_string(problem, text))


def test_a_run_with_cpu_seconds_ends_there_not_at_its_deadline(tmp_path):
    with open(tmp_path / "log", "wb") as log_file:
        t0 = time.monotonic()
        code, timed_out = fd._run([sys.executable, "-c", "while True: pass"], str(tmp_path), log_file,
                                  time.monotonic() + 30, cpu_seconds=1)
        seconds = time.monotonic() - t0
    assert not timed_out and code is not None and code != 0  # ended by SIGXCPU, not by the deadline
    assert seconds < 15
    # a sleeper uses no CPU seconds: it runs to its deadline
    with open(tmp_path / "log2", "wb") as log_file:
        code, timed_out = fd._run([sys.executable, "-c", "import time; time.sleep(30)"], str(tmp_path), log_file,
                                  time.monotonic() + 1.5, cpu_seconds=1)
    assert timed_out and code is None


def test_a_paused_run_keeps_its_cpu_seconds(tmp_path):
    # a paused full-task call (full_task_resume) stops its processes: the lead's limit is in CPU
    # seconds, so a pause of 3 s uses none of its 2 s
    pausing = gate.Gate()
    result = {}

    def work():
        with gate.gated(pausing), open(tmp_path / "log", "wb") as log_file:
            t0 = time.monotonic()
            result["out"] = fd._run([sys.executable, "-c", "while True: pass"], str(tmp_path), log_file,
                                    time.monotonic() + 60, cpu_seconds=2)
            result["seconds"] = time.monotonic() - t0

    thread = threading.Thread(target=work)
    thread.start()
    time.sleep(0.5)
    pausing.close()
    time.sleep(3)
    pausing.open()
    thread.join(60)
    code, timed_out = result["out"]
    assert not timed_out and code is not None and code != 0  # ended at its CPU limit
    assert result["seconds"] > 3.0  # 2 CPU seconds and a 3 s pause: it waited stopped


@pytest.mark.parametrize("grounder", fd.GROUNDERS)
def test_the_lead_settles_what_the_main_search_cannot(grounder):
    task = task_from_pddl(*DOORS)
    planner = fd.FastDownward(alias=None, search="astar(blind())", grounder=grounder, lead="astar(blind())")
    planner.search_args = STUCK
    assert planner.solve(task, 20, searches=fd.MAIN).exit_code == 13  # the main search alone settles nothing
    out = planner.solve(task, 20, searches=fd.LEAD)
    assert out.status == Status.SOLVED, out.log[-800:]
    assert out.settled_by == fd.LEAD
    assert check_plan(task, out.plan).valid and _up_valid(out.plan)
    assert f"{fd.LEAD_LINE} (astar(blind())): settled the task" in out.log
    assert out.ground_operators is not None and out.search_seconds is not None
    assert fd_processes() == [] and fd_temp_dirs() == []


def test_a_lead_that_settles_nothing_leaves_the_task_to_the_main_search():
    task = task_from_pddl(*DOORS)
    planner = fd.FastDownward(grounder="direct", alias="lama-first", lead="astar(blind())")
    planner.lead = STUCK[1]
    out = planner.solve(task, 20, searches=fd.LEAD)
    assert out.status == Status.SOLVED and out.settled_by is None
    assert check_plan(task, out.plan).valid
    assert f"{fd.LEAD_LINE} ({STUCK[1]}): did not settle the task in" in out.log
    assert fd_processes() == [] and fd_temp_dirs() == []


def test_the_lead_runs_only_when_asked_for():
    task = task_from_pddl(*DOORS)
    planner = fd.FastDownward(grounder="direct", alias="lama-first", lead="astar(blind())")
    assert planner.leads
    out = planner.solve(task, 20)
    assert out.status == Status.SOLVED and fd.LEAD_LINE not in out.log and out.settled_by is None
    plain = fd.FastDownward(grounder="direct", alias="lama-first")
    assert not plain.leads
    out = plain.solve(task, 20, searches=fd.LEAD)  # asked for, none configured: the main search alone
    assert out.status == Status.SOLVED and fd.LEAD_LINE not in out.log


def test_a_lead_share_of_the_time_in_cpu_seconds(monkeypatch, tmp_path):
    seen = []

    def fake_run(cmd, cwd, log_file, deadline, stdin=None, tick=None, cpu_seconds=None):
        seen.append((cmd, round(deadline - time.monotonic()), cpu_seconds))
        return 23, False  # out of time: settles nothing

    monkeypatch.setattr(fd, "_run", fake_run)
    planner = fd.FastDownward(grounder="direct", alias="lama-first", lead="cea-typed", lead_share=0.25)
    sas = tmp_path / "output.sas"
    sas.write_text("")
    with open(tmp_path / "log", "wb") as log_file:
        code, timed_out, _, by = planner._search(str(tmp_path), str(tmp_path / "plan"), log_file,
                                                 time.monotonic() + 40, planner.search_args, None, fd.LEAD)
    assert (code, timed_out, by) == (23, False, None)
    (lead_cmd, lead_left, lead_cpu), (main_cmd, main_left, main_cpu) = seen
    assert fd.SEARCH_ALIASES["cea-typed"] in lead_cmd and lead_cpu == 10 and lead_left == 40
    assert fd.SEARCH_ALIASES["cea-typed"] not in main_cmd and main_cpu is None and main_left == 40


def test_the_planner_takes_a_lead_by_name_and_refuses_a_bad_one():
    assert DEFAULTS["fd_lead"] is None and LLMFlaxPlanner().subtask_planner.lead is None
    planner = LLMFlaxPlanner(fd_lead="cea-typed", fd_lead_share=0.3)
    assert planner.subtask_planner.lead == fd.SEARCH_ALIASES["cea-typed"]
    assert planner.subtask_planner.lead_share == 0.3
    task = task_from_pddl(*DOORS)
    res = planner.solve_task(task, timeout=20)
    assert res.status == Status.SOLVED and check_plan(task, res.plan).valid
    assert fd_processes() == [] and fd_temp_dirs() == []


@pytest.mark.parametrize("params, message", [
    ({"fd_lead": "astar(blnd())"}, "fd_lead: Fast Downward refuses 'astar\\(blnd\\(\\)\\)'"),
    ({"fd_lead": 3}, "fd_lead: expected a Fast Downward search configuration, one of ours"),
    ({"fd_lead": " "}, "fd_lead: expected"),
    ({"fd_lead": "cea-typed", "fd_lead_share": 0}, "fd_lead_share: expected a share of a call's time above 0 and below 1, got 0"),
    ({"fd_lead": "cea-typed", "fd_lead_share": 1.0}, "fd_lead_share: .* got 1.0"),
    ({"fd_lead": "cea-typed", "fd_lead_share": True}, "fd_lead_share: .* got True"),
    ({"fd_lead": "cea-typed", "fd_lead_share": "0.2"}, "fd_lead_share: .* got '0.2'"),
])
def test_a_bad_lead_is_refused_by_name(params, message):
    with pytest.raises(ConfigError, match=message):
        LLMFlaxPlanner(**params)


# ---------------------------------------------------------------- the loop's choice of searches


class LeadingPlanner(SubtaskPlanner):
    """Records which searches each call asked for; answers with a time-out, the last call with a plan."""

    name = "leading"
    leads = True

    def __init__(self, races=False):
        self.races, self.asked = races, []

    def solve(self, task, time_limit, **options):
        self.asked.append(options.get("searches"))
        return PlanOutcome(Status.TIMEOUT, None, 0.1, None, "", ground_operators=100, translate_seconds=0.01,
                           search_seconds=0.05, settled_by=fd.LEAD if len(self.asked) == 3 else None)


@pytest.mark.parametrize("races, pruned", [(False, None), (True, fd.RACE)])
def test_the_loop_asks_for_the_lead_on_the_full_task_only(races, pruned):
    task = task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    planner = LeadingPlanner(races)
    ctx = Context(task=task, given_scores={}, rules=EMPTY_RULES, planner=planner,
                  budget=Budget(full_task_resume=False), start=time.monotonic(), timeout=60.0)
    small = task.restrict(frozenset(sorted(task.objects)[:3]) | task.protected_objects)
    for t in (small, task, task):
        ctx.plan_on("step1", t, ctx.deadline)
    assert planner.asked == [pruned, fd.LEAD, fd.LEAD]  # a planner without a companion gets no ``searches``
    assert "lead" not in ctx.attempts[1].detail
    assert "settled by the lead search" in ctx.attempts[2].detail

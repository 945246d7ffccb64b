"""The Fast Downward runner: outcomes, the wall-clock limit, process groups and temp dirs."""

from __future__ import annotations

import time

import pytest

from conftest import DATA, MAZE_DOMAIN, fd_processes, fd_temp_dirs, shared_path
from up_llmflax.planners import fast_downward as fd
from up_llmflax.results import Status
from up_llmflax.errors import ConfigError
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.to_pddl import domain_pddl, problem_pddl
from up_llmflax.task.validate import check_plan


def texts(domain, problem):
    t = task_from_pddl(domain, problem)
    return domain_pddl(t), problem_pddl(t)


@pytest.fixture(params=[True, False], ids=["forked-translator", "translator-process"])
def planner(request):
    """Fast Downward with its translator in a fork of this process (the default) and in a fresh Python."""
    return fd.FastDownward(fork_translator=request.param)


def test_found_plan_is_parsed(planner):
    out = planner.plan(*texts(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl"), 20)
    assert out.status == Status.SOLVED and out.exit_code == 0
    assert out.plan == (("move", "h", "a"), ("pick", "red", "a"), ("unlock", "red", "a", "b"), ("move", "a", "b"))
    assert "Solution found" in out.log
    assert fd_temp_dirs() == []


def test_unsolvable_is_proven(planner):
    out = planner.plan(*texts(DATA / "unsolvable" / "domain.pddl", DATA / "unsolvable" / "problem.pddl"), 20)
    assert out.status == Status.UNSOLVABLE_PROVEN and out.proven


def test_timeout_kills_the_whole_process_group_and_cleans_up(planner):
    d, p = texts(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "dev_15x15_hard", "problem_0.pddl"))
    t0 = time.monotonic()
    out = planner.plan(d, p, 1.0)
    elapsed = time.monotonic() - t0
    assert out.status == Status.TIMEOUT and out.plan is None
    assert elapsed < 5.0  # generous: the limit is 1 s, killing is immediate
    assert fd_processes() == []
    assert fd_temp_dirs() == []


def test_broken_pddl_is_an_error_with_the_log_kept(planner):
    out = planner.plan("(define (domain x) (:predicates (p)) (:action a :parameters () :precondition (q) :effect (p)))",
                       "(define (problem y) (:domain x) (:init) (:goal (p)))", 20)
    assert out.status == Status.ERROR and out.exit_code not in (0, None)
    assert out.log_tail()


def test_the_forked_translator_translates_as_the_translator_process_does():
    """Same operators, same plan, same log lines the cost model reads; and a parse error is one."""
    d, p = texts(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl")
    forked, process = fd.FastDownward(fork_translator=True), fd.FastDownward(fork_translator=False)
    assert forked.fork_translator and not process.fork_translator
    a, b = forked.plan(d, p, 30), process.plan(d, p, 30)
    assert a.status == b.status == Status.SOLVED and a.plan == b.plan
    assert a.ground_operators == b.ground_operators and a.ground_operators > 0
    assert "Translator operators:" in a.log and "Done!" in a.log
    bad = forked.plan("(define (domain x) (:predicates (p))", "(define (problem y) (:domain x) (:init) (:goal (p)))", 20)
    assert bad.status == Status.ERROR and bad.exit_code == fd.TRANSLATE_INPUT_ERROR and bad.log_tail()
    assert fd_processes() == [] and fd_temp_dirs() == []


def test_another_python_gets_a_translator_process_and_a_bad_switch_is_refused():
    assert not fd.FastDownward(python="/usr/bin/env").fork_translator  # not this interpreter: no fork
    with pytest.raises(ConfigError, match="fd_fork_translator"):
        fd.FastDownward(fork_translator="yes")


def test_no_time_left_means_no_process():
    out = fd.FastDownward().plan("", "", 0.0)
    assert out.status == Status.TIMEOUT and out.exit_code is None


def test_alias_and_search_are_exclusive_and_an_unknown_alias_is_refused_at_once():
    with pytest.raises(ConfigError, match="not both"):
        fd.FastDownward(alias="lama-first", search="astar(blind())")
    with pytest.raises(ConfigError, match="no alias 'lama-frist'.*lama-first"):
        fd.FastDownward(alias="lama-frist")


@pytest.mark.parametrize("name", sorted(fd.SEARCH_ALIASES))
def test_our_named_search_configurations_run_like_fd_aliases(name):
    # FD parses each one (a typo in the string would make it refuse the tiny task), it plans on
    # the translator's and on our grounding's input, and it is listed beside FD's own aliases
    planner = fd.FastDownward(alias=name)
    assert planner.search_args == ["--search", fd.SEARCH_ALIASES[name]]
    planner._check_search(fd.SEARCH_ALIASES[name], "fd_alias")
    task = task_from_pddl(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")
    for grounder in fd.GROUNDERS:
        out = fd.FastDownward(alias=name, grounder=grounder).solve(task, 20)
        assert out.status == Status.SOLVED and check_plan(task, out.plan).valid, (grounder, out.log[-500:])
    # an alias, not a search string of the user's: tasks with costs get LAMA's cost+1 like lama-first
    assert "cost_type=plusone" in " ".join(planner.cost_search_args())
    # and the driver, when a caller goes through it, gets it as its search options
    cmd = planner.command("d.pddl", "p.pddl", "plan")
    assert "--alias" not in cmd and cmd[-2:] == ["--search", fd.SEARCH_ALIASES[name]]
    with pytest.raises(ConfigError, match=f"no alias 'lama-frist'.*{name}"):
        fd.FastDownward(alias="lama-frist")


def test_search_configuration_and_anytime_plans(tmp_path):
    d, p = texts(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")
    out = fd.FastDownward(alias=None, search="astar(blind())").plan(d, p, 20)
    assert out.status == Status.SOLVED and len(out.plan) == 4
    # anytime: on a task this small lama runs all its searches to the end within a second, leaving
    # numbered plan files, of which the last (best) is read
    out = fd.FastDownward(alias="lama").plan(d, p, 20)
    assert out.status == Status.SOLVED and out.exit_code == 0 and len(out.plan) == 4


def test_an_anytime_search_cut_off_by_the_limit_returns_the_plan_it_found():
    # lama finds a first plan of this logistics task within half a second and then searches for
    # cheaper ones for minutes (still searching after 150 s when measured): 5 s certainly cuts it off
    task = task_from_pddl(shared_path("benchmarks", "ipc", "logistics", "domain.pddl"),
                          shared_path("benchmarks", "ipc", "logistics", "task28.pddl"))
    out = fd.FastDownward(alias="lama").plan(domain_pddl(task), problem_pddl(task), 5.0)
    assert out.exit_code is None and out.seconds >= 5.0  # cut off by the limit, not finished
    assert "Solution found - keep searching" in out.log
    assert out.status == Status.SOLVED and out.plan and check_plan(task, out.plan).valid
    assert fd_processes() == []
    assert fd_temp_dirs() == []


def test_parse_plan_ignores_comments_and_case():
    assert fd.parse_plan("(Move H A)\n; cost = 1 (unit cost)\n\n(pick red a) ; note\n") == (
        ("move", "h", "a"), ("pick", "red", "a"))


@pytest.mark.parametrize("fork", [True, False])
def test_prepare_imports_the_forked_translator_before_the_first_call(fork):
    """The engine's ``prepare`` (which the bench calls before its clock) loads the translator once
    per process when it runs forked; a translator process needs nothing loaded here."""
    from up_llmflax.planner import LLMFlaxPlanner

    fd._translator.cache_clear()
    planner = LLMFlaxPlanner(config="pure", fd_fork_translator=fork)
    planner.prepare(task_from_pddl(MAZE_DOMAIN, DATA / "maze3" / "problem.pddl"))
    assert fd._translator.cache_info().currsize == (1 if fork else 0)

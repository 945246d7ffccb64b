"""``llmflax solve`` from the shell: plan on stdout or in a file, stages in the log, exit codes."""

from __future__ import annotations

import subprocess
import sys

from conftest import DATA, MAZE_DOMAIN, REPO, up_problem, up_validate


def run(*args):
    return subprocess.run([sys.executable, "-m", "up_llmflax.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=REPO)


def test_solve_prints_the_plan_and_logs_stages_with_timings():
    out = run("solve", MAZE_DOMAIN, DATA / "maze3" / "problem.pddl", "--timeout", "20", "-v")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert lines and all(line.startswith("(") and line.endswith(")") for line in lines)
    # maze3 is small enough to be planned whole first; the log shows that attempt with its costs
    assert "pure:" in out.stderr and "objects ->" in out.stderr and "ops, translate" in out.stderr
    assert "solved by" in out.stderr


def test_plan_file_is_written_and_valid(tmp_path):
    plan_file = tmp_path / "plan.txt"
    out = run("solve", DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl", "--plan-file", plan_file)
    assert out.returncode == 0 and out.stdout == ""
    from unified_planning.io import PDDLReader

    problem = up_problem(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")
    assert up_validate(problem, PDDLReader().parse_plan(problem, str(plan_file)))


def test_unsolvable_and_bad_input_exit_codes(tmp_path):
    out = run("solve", DATA / "unsolvable" / "domain.pddl", DATA / "unsolvable" / "problem.pddl")
    assert out.returncode == 3 and "unsolvable_proven" in out.stderr
    broken = tmp_path / "broken.pddl"
    broken.write_text("(define (problem x) (:domain mazenamo) (:objects r - robot")
    out = run("solve", MAZE_DOMAIN, broken)
    assert out.returncode == 1 and str(broken) in out.stderr and "cannot parse the problem" in out.stderr
    out = run("solve", MAZE_DOMAIN, DATA / "maze3" / "problem.pddl", "--rules", tmp_path / "none.json")
    assert out.returncode == 1 and "none.json" in out.stderr and "cannot read file" in out.stderr


def test_engine_parameters_without_an_option_go_through_param():
    # full_first_seconds=0 keeps maze3 from being planned whole first: the log shows Step 1 instead
    out = run("solve", MAZE_DOMAIN, DATA / "maze3" / "problem.pddl", "--timeout", "20", "-v",
              "--param", "full_first_seconds=0", "--param", "partial_rings=false")
    assert out.returncode == 0, out.stderr
    assert "pure:" not in out.stderr and "step1:" in out.stderr
    for bad, message in [("gamma=fast", "gamma: must be a number"), ("nonsense=1", "unknown parameter(s) 'nonsense'"),
                         ("scorer=relaxed", "--param scorer: has its own option, --scorer"),
                         ("gamma", "--param 'gamma': expected KEY=VALUE")]:
        out = run("solve", MAZE_DOMAIN, DATA / "maze3" / "problem.pddl", "--param", bad)
        assert out.returncode == 1 and message in out.stderr, (bad, out.stderr)


def test_key_value_options_read_json_else_text():
    from up_llmflax.cli.common import key_value
    from up_llmflax.errors import ConfigError

    assert key_value("full-task-factor=3", ConfigError) == ("full_task_factor", 3)
    assert key_value("partial_rings=false", ConfigError) == ("partial_rings", False)
    assert key_value("fd_translate_options=[\"--a\", \"0\"]", ConfigError) == ("fd_translate_options", ["--a", "0"])
    assert key_value("scorer=relaxed", ConfigError) == ("scorer", "relaxed")
    assert key_value("x=a=b", ConfigError) == ("x", "a=b")


def test_gen_problems_names_a_param_without_a_value(tmp_path):
    out = run("gen-problems", "--size", "6", "--param", "walls", "-o", tmp_path / "gen")
    assert out.returncode == 1 and "--param 'walls': expected KEY=VALUE" in out.stderr, out.stderr

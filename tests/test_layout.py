"""The house rules of the layout: floors enforced by import-linter, registries open to other
packages through entry points, one exception root, and a wheel that works outside the checkout."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

from conftest import REPO

BIN = Path(sys.executable).parent


def test_the_floors_contract_is_kept():
    out = subprocess.run([str(BIN / "lint-imports"), "--no-cache"], cwd=REPO, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0 and "KEPT" in out.stdout, out.stdout + out.stderr


def test_every_error_of_the_project_has_one_root():
    import up_llmflax.errors as errors

    classes = [c for c in vars(errors).values() if isinstance(c, type) and issubclass(c, Exception)]
    assert len(classes) > 15
    assert all(issubclass(c, errors.LLMFlaxError) for c in classes)
    assert not issubclass(errors.LLMError, errors.RuleGenError)  # raised at planning time too


TOY = '''
from scorers import Scorer, Scores


class ToyScorer(Scorer):
    """Scores objects by the length of their names: a plug-in from another package."""

    name = "toy"

    def __init__(self, scale: float = 0.1):
        super().__init__()
        self.scale = scale

    def _score(self, task, time_limit):
        return Scores({o: min(1.0, self.scale * len(o)) for o in task.objects}, {"scale": self.scale})
'''


def _toy_package(root: Path) -> dict:
    """A package ``toyscorer`` with an entry point in group llmflax.scorers, importable from ``root``."""
    (root / "toyscorer").mkdir()
    (root / "toyscorer" / "__init__.py").write_text(TOY)
    dist = root / "toy_scorer-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-scorer\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[llmflax.scorers]\ntoy = toyscorer:ToyScorer\n")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), str(REPO)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    return env


def test_a_scorer_from_another_package_is_found_by_its_entry_point(tmp_path):
    env = _toy_package(tmp_path)
    code = textwrap.dedent(f"""
        import scorers
        from up_llmflax.planner import LLMFlaxPlanner
        from up_llmflax.task.from_pddl import task_from_pddl
        from up_llmflax.task.validate import check_plan
        assert "toy" in scorers.SCORERS.names(), scorers.SCORERS.names()
        task = task_from_pddl({str(REPO / 'domains/mazenamo/domain.pddl')!r},
                              {str(REPO / 'tests/data/maze3/problem.pddl')!r})
        # full_first_seconds=0: maze3 is so small that the cheap full-task try solves it before any step
        # asks for scores (scoring is lazy), and this test is about the scorer
        res = LLMFlaxPlanner(scorer="toy", scorer_options={{"scale": 0.2}}, rules="manual",
                             full_first_seconds=0).solve_task(task, 30)
        assert res.scorer == "toy" and res.plan is not None and check_plan(task, res.plan).valid, res.trace()
        assert "scale=0.2" in res.attempts[0].detail
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
    # and the command line offers it
    out = subprocess.run([sys.executable, "-m", "up_llmflax.cli", "solve", "--help"], env=env, capture_output=True,
                         text=True, timeout=60)
    assert "toy" in out.stdout


def test_a_plugin_may_not_take_a_built_in_name_and_a_broken_one_is_named(tmp_path):
    env = _toy_package(tmp_path)
    dist = tmp_path / "toy_scorer-0.1.dist-info"
    (dist / "entry_points.txt").write_text("[llmflax.scorers]\nuniform = toyscorer:ToyScorer\n"
                                           "broken = toyscorer.nope:Missing\n")
    code = textwrap.dedent("""
        import logging, scorers
        logging.basicConfig(level=logging.WARNING)
        assert scorers.get_scorer("uniform").name == "uniform"
        try:
            scorers.get_scorer("broken")
        except scorers.ScorerError as exc:
            print(exc)
    """)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "taken by a built-in one" in out.stderr
    assert "scorer 'broken' cannot be loaded (from the package toy-scorer" in out.stdout


@pytest.mark.slow
def test_the_wheel_installs_outside_the_checkout_and_solves_with_the_shipped_gnn(tmp_path):
    wheels = tmp_path / "wheels"
    out = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                          str(wheels), str(REPO)], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    [wheel] = wheels.glob("*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for domain in ("mazenamo", "sokomindplus", "difficultlogistics"):
        assert f"domains/{domain}/models/gnn.npz" in names and f"domains/{domain}/models/gnn.meta.json" in names
        assert f"domains/{domain}/rules/manual.json" in names and f"domains/{domain}/domain.pddl" in names
    assert "up_llmflax/rules/schema/rules.schema.json" in names
    assert not any(n.endswith(".plans.json") or n.startswith("tests/") for n in names)

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    vpy = venv / "bin" / "python"
    site = subprocess.run([str(vpy), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    deps = subprocess.run([sys.executable, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    Path(site, "dependencies.pth").write_text(deps + "\n")  # torch & co from the test environment, not our code
    out = subprocess.run([str(vpy), "-m", "pip", "install", "--no-deps", "--force-reinstall", "-q", str(wheel)], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = subprocess.run([str(vpy), "-c", "import domains, up_llmflax; print(domains.__file__); "
                            "print(up_llmflax.__file__)"], cwd=work, env=env, capture_output=True, text=True)
    assert where.returncode == 0 and all(line.startswith(site) for line in where.stdout.split()), where.stdout
    shipped = Path(site) / "domains" / "mazenamo"
    out = subprocess.run([str(venv / "bin" / "llmflax"), "solve", str(shipped / "domain.pddl"),
                          str(shipped / "problems" / "10x10_easy_problem_0.pddl"), "--scorer", "gnn", "--timeout", "60",
                          "-v"], cwd=work, env=env, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    assert "with gnn" in out.stderr and "rules:" in out.stderr and out.stdout.startswith("(")
    shutil.rmtree(venv, ignore_errors=True)


def test_the_readme_documents_every_engine_parameter():
    """Every key of the engine's ``params`` has a row in the README's parameter table."""
    import re

    from up_llmflax.planner import DEFAULTS

    readme = (REPO / "README.md").read_text(encoding="utf-8")
    section = readme[readme.index("## Parameters"):]
    section = section[:section.index("\n## ", 1)]
    # a row's first cell names one or more parameters: | `name` | or | `a`, `b` | or | `a` / `b` |
    names = {n for line in section.splitlines() if line.startswith("| `")
             for n in re.findall(r"`([a-z_0-9]+)`", line.split("|")[1])}
    assert sorted(k for k in DEFAULTS if k not in names) == []


def test_the_command_line_does_not_load_unified_planning_engines_and_the_engine_is_still_found():
    """UP's engine factory imports every engine and their dependencies (seconds); ``llmflax solve``
    never needs it, so importing the CLI leaves it unloaded; a UP environment made later, global
    or not, has ``llmflax`` all the same."""
    code = textwrap.dedent("""
        import sys
        import up_llmflax.cli
        from up_llmflax.planners import make_planner
        make_planner("fast-downward")
        print("engines loaded:", "unified_planning.engines" in sys.modules)
        from unified_planning.environment import Environment
        from unified_planning.shortcuts import get_environment
        print("global:", "llmflax" in get_environment().factory.engines)
        print("new:", "llmflax" in Environment().factory.engines)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[:3] == ["engines loaded: False", "global: True", "new: True"], out.stdout

"""UP's own engine report (``up_test_cases/report.py``, oneshot mode) on ``llmflax``, with
``fast-downward`` beside it as a reference.

The report runs through ``tests/up_report_support.py`` (the README's command), which runs
report.py unchanged after registering the engine and choosing the case packages that the
unified-planning 1.3.0 wheel can build (see its docstring).  The verdicts are report.py's own
(``check_result``: UP's validator on every plan); this file reads them back and checks them
against what ``tests/test_up_cases.py`` expects of the same cases.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
import uuid
from collections import Counter
from pathlib import Path

import psutil
import pytest
from unified_planning.engines import Engine, PlanGenerationResult
from unified_planning.engines import PlanGenerationResultStatus as UPStatus
from unified_planning.engines.mixins.oneshot_planner import OneshotPlannerMixin
from unified_planning.plans import SequentialPlan

import up_report_support as support
from conftest import REPO, fd_processes
from up_llmflax.engine import LLMFlaxEngine

TESTS = Path(__file__).resolve().parent
SUPPORT = TESTS / "up_report_support.py"
MARK = "LLMFLAX_UP_REPORT_RUN"  # set in the report's environment: its descendants inherit it

#: report.py's default packages load the PDDL-backed modules too, and fail on the first one
PDDL_ASSERTION = "AssertionError: Detected 0 domains, only 1 is accepted"


def _marked(mark: str) -> list[psutil.Process]:
    """Processes still alive that were started (directly or not) by the run tagged ``mark``."""
    out = []
    for p in psutil.process_iter():
        try:
            if p.environ().get(MARK) == mark and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            continue
    return out


def _run(args: list[str], tmp: Path, timeout: float = 600, env_extra: dict | None = None):
    """Run ``args`` (a Python command line) in a subprocess tagged with a fresh mark, its temporary
    files in ``tmp``; return (completed process, mark)."""
    mark = uuid.uuid4().hex
    env = {**os.environ, MARK: mark, "TMPDIR": str(tmp), "PYTHONPATH": str(TESTS), **(env_extra or {})}
    proc = subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=REPO, env=env,
                          timeout=timeout)
    return proc, mark


def _cases_module():
    """tests/test_up_cases.py, which builds UP's cases itself (imported when needed: a subprocess
    importing this file for its broken engines need not build them)."""
    import test_up_cases

    return test_up_cases


def _up_ini_home(tmp: Path) -> str:
    """A home folder whose ``up.ini`` (UP's configuration file) declares the engine, so that
    report.py run as a script finds it without ``import up_llmflax``."""
    home = tmp / "home"
    home.mkdir(exist_ok=True)
    (home / "up.ini").write_text("[engine llmflax]\nmodule_name: up_llmflax.engine\nclass_name: LLMFlaxEngine\n")
    return str(home)


def _assert_nothing_left(mark: str, tmp: Path) -> None:
    deadline = time.monotonic() + 10  # our watchdog notices its parent's end within a second or so
    while (left := _marked(mark)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert [p.cmdline() for p in left] == []
    assert fd_processes() == []
    assert list(tmp.glob("llmflax-fd-*")) == []


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The README's command, once for the module: ``llmflax`` and ``fast-downward``, oneshot."""
    tmp = tmp_path_factory.mktemp("up-report")
    proc, mark = _run([str(SUPPORT), "llmflax", "fast-downward", "-m", "oneshot"], tmp)
    return proc, support.parse(proc.stdout), mark, tmp


@pytest.mark.slow
def test_the_report_completes_without_errors_and_leaves_nothing_behind(run):
    proc, report, mark, tmp = run
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]  # report.py exits 1 on any error
    assert "Oneshot errors" not in proc.stdout and report.errors == []
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert report.engines == ["llmflax", "fast-downward"]
    assert len(report.cases) == len(set(report.cases))
    # every error report.py lists is one the parser read as an error, and the other way round
    assert {(r.engine, r.case) for r in report.rows if r.kind == "error"} == set(report.errors)
    _assert_nothing_left(mark, tmp)


@pytest.mark.slow
def test_llmflax_solves_every_case_of_a_kind_it_claims_with_a_valid_plan(run):
    _, report, _, _ = run
    test_up_cases = _cases_module()
    rows = {support.case_id(r.case): r for r in report.of("llmflax")}
    # the same cases as tests/test_up_cases.py: report.py loads them, test_up_cases builds them itself
    assert {support.case_id(c) for c in report.cases} == set(test_up_cases.CASES)
    assert set(rows) == set(test_up_cases.SUPPORTED)  # report.py runs the engine on what it supports
    for name, row in rows.items():
        solvable = test_up_cases.CASES[name][1]
        expected = "valid" if solvable else "unsolvable"
        assert row.kind == expected, (name, row)
        if solvable:
            assert row.status == "SOLVED_SATISFICING", (name, row)  # UP's check: no optimality claimed
        else:
            assert row.status in ("UNSOLVABLE_PROVEN", "UNSOLVABLE_INCOMPLETELY"), (name, row)


@pytest.mark.slow
def test_the_figures_are_in_the_expected_range(run):
    _, report, _, _ = run
    per = support.counts(report, "llmflax")
    total = sum(per.values(), Counter())
    # at least the cases of unified-planning 1.3.0 (as tests/test_up_cases.py says), all of them judged
    assert total["run"] >= 26 and total["unsupported"] >= 88, total
    assert total["valid"] + total["unsolvable"] == total["run"]
    assert total["unsolvable"] >= 1  # builtin.classical.basic_problems' "basic unsolvable"
    for bad in ("error", "warning", "timeout", "refused", "no plan"):
        assert total[bad] == 0, (bad, total)
    assert per["classical"]["run"] == per["classical"]["cases"]  # every classical case of UP's own
    assert per["examples"]["run"] >= 21
    for other in ("hierarchical", "multiagent", "numeric", "tamp"):  # kinds we do not claim
        assert per[other]["run"] == 0 and per[other]["unsupported"] >= 1, (other, per[other])
    # report.py's own "skipped" list: the cases neither engine takes
    assert set(report.skipped) == {c for c in report.cases if c not in {r.case for r in report.rows}}


@pytest.mark.slow
def test_fast_downward_as_a_reference(run):
    _, report, _, _ = run
    ours = {r.case: r for r in report.of("llmflax")}
    fd = {r.case: r for r in report.of("fast-downward")}
    assert len(fd) >= 25 and all(r.kind in ("valid", "unsolvable") for r in fd.values()), fd
    assert set(fd) <= set(ours)  # we take every case Fast Downward takes ...
    for case, row in fd.items():
        assert ours[case].kind == row.kind, (case, ours[case], row)  # ... with the same verdict
    # ... and one more: real-valued action costs, which up_fast_downward's supported kind lacks
    assert set(ours) - set(fd) == {"unified_planning.test:test:locations_connected_cost_minimize"}


@pytest.mark.slow
def test_the_readme_shows_this_run(run):
    proc, report, _, _ = run
    table = support.summary_table(report, "llmflax")
    assert table in proc.stdout  # the command prints it after the report
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    section = readme.split("## UP's engine report", 1)[1].split("\n## ", 1)[0]
    assert table in section, table
    assert "tests/up_report_support.py llmflax fast-downward -m oneshot" in section


@pytest.mark.slow
def test_report_py_itself_run_as_a_script_gives_the_same_verdicts(run, tmp_path):
    """report.py as UP ships it, run as a script, the engine declared in an ``up.ini`` (UP's own
    configuration file, read from the home folder among others), the packages as ``-p``: the same
    verdicts as the README's command, so the wrapper changes nothing of UP's run."""
    _, report, _, _ = run
    packages, _ = support.report_packages()
    proc, mark = _run([support.REPORT, "llmflax", "-m", "oneshot", "-p", *packages], tmp_path,
                      env_extra={"HOME": _up_ini_home(tmp_path)})
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    script = support.parse(proc.stdout)
    assert script.cases == report.cases
    assert [(r.case, r.status, r.kind) for r in script.rows] == \
        [(r.case, r.status, r.kind) for r in report.of("llmflax")]
    _assert_nothing_left(mark, tmp_path)


# --- what cannot run with the unified-planning 1.3.0 wheel, checked where it is claimed ----------

@pytest.mark.slow
def test_the_packaged_default_fails_on_missing_pddl_files(tmp_path):
    """report.py run as UP documents it (``report.py llmflax -m oneshot``; the engine declared in an
    ``up.ini``) stops before running anything, with its default packages, with ``-p
    up_test_cases.builtin`` (whose ``get_test_cases`` walks the same top-level ``builtin``) and with
    any package holding a PDDL-backed module.  This fails once UP ships the files; then the README's
    note (and report_packages) can go."""
    packages, left_out = support.report_packages()
    assert sorted(left_out) == ["builtin.classical.depots", "builtin.classical.tpp", "builtin.numeric.depots",
                                "builtin.numeric.farmlands", "builtin.numeric.fn_counters",
                                "builtin.numeric.plant_watering", "builtin.numeric.rovers",
                                "builtin.temporal.depot"]
    assert all(folder.endswith("pddl_files") for folder in left_out.values())
    assert not any(p == "builtin" or m.startswith(p + ".") for p in packages for m in left_out)
    home = _up_ini_home(tmp_path)
    for extra in ([], ["-p", "up_test_cases.builtin"], ["-p", "builtin.classical"]):
        proc, mark = _run([support.REPORT, "llmflax", "-m", "oneshot", *extra], tmp_path, env_extra={"HOME": home})
        assert proc.returncode != 0 and PDDL_ASSERTION in proc.stderr, (extra, proc.stderr[-2000:])
        assert "ONESHOT PLANNING" not in proc.stdout  # nothing ran
        _assert_nothing_left(mark, tmp_path)


def test_the_process_case_is_dropped_by_ups_own_loader():
    """``builtin.processes.constant_derivative`` calls ``Process.add_derivative``, which 1.3.0's
    ``Process`` lacks; UP's ``_get_test_cases`` takes the AttributeError for "no get_test_cases"
    and drops the case without a word.  A kind the engine does not claim either way."""
    import importlib

    support.report_packages()  # makes "builtin" and "utils" importable
    module = importlib.import_module("builtin.processes.constant_derivative")
    with pytest.raises(AttributeError, match="add_derivative"):
        module.get_test_cases()
    utils = importlib.import_module("utils")
    assert utils._get_test_cases("builtin.processes") == {}
    assert "PROCESSES" not in LLMFlaxEngine.supported_kind().features


# --- the parser reads report.py's verdicts, failures included ------------------------------------

class _Broken(Engine, OneshotPlannerMixin):
    """An engine that answers wrongly on purpose (``behaviour``), to show that what report.py calls
    an error, a timeout or a refusal is read as such."""

    behaviour = ""

    def __init__(self, **_):
        Engine.__init__(self)
        OneshotPlannerMixin.__init__(self)

    @property
    def name(self):
        return f"broken-{self.behaviour}"

    @staticmethod
    def supported_kind():
        return LLMFlaxEngine.supported_kind()

    @staticmethod
    def supports(problem_kind):
        return problem_kind <= LLMFlaxEngine.supported_kind()

    def _solve(self, problem, heuristic=None, timeout=None, output_stream=None):
        if self.behaviour == "crash":
            raise RuntimeError("broken on purpose")
        if self.behaviour == "invalid":  # an empty plan: the goal is not true initially
            return PlanGenerationResult(UPStatus.SOLVED_SATISFICING, SequentialPlan([]), self.name)
        status = {"timeout": UPStatus.TIMEOUT, "unsolvable": UPStatus.UNSOLVABLE_PROVEN,
                  "refuse": UPStatus.UNSUPPORTED_PROBLEM}[self.behaviour]
        return PlanGenerationResult(status, None, self.name)


class BrokenCrash(_Broken):
    behaviour = "crash"


class BrokenInvalid(_Broken):
    behaviour = "invalid"


class BrokenTimeout(_Broken):
    behaviour = "timeout"


class BrokenUnsolvable(_Broken):
    behaviour = "unsolvable"


class BrokenRefuse(_Broken):
    behaviour = "refuse"


BROKEN = {cls.behaviour: cls.__name__ for cls in (BrokenCrash, BrokenInvalid, BrokenTimeout, BrokenUnsolvable,
                                                   BrokenRefuse)}

_RUN_BROKEN = """
import runpy, sys
import up_llmflax, up_report_support as support
from unified_planning.environment import get_environment
for b, cls in {broken!r}.items():
    get_environment().factory.add_engine("broken-" + b, "test_up_report", cls)
support._importable()
sys.argv = [support.REPORT, "llmflax", *["broken-" + b for b in {broken!r}], "-m", "oneshot",
            "-p", "builtin.classical.basic_problems"]
runpy.run_path(support.REPORT, run_name="__main__")
"""


def test_the_parser_reads_report_py_verdicts_of_a_broken_engine(tmp_path):
    proc, mark = _run(["-c", _RUN_BROKEN.format(broken=BROKEN)], tmp_path)
    assert proc.returncode == 1, proc.stdout[-3000:] + proc.stderr[-3000:]  # report.py saw errors
    report = support.parse(proc.stdout)
    kinds = {(r.engine, r.case.split(":", 1)[1]): r.kind for r in report.rows}
    cases = ["basic", "basic unsolvable", "conditional_effect"]
    assert report.cases == [f"builtin.classical.basic_problems:{c}" for c in cases]
    expected = {
        "llmflax": ["valid", "unsolvable", "valid"],
        "broken-crash": ["error"] * 3,
        "broken-invalid": ["error"] * 3,  # an invalid plan, and a plan for an unsolvable case
        "broken-timeout": ["timeout"] * 3,
        "broken-unsolvable": ["error", "unsolvable", "error"],  # UNSOLVABLE on a solvable case
        "broken-refuse": ["refused"] * 3,
    }
    assert kinds == {(e, c): k for e, ks in expected.items() for c, k in zip(cases, ks)}
    assert set(report.errors) == {(r.engine, r.case) for r in report.rows if r.kind == "error"}
    assert len(report.errors) == 8
    table = support.summary_table(report, "broken-unsolvable")
    assert "| classical | 3 | 3 | 0 | 1 | 0 | 0 | 0 | 0 | 2 | 0 |" in table
    _assert_nothing_left(mark, tmp_path)

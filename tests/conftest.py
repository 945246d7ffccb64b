"""Shared fixtures: paths to the repo's fixtures and to the public benchmarks in ../shared."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"
SHARED = Path(os.environ.get("LLMFLAX_SHARED", REPO.parent / "shared"))
BENCH = SHARED / "benchmarks"
MAZE_DOMAIN = REPO / "domains" / "mazenamo" / "domain.pddl"


def pytest_configure(config):
    from unified_planning.environment import get_environment

    get_environment().credits_stream = None  # UP prints engine credits on every use otherwise


class FakeClock:
    """A clock that only moves when a test (or a scripted planner) moves it: ``clock.now += 5``."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def shared_path(*parts: str) -> Path:
    """A path under ../shared; the suite needs it (CI lays it beside the checkout)."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.fail(f"missing {path}: the tests read the public benchmarks from ../shared "
                    f"(or set LLMFLAX_SHARED)")
    return path


@pytest.fixture(autouse=True)
def private_tempdir(tmp_path, monkeypatch):
    """Each test's temporary files go to its own folder, so leftovers can be counted exactly
    (other processes on the machine may be using the system temp dir at the same time)."""
    import tempfile

    d = tmp_path / "tmp"
    d.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(d))
    return d


def fd_temp_dirs() -> list[str]:
    """Fast Downward working folders left in this test's temp dir."""
    import glob
    import tempfile

    return glob.glob(os.path.join(tempfile.gettempdir(), "llmflax-fd-*"))


@pytest.fixture
def data() -> Path:
    return DATA


@pytest.fixture(scope="session")
def maze8_problems() -> list[Path]:
    d = shared_path("benchmarks", "mazenamo", "train_8x8")
    return [d / f"problem_{i}.pddl" for i in range(5)]


def up_problem(domain: Path, problem: Path):
    from unified_planning.io import PDDLReader

    return PDDLReader().parse_problem(str(domain), str(problem))


def up_validate(problem, plan) -> bool:
    """Check a plan with UP's own sequential validator, independently of ours."""
    from unified_planning.engines import ValidationResultStatus
    from unified_planning.shortcuts import PlanValidator

    with PlanValidator(name="sequential_plan_validator") as validator:
        return validator.validate(problem, plan).status == ValidationResultStatus.VALID


def is_fast_downward(p) -> bool:
    """A psutil process is one of Fast Downward's: the driver, a translator or the search run from its
    "downward" folder, or the translator or direct grounding forked from our process (named so; its
    command line is ours)."""
    from up_llmflax.planners.fast_downward import GROUNDER_NAME, TRANSLATOR_NAME

    return p.name() in (TRANSLATOR_NAME, GROUNDER_NAME) or "downward" in " ".join(p.cmdline())


def fd_processes() -> list:
    """Fast Downward processes started from this test process that are still alive."""
    import psutil

    me = psutil.Process()
    out = []
    for p in me.children(recursive=True):
        try:  # only Fast Downward's; helpers such as multiprocessing's resource tracker (left by Dask's
            # LocalCluster) do not count
            if p.is_running() and is_fast_downward(p):
                out.append(p)
        except (psutil.NoSuchProcess, psutil.ZombieProcess):
            continue
    return out


def assert_artifact_plans(artifact: Path, timeout: float) -> None:
    """A generated rule artifact passes ``rules validate --domain`` and plans a shipped MazeNamo
    problem through the UP engine, with the plan checked by UP's validator."""
    import subprocess
    import sys

    from unified_planning.shortcuts import OneshotPlanner

    import up_llmflax  # noqa: F401

    check = subprocess.run([sys.executable, "-m", "up_llmflax.cli", "rules", "validate", "--domain", str(MAZE_DOMAIN),
                            str(artifact)], capture_output=True, text=True, cwd=REPO)
    assert check.returncode == 0, check.stdout + check.stderr
    problem = up_problem(MAZE_DOMAIN, REPO / "domains" / "mazenamo" / "problems" / "10x10_easy_problem_0.pddl")
    with OneshotPlanner(name="llmflax", params={"rules": str(artifact)}) as planner:
        result = planner.solve(problem, timeout=timeout)
    assert result.plan is not None and up_validate(problem, result.plan)


@pytest.fixture
def llm_server():
    """``llm_server(api="ollama", script=[...], **options)``: a stand-in LLM server on loopback
    (:class:`up_llmflax.bench.standin_llm.StandInLLM`), closed after the test."""
    from up_llmflax.bench.standin_llm import StandInLLM

    servers = []

    def make(api: str = "ollama", script=None, **options):
        server = StandInLLM(api, script, **options)
        servers.append(server)
        return server

    yield make
    for server in servers:
        server.settle(2.0)
        server.close()


class FirstCallTimesOut:
    """Real Fast Downward, except that the first call (Step 1's) reports a timeout at once, so that
    recovery runs."""

    name = "fast-downward"

    def __init__(self):
        from up_llmflax.planners import fast_downward as fd

        self.real, self.calls = fd.FastDownward(), 0

    def solve(self, task, time_limit):
        from up_llmflax.planners import PlanOutcome
        from up_llmflax.results import Status

        self.calls += 1
        if self.calls == 1:
            return PlanOutcome(Status.TIMEOUT, None, 0.0, None, "")
        return self.real.solve(task, time_limit)

"""UP's own test problems against ``llmflax``: every problem whose kind we claim must be solved
with a plan UP's validator accepts (or be reported unsolvable when the case says so); every
other problem must come back UNSUPPORTED_PROBLEM, never an exception.

Sources: ``unified_planning.test.examples`` and the ``up_test_cases`` package shipped inside
unified-planning (its PDDL-backed cases need the PDDL files of the UP source tree, which the
wheel lacks, so only its builtin Python cases are run).
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import sys

import pytest
from unified_planning.engines import PlanGenerationResultStatus as Status
from unified_planning.shortcuts import OneshotPlanner

import up_llmflax  # noqa: F401
from conftest import up_validate
from up_llmflax.engine import LLMFlaxEngine


def _cases():
    from unified_planning.test.examples import get_example_problems

    out = {f"examples:{k}": (v.problem, v.solvable if hasattr(v, "solvable") else True)
           for k, v in get_example_problems().items()}
    import up_test_cases

    root = os.path.dirname(up_test_cases.__file__)
    if root not in sys.path:
        sys.path.insert(0, root)  # the package imports its helpers as top-level "utils"
    for mod in pkgutil.walk_packages([os.path.join(root, "builtin")], prefix="builtin."):
        try:
            module = importlib.import_module(mod.name)
            cases = module.get_test_cases() if hasattr(module, "get_test_cases") and not mod.ispkg else {}
        except (AssertionError, FileNotFoundError, ImportError, AttributeError):
            # PDDL-backed cases whose files are not in the wheel, and a few cases written
            # for another UP version (processes) that fail while being built
            continue
        for k, v in cases.items():
            out[f"{mod.name}:{k}"] = (v.problem, v.solvable)
    return out


CASES = _cases()
SUPPORTED = sorted(k for k, (p, _) in CASES.items() if LLMFlaxEngine.supports(p.kind))
OTHERS = sorted(set(CASES) - set(SUPPORTED))


def test_enough_cases_were_found():
    assert len(SUPPORTED) >= 10 and len(OTHERS) >= 20


@pytest.mark.parametrize("name", SUPPORTED)
def test_supported_case_is_solved_with_a_valid_plan(name):
    problem, solvable = CASES[name]
    with OneshotPlanner(name="llmflax") as planner:
        res = planner.solve(problem, timeout=20)
    if solvable:
        assert res.status == Status.SOLVED_SATISFICING, [m.message for m in res.log_messages]
        assert up_validate(problem, res.plan)
    else:
        assert res.status in (Status.UNSOLVABLE_PROVEN, Status.UNSOLVABLE_INCOMPLETELY)


@pytest.mark.parametrize("name", OTHERS)
def test_other_kinds_are_refused_with_a_reason(name):
    problem, _ = CASES[name]
    with OneshotPlanner(name="llmflax") as planner:
        res = planner.solve(problem, timeout=5)
    assert res.status == Status.UNSUPPORTED_PROBLEM and res.log_messages

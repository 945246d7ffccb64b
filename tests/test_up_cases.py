"""UP's own test problems against ``llmflax``: every problem whose kind we claim must be solved
with a plan UP's validator accepts (or be reported unsolvable when the case says so); every
other problem must come back UNSUPPORTED_PROBLEM, never an exception.

Sources: ``unified_planning.test.examples`` and the ``up_test_cases`` package shipped inside
unified-planning.  Every module of ``up_test_cases.builtin`` is run but those left out for one of
two reasons, each checked when it is claimed (anything else that fails while the cases are built
fails the collection): a PDDL-backed package whose PDDL files (of the UP source tree) are not in
the wheel, and a process (continuous change) case written for another UP version that cannot be
built with this one -- a kind the engine does not claim (no ``PROCESSES`` in its
``supported_kind()``), which it would refuse anyway.
"""

from __future__ import annotations

import functools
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


#: module -> why its cases are not run (one of the two reasons of the module docstring)
LEFT_OUT: dict[str, str] = {}


def _cases():
    from unified_planning.test.examples import get_example_problems

    out = {f"examples:{k}": (v.problem, v.solvable if hasattr(v, "solvable") else True)
           for k, v in get_example_problems().items()}
    import up_test_cases

    root = os.path.dirname(up_test_cases.__file__)
    if root not in sys.path:
        sys.path.insert(0, root)  # the package imports its helpers as top-level "utils"
    for mod in pkgutil.walk_packages([os.path.join(root, "builtin")], prefix="builtin."):
        module = importlib.import_module(mod.name)
        get = getattr(module, "get_test_cases", None)
        helper = get.func.__name__ if isinstance(get, functools.partial) else None
        if get is None or helper == "_get_test_cases":
            continue  # no cases of its own, or it gathers those of its modules, which the walk visits itself
        if helper == "_get_pddl_test_cases" and not os.path.isdir(get.args[0]):
            LEFT_OUT[mod.name] = f"PDDL files not in the wheel ({os.path.relpath(get.args[0], root)})"
            continue
        try:
            cases = get()
        except AttributeError as exc:
            assert mod.name.startswith("builtin.processes."), f"{mod.name}: {exc!r}"
            assert "PROCESSES" not in LLMFlaxEngine.supported_kind().features
            LEFT_OUT[mod.name] = f"a process case this UP cannot build: {exc}"
            continue
        for k, v in cases.items():
            out[f"{mod.name}:{k}"] = (v.problem, v.solvable)
    return out


CASES = _cases()
SUPPORTED = sorted(k for k, (p, _) in CASES.items() if LLMFlaxEngine.supports(p.kind))
OTHERS = sorted(set(CASES) - set(SUPPORTED))


def test_enough_cases_were_found():
    # at least as many as run with unified-planning 1.3.0 (the HTN cases of builtin.hierarchical among
    # the others), and no more modules left out: 8 PDDL-backed packages and 1 process case
    assert len(SUPPORTED) >= 26 and len(OTHERS) >= 88, (len(SUPPORTED), len(OTHERS))
    assert sum(k.startswith("builtin.hierarchical:") for k in OTHERS) >= 8
    assert len(LEFT_OUT) <= 9, LEFT_OUT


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
    outside = sorted(set(problem.kind.features) - set(LLMFlaxEngine.supported_kind().features))
    assert outside  # a kind the engine does not claim, and the reason names what it lacks
    assert res.log_messages[0].message == f"unsupported problem features: {', '.join(outside)}"

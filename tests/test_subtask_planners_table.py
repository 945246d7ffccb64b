"""benchmarks/subtask_planners.py's table: the ratios and their baseline."""

from __future__ import annotations

import importlib.util
import sys

from conftest import REPO

_spec = importlib.util.spec_from_file_location("subtask_planners_script", REPO / "benchmarks" / "subtask_planners.py")
planners = importlib.util.module_from_spec(_spec)
sys.modules["subtask_planners_script"] = planners  # its dataclass looks its module up there
_spec.loader.exec_module(planners)


def _rows(names, seconds):
    return [{"subtask": "s1", "objects": 10, "planner": n, "status": "ok", "seconds": s,
             "translate_seconds": None, "search_seconds": None} for n, s in zip(names, seconds)]


def test_the_ratios_are_to_plain_fast_downward_when_it_ran():
    names = ["mimir", "fast-downward"]
    text = planners.table(_rows(names, [1.0, 4.0]), names)
    assert "mimir / fd" in text.splitlines()[0]
    assert "0.25" in text.splitlines()[2]


def test_without_plain_fast_downward_the_ratios_are_to_the_first_planner():
    # two configurations of Fast Downward, neither called plain "fast-downward": no KeyError
    names = ["fast-downward@alias=lama-first-typed", "fast-downward@alias=cea-typed"]
    text = planners.table(_rows(names, [2.0, 1.0]), names)
    head, _, row, *_ = text.splitlines()
    assert "fast-downward@alias=cea-typed / first" in head and "lama-first-typed / first" not in head
    assert row.rstrip().endswith("0.50")

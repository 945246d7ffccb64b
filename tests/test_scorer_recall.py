"""benchmarks/scorer_recall.py: recall and kept share of scorers on solved problems."""

from __future__ import annotations

import importlib.util
import json
import sys

import pytest

from conftest import MAZE_DOMAIN, REPO, shared_path
from scorers.training import THRESHOLDS
from up_llmflax.errors import ConfigError

_spec = importlib.util.spec_from_file_location("scorer_recall", REPO / "benchmarks" / "scorer_recall.py")
recall = importlib.util.module_from_spec(_spec)
sys.modules["scorer_recall"] = recall
_spec.loader.exec_module(recall)


def test_a_problem_row_counts_recall_cover_and_the_first_set_that_holds_the_plan():
    scores = {"a": 1.0, "b": 0.75, "c": 0.6, "d": 0.1}
    row = recall.problem_row(scores, sorted(scores), {"a", "c"})
    assert row["objects"] == 4 and row["plan_objects"] == 2
    assert row["0.81"] == (0.5, False, 0.25)       # only a kept
    assert row["0.729"] == (0.5, False, 0.5)       # a, b
    assert row["0.5905"] == (1.0, True, 0.75)      # a, b, c: the plan is in
    assert row["cover"] == 0.75                     # the cut at c's score keeps three of four
    assert set(THRESHOLDS) <= {float(k) for k in row if k[0].isdigit()}


def test_the_script_measures_scorers_on_solved_problems_and_refuses_dev_sets(tmp_path, capsys):
    problems = tmp_path / "train"
    problems.mkdir()
    for i in range(3):
        (problems / f"problem_{i}.pddl").write_text(
            shared_path("benchmarks", "mazenamo", "train_8x8", f"problem_{i}.pddl").read_text())
    out = tmp_path / "rows.jsonl"
    assert recall.main([str(MAZE_DOMAIN), str(problems), "--plans", str(tmp_path / "plans.json"),
                        "--scorer", "relaxed", "--scorer", "uniform", "-o", str(out), "--time-limit", "30"]) == 0
    text = capsys.readouterr().out
    assert "3 of 3 problems have a plan" in text and "relaxed  (3 problems" in text and "cover: median" in text
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["scorer"] for r in rows] == ["relaxed"] * 3 + ["uniform"] * 3
    uniform = [r for r in rows if r["scorer"] == "uniform"]
    assert all(r["cover"] == 1.0 and r["0.81"][1] is False for r in uniform)  # 0.5 everywhere: all or nothing
    relaxed = [r for r in rows if r["scorer"] == "relaxed"]
    assert all(0 < r["cover"] < 1 and 0 < r["plan_objects"] < r["objects"] for r in relaxed)
    assert json.loads((tmp_path / "plans.json").read_text())  # plans cached for the next run
    dev = tmp_path / "dev_10x10"
    dev.mkdir()
    with pytest.raises(ConfigError, match="a dev set"):
        recall.main([str(MAZE_DOMAIN), str(dev), "--plans", str(tmp_path / "p.json"), "--scorer", "relaxed"])

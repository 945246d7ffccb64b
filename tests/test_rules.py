"""Rule files: the Flax originals load unchanged, artifacts round-trip, bad files say what is wrong."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from conftest import REPO, shared_path
from up_llmflax.errors import RuleError
from up_llmflax.rules import load_rules, rules_from_json, save_artifact

MAZE_PREDS = {"upon": 2, "onground": 1, "clear": 1, "holding": 2, "handempty": 0, "dirisup": 1,
              "dirisdown": 1, "dirisleft": 1, "dirisright": 1, "rat": 2, "oat": 2, "upto": 2, "downto": 2,
              "leftto": 2, "rightto": 2, "isheavy": 1, "islight": 1, "ismoveable": 1, "posempty": 1}
GOOD_RULE = {"pre_compute": {"oat": [0, 1]}, "precond": {"islight": [0]}, "delete_objects": [0],
             "delete_effects": {"islight": [0], "ismoveable": [0], "oat": [0, 1]},
             "add_effects": {"posempty": [1]}}


def problems(data, preds=MAZE_PREDS) -> list[str]:
    with pytest.raises(RuleError) as info:
        rules_from_json(data, "f.json", preds)
    assert str(info.value).startswith("f.json:")
    return list(info.value.issues)


def test_every_original_flax_file_loads_unchanged():
    files = sorted(shared_path("reference", "flax_manual_rules").glob("*.json"))
    assert len(files) == 7
    for f in files:
        rs = load_rules(f)
        assert rs.relaxation or rs.complementary
    maze = load_rules(shared_path("reference", "flax_manual_rules", "mazenamo_relaxation_rules_1.json"), MAZE_PREDS)
    (rule,) = maze.relaxation[0]
    assert rule.precond == (("islight", (0,)),) and rule.pre_compute == (("oat", (0, 1)),)
    assert rule.to_json() == GOOD_RULE


def test_shipped_artifacts_validate_with_the_cli_against_their_domains():
    for d in ["mazenamo", "difficultlogistics", "sokomindplus"]:
        out = subprocess.run([sys.executable, str(REPO / "tools" / "validate_rules"), "--domain",
                              str(REPO / "domains" / d / "domain.pddl"), *map(str, (REPO / "domains" / d / "rules").glob("*.json"))],
                             capture_output=True, text=True)
        assert out.returncode == 0, out.stdout + out.stderr
        assert out.stdout.startswith("ok")


def test_validate_rules_cli_fails_with_readable_message(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"rule0": {**GOOD_RULE, "precond": {"islihgt": [0]}}}))
    out = subprocess.run([sys.executable, str(REPO / "tools" / "validate_rules"), "--domain",
                          str(REPO / "domains" / "mazenamo" / "domain.pddl"), str(bad)], capture_output=True, text=True)
    assert out.returncode == 1
    assert "relaxation[0].rule0.precond.islihgt: unknown predicate 'islihgt'" in out.stdout
    assert str(bad) in out.stdout


def test_artifact_round_trip(tmp_path):
    rs = load_rules(REPO / "domains" / "mazenamo" / "rules" / "manual.json")
    assert len(rs.relaxation) == 2 and rs.provenance["method"] == "manual"
    save_artifact(rs, tmp_path / "a.json")
    back = load_rules(tmp_path / "a.json")
    assert back.relaxation == rs.relaxation and back.complementary == rs.complementary
    assert back.fingerprint == rs.fingerprint
    flax_relax, flax_comp = back.to_flax()
    assert flax_relax[0]["rule0"] == GOOD_RULE and flax_comp == {"oat": {"cond": [[0], [1]], "cmpl": [[1], [0]]}}


def test_fingerprint_mismatch_is_refused():
    path = REPO / "domains" / "mazenamo" / "rules" / "manual.json"
    with pytest.raises(RuleError) as info:
        load_rules(path, fingerprint="sha256:" + "0" * 32)
    assert "predicates_fingerprint" in str(info.value) and "mazenamo" in str(info.value) and str(path) in str(info.value)


def test_tampered_header_predicates_are_detected(tmp_path):
    data = json.loads((REPO / "domains" / "mazenamo" / "rules" / "manual.json").read_text())
    data["domain"]["predicates"]["oat"] = 3
    (tmp_path / "t.json").write_text(json.dumps(data))
    with pytest.raises(RuleError, match="give fingerprint"):
        load_rules(tmp_path / "t.json")


def test_string_indices_are_named_with_their_place():
    issues = problems({"rule0": {**GOOD_RULE, "precond": {"islight": ["0"]}}})
    assert issues == ["rule0.precond.islight[0]: index '0' is a string; write the integer 0 without quotes"]


def test_float_index():
    assert "index 1.0 is not an integer" in problems({"rule0": {**GOOD_RULE, "delete_objects": [1.0]}})[0]


def test_unknown_predicate_and_wrong_arity():
    issues = problems({"rule0": {**GOOD_RULE, "precond": {"ismoveempty": [0]}, "add_effects": {"posempty": [1, 0]}}})
    assert any("precond.ismoveempty: unknown predicate 'ismoveempty'" in i for i in issues)
    assert any("add_effects.posempty: predicate 'posempty' takes 1 argument(s), got 2" in i for i in issues)


def test_unbound_variables():
    issues = problems({"rule0": {**GOOD_RULE, "pre_compute": {"oat": [2, 1]}, "delete_objects": [3]}})
    assert any("pre_compute.oat: looks up from x2" in i for i in issues)
    assert any("delete_objects: x3 is not bound" in i for i in issues)


def test_duplicate_rules_under_other_names():
    issues = problems({"rule0": GOOD_RULE, "rule7": GOOD_RULE})
    assert issues == ["relaxation[0].rule7: duplicate of rule0 (same content under another name)"]


def test_missing_field_and_unknown_field():
    rule = dict(GOOD_RULE)
    del rule["delete_objects"]
    rule["remove"] = [0]
    issues = problems({"rule0": rule})
    assert any("'delete_objects' is a required property" in i for i in issues)
    assert any("unknown field(s)" in i and "remove" in i for i in issues)


def test_complementary_errors():
    assert "cond has 2 entries but cmpl has 1" in problems({"oat": {"cond": [[0], [1]], "cmpl": [[1]]}})[0]
    assert "index out of range for 'oat' of arity 2: [2]" in problems({"oat": {"cond": [[2]], "cmpl": [[0]]}})[0]
    assert "unknown predicate 'oatt'" in problems({"oatt": {"cond": [[0]], "cmpl": [[0]]}})[0]


def test_not_json_and_not_rules(tmp_path):
    (tmp_path / "x.json").write_text("{\"rule0\": ")
    with pytest.raises(RuleError, match=r"(?s)x.json: .*not valid JSON"):
        load_rules(tmp_path / "x.json")
    with pytest.raises(RuleError, match="neither a rule artifact"):
        rules_from_json({"foo": 1}, "y.json")
    with pytest.raises(RuleError, match="cannot read file"):
        load_rules(tmp_path / "missing.json")


def test_bad_artifact_header():
    data = json.loads((REPO / "domains" / "mazenamo" / "rules" / "manual.json").read_text())
    data["schema_version"] = 99
    with pytest.raises(RuleError, match="schema_version"):
        rules_from_json(data, "z.json")

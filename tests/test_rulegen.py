"""Stage 1: extraction, ValidateRules, the self-correction loop and post-processing, with
scripted conversations on a loopback fake server (Ollama and OpenAI APIs)."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import MAZE_DOMAIN
from up_llmflax.bench.standin_llm import Fault
from rulegen import GenerationFailed, generate_rules
from rulegen.checks import check_answer, post_process
from up_llmflax.errors import LLMServerError
from up_llmflax.llm.extract import extract_json
from up_llmflax.llm import make_backend
from rulegen.prompts import answer_schema, build_messages, prompt_id
from up_llmflax.task.from_pddl import domain_signature
from up_llmflax.rules import load_rules, save_artifact

_, SIG = domain_signature(MAZE_DOMAIN)
ARITY = {p: len(t) for p, t in SIG.items()}

MANUAL_RULE = {"pre_compute": {"oat": [0, 1]}, "precond": {"islight": [0]}, "delete_objects": [0],
               "delete_effects": {"islight": [0], "ismoveable": [0], "oat": [0, 1]}, "add_effects": {"posempty": [1]}}
GOOD_RELAX = json.dumps({"rule0": MANUAL_RULE})
GOOD_COMP = json.dumps({"oat": {"cond": [[0], [1]], "cmpl": [[1], [0]]},
                        "rat": {"cond": [[0], [1]], "cmpl": [[1], [0]]}})


def stringify(rule: dict) -> dict:
    def s(v):
        return [str(i) for i in v] if isinstance(v, list) else {k: s(x) for k, x in v.items()}
    return {k: s(v) for k, v in rule.items()}


TYPO_RULE = {"precond": {"ismoveempty": [0]}, "pre_compute": {"oat": [0, 1]}, "delete_objects": [0],
             "delete_effects": {"oat": [0, 1]}, "add_effects": {"posempty": [1]}}
# The paper's failure sequence: 8 rules, 6 duplicates, the ismoveempty typo, string indices ...
PAPER_ATTEMPT_1 = "Sure! Here are the rules:\n```json\n" + json.dumps(
    {**{f"rule{i}": stringify(MANUAL_RULE) for i in range(7)}, "rule7": TYPO_RULE}, indent=1) + "\n```\nHope this helps."
# ... fixed on attempt 2 except for the duplicates and the typo
PAPER_ATTEMPT_2 = json.dumps({**{f"rule{i}": MANUAL_RULE for i in range(7)}, "rule7": TYPO_RULE})


# ----------------------------------------------------------------------------- extraction
@pytest.mark.parametrize("text", [
    '{"a": 1}', '```json\n{"a": 1}\n```', 'Here it is: {"a": 1} -- done', '```\n{"a": 1}\n```\nmore text {"b": 2}',
    'first {not json} then {"a": 1}', 'prose with a "quote {" then {"a": 1}',
])
def test_extract_json_finds_the_object(text):
    assert extract_json(text).data == {"a": 1}


def test_extract_json_reports_why_not():
    assert "no JSON object" in extract_json("I cannot help with that").error
    assert "does not parse" in extract_json('{"a": [1, 2}').error
    assert "JSON list" in extract_json("[1, 2]").error


def test_extract_json_keeps_repeated_keys():
    assert extract_json('{"rule0": {"x": 1}, "rule0": {"x": 2}}').data == {"rule0": {"x": 1}, "rule0#2": {"x": 2}}


@settings(max_examples=60, deadline=None)
@given(obj=st.dictionaries(st.text(min_size=1, max_size=8), st.recursive(
    st.integers() | st.text(max_size=10) | st.booleans(),
    lambda ch: st.lists(ch, max_size=3) | st.dictionaries(st.text(max_size=5), ch, max_size=3), max_leaves=8),
    min_size=1, max_size=4),
    before=st.sampled_from(["", "Answer:\n", "Here you go {not json}: ", "```json\n"]),
    after=st.sampled_from(["", "\n```", "\nThat is all.", " } trailing brace"]))
def test_extract_json_property(obj, before, after):
    text = before + json.dumps(obj) + after
    assert extract_json(text).data == obj


# ----------------------------------------------------------------------------- ValidateRules
def test_validate_counts_the_papers_first_attempt():
    a = check_answer(PAPER_ATTEMPT_1, "relaxation", ARITY)
    assert a.counts() == {"format_ok": False, "rules": 8, "typos": 1, "duplicates": 6, "format_errors": 7}
    msgs = [i.message for i in a.issues]
    assert "relaxation.rule0.precond.islight[0]: index '0' is a string; write the integer 0 without quotes" in msgs
    assert any("unknown predicate 'ismoveempty'" in m and "ismoveable" in m for m in msgs)


@pytest.mark.parametrize("rule,needle", [
    ({**MANUAL_RULE, "precond": {"islight": [0.0]}}, "index 0.0 is not an integer"),
    ({**MANUAL_RULE, "add_effects": {"posempty": [2]}}, "x2 not bound"),
    ({**MANUAL_RULE, "precond": {"islight": [0, 1]}}, "takes 1 argument(s), got 2"),
    ({k: v for k, v in MANUAL_RULE.items() if k != "delete_objects"}, "'delete_objects' is a required property"),
    ({**MANUAL_RULE, "colour": "red"}, "unknown field(s)"),
    ({**MANUAL_RULE, "precond": {}}, "precond: empty"),
])
def test_validate_format_errors_name_rule_and_field(rule, needle):
    a = check_answer(json.dumps({"r": rule}), "relaxation", ARITY)
    assert not a.format_ok
    assert any(needle in i.message and i.message.startswith("relaxation.r") for i in a.issues), a.issues


def test_validate_complementary():
    a = check_answer('{"oat": {"cond": [[0], [1]], "cmpl": [[1]]}, "upto": {"cond": [[0]], "cmpl": [[3]]}, '
                     '"ratt": {"cond": [[0]], "cmpl": [[0]]}}', "complementary", ARITY)
    msgs = " | ".join(i.message for i in a.issues)
    assert "cond has 2 entries but cmpl has 1" in msgs and "out of range for 'upto' of arity 2" in msgs
    assert "unknown predicate 'ratt'" in msgs
    b = check_answer('{"oat": {"cond": [[0]], "cmpl": [[1]]}, "oat": {"cond": [[1]], "cmpl": [[0]]}}', "complementary", ARITY)
    assert any("given twice with different cond/cmpl" in i.message for i in b.issues)
    c = check_answer('{"oat": {"cond": [[0]], "cmpl": [[1]]}, "oat": {"cond": [[0]], "cmpl": [[1]]}}', "complementary", ARITY)
    assert c.format_ok and c.counts()["duplicates"] == 1


def test_wrappers_lists_and_single_rules_are_accepted_with_a_note():
    for text in (json.dumps({"relaxation_rules": {"rule0": MANUAL_RULE}}), json.dumps([MANUAL_RULE]),
                 json.dumps(MANUAL_RULE)):
        a = check_answer(text, "relaxation", ARITY)
        assert a.format_ok and len(a.rules) == 1 and a.notes


def test_empty_answer_asks_for_a_retry():
    a = check_answer("{}", "relaxation", ARITY)
    assert a.format_ok and a.needs_retry() and "holds no relaxation rule" in a.feedback()[0]


def test_post_processing_steps_match_the_paper():
    a = check_answer(PAPER_ATTEMPT_2, "relaxation", ARITY)
    steps = post_process(a)
    assert [(n, s.counts()["rules"], s.counts()["typos"], s.counts()["duplicates"]) for n, s in steps] == [
        ("after dedup", 2, 1, 0), ("after predicate filter", 1, 0, 0)]


# ----------------------------------------------------------------------------- prompts
def test_prompts_have_the_five_parts_and_stable_ids():
    for kind in ("relaxation", "complementary"):
        text = build_messages(kind, MAZE_DOMAIN.read_text(), SIG)[1].content
        assert "PURPOSE" in text and "JSON SHAPE" in text and "JSON INTEGER" in text
        assert "CORRECT EXAMPLE" in text and "WRONG EXAMPLE" in text and '"0"' in text
        assert "(:action" in text.lower() or "(:action" in text and "oat: obstacle, pos" in text
        assert prompt_id(kind) == prompt_id(kind) and prompt_id(kind).startswith(f"{kind}/v1-")
    assert prompt_id("relaxation") != prompt_id("complementary")


def test_domain_schema_allows_only_domain_predicates_with_their_arity():
    import jsonschema

    schema = answer_schema("relaxation", ARITY)
    jsonschema.validate({"rule0": MANUAL_RULE}, schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"rule0": {**MANUAL_RULE, "precond": {"ismoveempty": [0]}}}, schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"rule0": {**MANUAL_RULE, "precond": {"islight": [0, 1]}}}, schema)
    jsonschema.validate(json.loads(GOOD_COMP), answer_schema("complementary", ARITY))
    with pytest.raises(jsonschema.ValidationError):  # a position past the predicate's arity
        jsonschema.validate({"posempty": {"cond": [[0], [1]], "cmpl": [[1], [0]]}}, answer_schema("complementary", ARITY))


# ----------------------------------------------------------------------------- the loop, scripted
@pytest.mark.parametrize("api", ["ollama", "openai"])
def test_correct_first_answer_gives_a_loadable_artifact(llm_server, tmp_path, api):
    fake = llm_server(api, models=("gemma3:12b",)).by_kind([GOOD_RELAX], [GOOD_COMP])
    backend = make_backend(api, model="gemma3:12b", url=fake.url)
    report = generate_rules(MAZE_DOMAIN, backend)
    assert len(fake.requests) == 2
    assert [len(r.attempts) for r in report.kinds.values()] == [1, 1]
    out = tmp_path / "llm.json"
    save_artifact(report.rules, out)
    rules = load_rules(out, ARITY, report.fingerprint)
    assert rules.relaxation[0][0].content_key() == load_rules(
        MAZE_DOMAIN.parent / "rules" / "manual.json").relaxation[0][0].content_key()
    assert {r.predicate for r in rules.complementary} == {"oat", "rat"}
    gen = rules.provenance["generator"]
    assert rules.provenance["method"] == "llm" and gen["backend"] == api and gen["model"] == "gemma3:12b"
    assert gen["prompt_ids"] == {"relaxation": prompt_id("relaxation"), "complementary": prompt_id("complementary")}
    assert gen["attempts"] == {"relaxation": 1, "complementary": 1}
    assert gen["validation"]["relaxation"][0]["format_ok"] is True
    # the domain-specific schema went to the server for constrained decoding
    sent = fake.requests[0]["format"] if api == "ollama" else fake.requests[0]["response_format"]["json_schema"]["schema"]
    assert "rule0" in sent["required"]


def test_papers_failure_sequence_is_fixed_on_attempt_2(llm_server):
    fake = llm_server("ollama").by_kind([PAPER_ATTEMPT_1, PAPER_ATTEMPT_2], [GOOD_COMP])
    report = generate_rules(MAZE_DOMAIN, make_backend("ollama", model="gemma3:12b", url=fake.url),
                            retry_on_typos=False)
    rows = [(r["stage"], r["format_ok"], r["rules"], r["typos"], r["duplicates"])
            for r in report.kinds["relaxation"].quality_rows()]
    assert rows == [("Attempt 1 (raw)", False, 8, 1, 6), ("Attempt 2 (retry)", True, 8, 1, 6),
                    ("After dedup", True, 2, 1, 0), ("After predicate filter", True, 1, 0, 0)]
    # the correction turn carried the previous answer and the errors, verbatim
    second = [b for b in fake.requests if "RELAXATION RULES" in b["messages"][1]["content"]][1]["messages"]
    assert second[-2] == {"role": "assistant", "content": PAPER_ATTEMPT_1}
    relax_bodies = [b for b in fake.requests if "RELAXATION RULES" in b["messages"][1]["content"]]
    assert [b["options"]["temperature"] for b in relax_bodies] == [0.0, 0.4]  # corrections are resampled
    assert "relaxation.rule0.precond.islight[0]: index '0' is a string" in second[-1]["content"]
    assert len(report.rules.relaxation[0]) == 1
    assert "| relaxation | Attempt 1 (raw) | no | 8 | 1 | 6 |" in report.quality_table()


def test_typos_are_sent_back_by_default(llm_server):
    fixed = json.dumps({"rule0": MANUAL_RULE, "rule1": {**TYPO_RULE, "precond": {"ismoveable": [0]}}})
    fake = llm_server("ollama").by_kind([PAPER_ATTEMPT_1, PAPER_ATTEMPT_2, fixed], [GOOD_COMP])
    report = generate_rules(MAZE_DOMAIN, make_backend("ollama", model="gemma3:12b", url=fake.url))
    rel = report.kinds["relaxation"]
    assert len(rel.attempts) == 3 and rel.accepted == 3
    third = [b for b in fake.requests if "RELAXATION RULES" in b["messages"][1]["content"]][2]["messages"]
    assert "unknown predicate 'ismoveempty'" in third[-1]["content"]
    assert "duplicate" not in third[-1]["content"]  # duplicates are post-processing's job
    assert len(report.rules.relaxation[0]) == 2


def test_never_fixed_within_k_fails_with_the_report(llm_server, tmp_path):
    bad = json.dumps({"rule0": stringify(MANUAL_RULE)})
    fake = llm_server("ollama").by_kind([bad, bad, bad], [GOOD_COMP])
    with pytest.raises(GenerationFailed, match="no answer without format errors in 3 attempt") as err:
        generate_rules(MAZE_DOMAIN, make_backend("ollama", model="gemma3:12b", url=fake.url))
    rep = err.value.report
    assert [a.counts["format_ok"] for a in rep.kinds["relaxation"].attempts] == [False] * 3
    assert rep.kinds["complementary"].failure is None and rep.rules is None  # both types were tried


def test_salvage_keeps_the_valid_rules(llm_server):
    mixed = json.dumps({"rule0": MANUAL_RULE, "rule1": stringify(MANUAL_RULE) | {"precond": {"isheavy": ["0"]}}})
    fake = llm_server("ollama").by_kind([mixed] * 2, [GOOD_COMP])
    report = generate_rules(MAZE_DOMAIN, make_backend("ollama", model="gemma3:12b", url=fake.url), attempts=2,
                            salvage=True)
    assert [s for s, _ in report.kinds["relaxation"].steps][-1] == "after dropping malformed rules"
    assert len(report.rules.relaxation[0]) == 1


def test_garbage_answers_get_feedback_then_fail(llm_server):
    fake = llm_server("ollama").by_kind(["I am a large language model.", "{'rule0': 1}"], [GOOD_COMP])
    with pytest.raises(GenerationFailed) as err:
        generate_rules(MAZE_DOMAIN, make_backend("ollama", model="gemma3:12b", url=fake.url), attempts=2)
    attempts = err.value.report.kinds["relaxation"].attempts
    assert "no JSON object" in attempts[0].issues[0] and "does not parse" in attempts[1].issues[0]


def test_server_error_mid_generation_is_reported(llm_server):
    fake = llm_server("ollama", [Fault(500, body=json.dumps({"error": "out of memory"}))] * 3)
    with pytest.raises(GenerationFailed, match="could not be asked.*out of memory") as err:
        generate_rules(MAZE_DOMAIN, make_backend("ollama", model="gemma3:12b", url=fake.url, backoff=0.01))
    assert isinstance(err.value.__cause__, LLMServerError)
    assert err.value.report.kinds["relaxation"].failure


def test_unconstrained_mode_sends_plain_json_format(llm_server):
    fake = llm_server("ollama").by_kind([GOOD_RELAX], [GOOD_COMP])
    generate_rules(MAZE_DOMAIN, make_backend("ollama", model="gemma3:12b", url=fake.url), constrained=False)
    sent = json.dumps(fake.requests[0]["format"])
    # the generic schema: literal keys are free (not the domain's predicates)
    assert "ismoveable" not in sent and '"precond": {"type": "object", "additionalProperties": {' in sent


def test_variable_used_for_two_types_is_a_format_error():
    from rulegen.checks import Typing
    from up_llmflax.task.from_pddl import domain_declarations

    _, sig, parents = domain_declarations(MAZE_DOMAIN)
    bad = {"precond": {"onground": [0], "posempty": [0]}, "delete_objects": [0], "delete_effects": {},
           "add_effects": {}}
    a = check_answer(json.dumps({"rule0": bad}), "relaxation", ARITY, Typing(sig, parents))
    assert any("x0 is an obstacle in onground(x0) but a pos in posempty(x0)" in i.message for i in a.issues)
    assert check_answer(GOOD_RELAX, "relaxation", ARITY, Typing(sig, parents)).format_ok


def test_an_answer_cut_at_the_token_limit_keeps_its_complete_rules():
    full = json.dumps({"rule0": MANUAL_RULE, "rule1": MANUAL_RULE | {"precond": {"isheavy": [0]}}})
    cut = full[: full.index('"rule1"') + 40]
    ex = extract_json(cut)
    assert ex.data == {"rule0": MANUAL_RULE} and "cut off" in ex.notes[0]
    assert extract_json('{"rule0": {"precond": {"isl').error  # nothing complete: still an error

"""Rule files in users' CI: ``llmflax rules validate --format json`` (records, fields, exit codes) and the
``validate-rules`` pre-commit hook of ``.pre-commit-hooks.yaml``, run as pre-commit runs it.

``docs/RULES_IN_CI.md`` documents both; the slow test installs the hook with the real ``pre-commit``.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import MAZE_DOMAIN, REPO
from up_llmflax.errors import RuleError
from up_llmflax.rules import RuleIssue, check_rules, load_rules

MAZE_RULES = REPO / "domains" / "mazenamo" / "rules"
SOKO_MANUAL = REPO / "domains" / "sokomindplus" / "rules" / "manual.json"
GOOD_RULE = {"pre_compute": {"oat": [0, 1]}, "precond": {"islight": [0]}, "delete_objects": [0],
             "delete_effects": {"islight": [0], "ismoveable": [0], "oat": [0, 1]},
             "add_effects": {"posempty": [1]}}
TYPO_LINE = ("relaxation[0].rule0.precond.islihgt: unknown predicate 'islihgt' (the domain has: clear, dirisdown, "
             "dirisleft, dirisright, dirisup, downto, handempty, holding, isheavy, islight, ismoveable, leftto, oat, "
             "onground, posempty, rat, rightto, upon, upto)")
PROBLEM_KEYS = {"file", "rule", "field", "kind", "message"}
FILE_KEYS = {"file", "ok", "relaxation_rules", "levels", "complementary_rules", "checked", "problems"}


def validate(*args, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "up_llmflax.cli", "rules", "validate", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=120)


def as_json(*args) -> tuple[int, dict]:
    out = validate("--format", "json", *args)
    assert out.stdout.lstrip().startswith("{"), out.stdout + out.stderr
    return out.returncode, json.loads(out.stdout)


@pytest.fixture
def broken(tmp_path) -> dict[str, Path]:
    """One file for each way a rule file goes wrong, and a good one."""
    files = {"good": tmp_path / "good.json", "malformed": tmp_path / "malformed.json",
             "typo": tmp_path / "typo.json", "soko": tmp_path / "soko.json", "latin1": tmp_path / "latin1.json",
             "missing": tmp_path / "missing.json"}
    shutil.copy(MAZE_RULES / "manual.json", files["good"])
    files["malformed"].write_text('{"rule0": {"precond": ')
    files["typo"].write_text(json.dumps({"rule0": {**GOOD_RULE, "precond": {"islihgt": [0]}}}))
    shutil.copy(SOKO_MANUAL, files["soko"])  # an artifact written for another domain
    files["latin1"].write_bytes(json.dumps({"r\u00e8gle": GOOD_RULE}, ensure_ascii=False).encode("latin-1"))
    return files


# ----------------------------------------------------------------------------- --format json
def test_json_on_the_shipped_artifacts_is_all_ok():
    files = sorted(MAZE_RULES.glob("*.json"))
    code, doc = as_json("--domain", MAZE_DOMAIN, *files)
    assert code == 0
    assert doc["version"] == 1 and doc["ok"] is True and doc["domain"] == str(MAZE_DOMAIN)
    assert doc["problems"] == []
    assert [f["file"] for f in doc["files"]] == [str(f) for f in files]
    for entry in doc["files"]:
        assert set(entry) == FILE_KEYS and entry["ok"] is True and entry["checked"] == "domain"
        assert entry["problems"] == 0 and entry["levels"] >= 1 and entry["relaxation_rules"] >= 1
    manual = next(f for f in doc["files"] if f["file"].endswith("manual.json"))
    assert (manual["relaxation_rules"], manual["levels"], manual["complementary_rules"]) == (2, 2, 1)


def test_json_names_file_rule_field_and_kind_of_every_problem(broken):
    order = ["good", "malformed", "typo", "soko", "latin1", "missing"]
    code, doc = as_json("--domain", MAZE_DOMAIN, *(broken[k] for k in order))
    assert code == 1 and doc["ok"] is False
    assert [(f["file"], f["ok"]) for f in doc["files"]] == [(str(broken[k]), k == "good") for k in order]
    for entry in doc["files"]:
        assert set(entry) == FILE_KEYS
        if not entry["ok"]:
            assert entry["problems"] == 1 and entry["relaxation_rules"] is entry["levels"] is entry["checked"] is None
    assert all(set(p) == PROBLEM_KEYS for p in doc["problems"])
    by_file = {p["file"]: p for p in doc["problems"]}
    assert len(by_file) == len(doc["problems"]) == 5 and str(broken["good"]) not in by_file

    malformed = by_file[str(broken["malformed"])]
    assert (malformed["rule"], malformed["field"], malformed["kind"]) == (None, None, "not-json")
    assert malformed["message"] == "not valid JSON: Expecting value at line 1, column 23"

    typo = by_file[str(broken["typo"])]
    assert typo == {"file": str(broken["typo"]), "rule": "rule0", "field": "relaxation[0].rule0.precond.islihgt",
                    "kind": "unknown-predicate", "message": TYPO_LINE}

    soko = by_file[str(broken["soko"])]
    assert (soko["rule"], soko["field"], soko["kind"]) == (None, "domain.predicates_fingerprint", "fingerprint")
    assert soko["message"].startswith("domain.predicates_fingerprint: the file was written for domain 'sokomindplus'")

    latin1 = by_file[str(broken["latin1"])]
    assert (latin1["rule"], latin1["field"], latin1["kind"]) == (None, None, "unreadable")
    assert re.fullmatch(r"not UTF-8 text: byte 0xe8 at offset \d+ cannot be decoded", latin1["message"])

    missing = by_file[str(broken["missing"])]
    assert (missing["rule"], missing["field"], missing["kind"]) == (None, None, "unreadable")
    assert missing["message"] == "cannot read file: No such file or directory"


def test_json_messages_are_the_lines_of_the_text_format(broken):
    files = [broken[k] for k in ("good", "malformed", "typo", "soko", "latin1", "missing")]
    _, doc = as_json("--domain", MAZE_DOMAIN, *files)
    text = validate("--domain", MAZE_DOMAIN, *files)
    assert text.returncode == 1
    for p in doc["problems"]:
        assert f"FAIL {p['file']}: {p['message']}\n" in text.stdout
    assert text.stdout.count("FAIL ") == 5 and text.stdout.startswith(f"ok   {broken['good']}: ")
    assert validate("--format", "text", "--domain", MAZE_DOMAIN, *files).stdout == text.stdout


def test_json_lists_every_problem_of_a_file_with_its_rule(tmp_path):
    data = json.loads((MAZE_RULES / "manual.json").read_text())
    data["relaxation"][1]["rule0"]["precond"]["bogus"] = [0]
    data["complementary"]["oatt"] = data["complementary"]["oat"]
    (tmp_path / "two.json").write_text(json.dumps(data))
    (tmp_path / "str.json").write_text(json.dumps({"rule3": {**GOOD_RULE, "precond": {"islight": ["0"]}}}))
    code, doc = as_json("--domain", MAZE_DOMAIN, tmp_path / "two.json", tmp_path / "str.json")
    assert code == 1 and [f["problems"] for f in doc["files"]] == [2, 1]
    got = [(Path(p["file"]).name, p["rule"], p["field"], p["kind"]) for p in doc["problems"]]
    assert got == [("two.json", "rule0", "relaxation[1].rule0.precond.bogus", "unknown-predicate"),
                   ("two.json", "oatt", "complementary.oatt", "unknown-predicate"),
                   ("str.json", "rule3", "rule3.precond.islight[0]", "format")]
    assert doc["problems"][2]["message"] == ("rule3.precond.islight[0]: index '0' is a string; write the integer 0 "
                                             "without quotes")


def test_json_explain_rules_puts_the_rules_in_words_in_the_file_entry():
    code, doc = as_json("--explain-rules", MAZE_RULES / "manual.json")
    assert code == 0
    (entry,) = doc["files"]
    assert entry["checked"] == "header" and doc["domain"] is None
    assert len(entry["rules"]) == 3 and entry["rules"][-1].startswith("complementary oat: ")
    assert "notes" not in entry


def test_json_with_an_unreadable_domain_is_still_a_document(tmp_path):
    code, doc = as_json("--domain", tmp_path / "nope.pddl", MAZE_RULES / "manual.json")
    assert code == 1 and doc["ok"] is False and doc["files"] == []
    (p,) = doc["problems"]
    assert (p["file"], p["rule"], p["field"], p["kind"]) == (str(tmp_path / "nope.pddl"), None, None, "domain")
    assert p["message"].startswith("cannot read the domain")


def test_usage_errors_exit_64_and_print_no_document(tmp_path):
    for args in (["--format", "xml", MAZE_RULES / "manual.json"], ["--format", "json"], ["--format"]):
        out = validate(*args)
        assert out.returncode == 64, (args, out.stderr)
        assert out.stdout == "" and "usage:" in out.stderr


def test_help_documents_the_json_format_and_exit_codes():
    out = validate("--help")
    assert out.returncode == 0
    for needle in ('"problems": [{"file": PATH, "rule": NAME or null, "field": WHERE or null,',
                   "exit codes: 0 every file valid, 1 some file invalid or unreadable", "64 usage error"):
        assert needle in out.stdout


# ----------------------------------------------------------------------------- structured issues in the library
def test_rule_errors_carry_structured_issues_that_read_as_their_lines(broken):
    with pytest.raises(RuleError) as info:
        load_rules(broken["typo"], {"islight": 1, "oat": 2, "ismoveable": 1, "posempty": 1})
    (issue,) = info.value.issues
    assert isinstance(issue, RuleIssue) and isinstance(issue, str)
    assert (issue.kind, issue.rule, issue.field) == ("unknown-predicate", "rule0", "relaxation[0].rule0.precond.islihgt")
    assert issue == issue.message == str(issue) and type(issue.message) is str and type(str(issue)) is str
    assert str(info.value) == f"{broken['typo']}: {issue.message}"
    back = pickle.loads(pickle.dumps(issue))
    assert (back.kind, back.rule, back.field, back.message) == (issue.kind, issue.rule, issue.field, issue.message)
    with pytest.raises(AttributeError):
        issue.rule = "other"
    rs = load_rules(MAZE_RULES / "manual.json")
    assert all(type(line) is str for line in check_rules(rs, {"oat": 2}))


# ----------------------------------------------------------------------------- the pre-commit hook
HOOKS_FILE = REPO / ".pre-commit-hooks.yaml"


def simple_hooks(text: str) -> list[dict]:
    """The few keys of a pre-commit manifest (a list of flat mappings), for when PyYAML is not installed."""
    hooks: list[dict] = []
    for raw in text.splitlines():
        line = raw.split(" #")[0].rstrip() if not raw.lstrip().startswith("#") else ""
        if not line.strip():
            continue
        if line.startswith("- "):
            hooks.append({})
            line = line[2:]
        key, _, value = line.strip().partition(":")
        value = value.strip()
        if value.startswith("[") and value.endswith("]"):
            hooks[-1][key] = [v.strip() for v in value[1:-1].split(",") if v.strip()]
        else:
            hooks[-1][key] = {"true": True, "false": False}.get(value, value)
    return hooks


def read_hooks() -> list[dict]:
    text = HOOKS_FILE.read_text()
    try:
        import yaml
    except ImportError:
        return simple_hooks(text)
    parsed = yaml.safe_load(text)
    assert simple_hooks(text) == parsed  # the fallback reads this manifest as PyYAML does
    return parsed


def the_hook() -> dict:
    (hook,) = [h for h in read_hooks() if h["id"] == "validate-rules"]
    return hook


def selected(hook: dict, paths: list[str]) -> list[str]:
    """The files pre-commit hands the hook: ``files`` and ``exclude`` are searched in each path."""
    files, exclude = re.compile(hook.get("files", "")), re.compile(hook.get("exclude", "^$"))
    return [p for p in paths if files.search(p) and not exclude.search(p)]


def command(hook: dict, user_args: list[str], filenames: list[str]) -> list[str]:
    """``entry`` + ``args`` + filenames as pre-commit runs them; ``llmflax`` is this interpreter's console
    script, or ``python -m up_llmflax.cli`` when it has none."""
    entry = shlex.split(hook["entry"])
    assert entry[0] == "llmflax"
    script = Path(sys.executable).with_name("llmflax")
    head = [str(script)] if script.is_file() else [sys.executable, "-m", "up_llmflax.cli"]
    return head + entry[1:] + list(hook.get("args", [])) + user_args + (filenames if hook["pass_filenames"] else [])


def test_hook_definition():
    hook = the_hook()
    assert hook["entry"] == "llmflax rules validate" and hook["language"] == "python"
    assert hook["pass_filenames"] is True and not hook.get("args")
    assert selected(hook, ["domains/mazenamo/rules/manual.json", "domains/mazenamo/domain.pddl",
                           "rules/mine.json", "domains/mazenamo/rules/llm-gemma3-12b.report.json",
                           "domains/mazenamo/rules/llm-gemma3-12b.report.md", "myrules/x.json",
                           "domains/mazenamo/problems/p01.pddl"]) == ["domains/mazenamo/rules/manual.json",
                                                                      "rules/mine.json"]


def user_repo(root: Path) -> Path:
    """A user's repository: a domain, its shipped rule files, a generation report, problems."""
    rules = root / "domains" / "mazenamo" / "rules"
    rules.mkdir(parents=True)
    shutil.copy(MAZE_DOMAIN, root / "domains" / "mazenamo" / "domain.pddl")
    for f in MAZE_RULES.glob("*.json"):
        shutil.copy(f, rules / f.name)
    (rules / "manual.report.json").write_text('{"not": "a rule file"}')
    (root / "README.md").write_text("rules for mazenamo\n")
    return root


def all_files(root: Path) -> list[str]:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file() and ".git" not in p.parts)


def test_hook_runs_as_pre_commit_runs_it(tmp_path):
    hook = the_hook()
    root = user_repo(tmp_path / "repo")
    user_args = ["--domain", "domains/mazenamo/domain.pddl"]  # args: in the user's .pre-commit-config.yaml
    files = selected(hook, all_files(root))
    assert files == [f"domains/mazenamo/rules/{f.name}" for f in sorted(MAZE_RULES.glob("*.json"))]
    out = subprocess.run(command(hook, user_args, files), cwd=root, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.count("ok   ") == len(files) and "checked against the domain" in out.stdout

    data = json.loads((root / "domains/mazenamo/rules/manual.json").read_text())
    data["relaxation"][0]["rule0"]["precond"] = {"islihgt": [0]}
    (root / "domains/mazenamo/rules/broken.json").write_text(json.dumps(data, indent=2))
    files = selected(hook, all_files(root))
    assert "domains/mazenamo/rules/broken.json" in files
    out = subprocess.run(command(hook, user_args, files), cwd=root, capture_output=True, text=True, timeout=120)
    assert out.returncode == 1
    assert "FAIL domains/mazenamo/rules/broken.json: relaxation[0].rule0.precond.islihgt: unknown predicate" \
        in out.stdout
    assert out.stdout.count("FAIL ") == 1 and out.stdout.count("ok   ") == len(files) - 1


def _git(*args, cwd: Path) -> None:
    subprocess.run(["git", "-c", "user.name=test", "-c", "user.email=test@example.invalid", "-c",
                    "commit.gpgsign=false", *args], cwd=cwd, check=True, capture_output=True, timeout=120)


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_pre_commit_installs_and_runs_the_hook(tmp_path):
    """The real pre-commit: the hook repository (this checkout, committed in a temporary git repo, as a
    user's ``repo:``/``rev:`` sees it) is installed into pre-commit's own virtualenv from PyPI, then run on a
    user's repository with ``args: [--domain, ...]``.  ``pre-commit try-repo`` would do the same but only
    sees committed, staged or modified tracked files, so it misses a hook file not yet committed."""
    pytest.importorskip("pre_commit")
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                            capture_output=True, text=True)
    if listed.returncode != 0:
        pytest.skip("the checkout is not a git work tree")
    hook_repo = tmp_path / "hook"
    for name in {*listed.stdout.splitlines(), ".pre-commit-hooks.yaml"}:
        src = REPO / name
        if src.is_file():
            (hook_repo / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(src, hook_repo / name)
    _git("init", "-q", cwd=hook_repo)
    _git("add", "-A", cwd=hook_repo)
    _git("commit", "-q", "-m", "hook", cwd=hook_repo)
    rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=hook_repo, capture_output=True, text=True,
                         check=True).stdout.strip()

    root = user_repo(tmp_path / "user")
    (root / ".pre-commit-config.yaml").write_text(
        f"repos:\n  - repo: {json.dumps(str(hook_repo))}\n    rev: {rev}\n    hooks:\n"
        "      - id: validate-rules\n        args: [--domain, domains/mazenamo/domain.pddl]\n")
    _git("init", "-q", cwd=root)
    _git("add", "-A", cwd=root)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("GIT_", "PRE_COMMIT"))}
    env["PRE_COMMIT_HOME"] = str(tmp_path / "pre-commit-home")

    def pre_commit_run() -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "pre_commit", "run", "--verbose", "--color", "never", "--files",
                               *all_files(root)], cwd=root, env=env, capture_output=True, text=True, timeout=1500)

    out = pre_commit_run()
    assert out.returncode == 0, out.stdout + out.stderr
    assert "validate LLM-Flax rule files" in out.stdout and "Passed" in out.stdout
    n_rules = len(list(MAZE_RULES.glob("*.json")))  # domain.pddl, the report and README.md are not handed over
    assert "FAIL " not in out.stdout and out.stdout.count("ok   ") == n_rules

    data = json.loads((root / "domains/mazenamo/rules/manual.json").read_text())
    data["complementary"]["oatt"] = data["complementary"]["oat"]
    (root / "domains/mazenamo/rules/broken.json").write_text(json.dumps(data, indent=2))
    _git("add", "-A", cwd=root)
    out = pre_commit_run()
    assert out.returncode == 1, out.stdout + out.stderr
    assert "Failed" in out.stdout
    assert "FAIL domains/mazenamo/rules/broken.json: complementary.oatt: unknown predicate 'oatt'" in out.stdout
    assert out.stdout.count("FAIL ") == 1 and out.stdout.count("ok   ") == n_rules

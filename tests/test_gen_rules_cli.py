"""``tools/gen_rules`` from the shell against a loopback fake Ollama: the artifact it writes passes
``rules validate`` and plans through the UP engine; failures give exit codes and advice."""

from __future__ import annotations

import json
import subprocess
import sys

from conftest import MAZE_DOMAIN, REPO, assert_artifact_plans
from test_rulegen import GOOD_COMP, GOOD_RELAX, MANUAL_RULE, stringify
from test_llm_backends import closed_port_url

GEN = REPO / "tools" / "gen_rules"


def gen(*args):
    return subprocess.run([sys.executable, str(GEN), *map(str, args)], capture_output=True, text=True, cwd=REPO,
                          timeout=120)


def test_gen_rules_writes_an_artifact_the_engine_plans_with(llm_server, tmp_path):
    fake = llm_server("ollama").by_kind([GOOD_RELAX], [GOOD_COMP])
    out = gen(MAZE_DOMAIN, "--url", fake.url, "-o", tmp_path)
    assert out.returncode == 0, out.stderr
    artifact = tmp_path / "llm-gemma3-12b.json"
    assert artifact.is_file() and (tmp_path / "llm-gemma3-12b.report.json").is_file()
    assert (tmp_path / "llm-gemma3-12b.report.md").read_text().count("| relaxation |") == 3
    assert "for every obstacle x0, pos x1 with islight(x0) and oat(x0, x1): remove x0" in out.stdout
    assert "oat(obstacle, pos): a kept obstacle brings its pos; a kept pos brings its obstacle" in out.stdout
    assert "relaxation: attempt 1 of 3" in out.stderr  # progress with timings
    assert_artifact_plans(artifact, timeout=20)


def test_gen_rules_to_a_named_file(llm_server, tmp_path):
    fake = llm_server("ollama").by_kind([GOOD_RELAX], [GOOD_COMP])
    target = tmp_path / "sub" / "mine.json"
    out = gen(MAZE_DOMAIN, "--url", fake.url, "-o", target, "-q")
    assert out.returncode == 0, out.stderr
    assert json.loads(target.read_text())["provenance"]["generator"]["backend"] == "ollama"
    assert (tmp_path / "sub" / "mine.report.json").is_file() and "attempt" not in out.stderr


def test_no_server_says_what_to_run_instead(tmp_path):
    out = gen(MAZE_DOMAIN, "--url", closed_port_url(), "-o", tmp_path / "out")
    assert out.returncode == 3
    assert "cannot connect" in out.stderr and "ollama serve" in out.stderr and "--backend llama-cpp" in out.stderr
    assert "--backend analytic" in out.stderr  # named, not switched to
    assert not (tmp_path / "out").exists()


def test_missing_model_says_how_to_pull_it(llm_server, tmp_path):
    fake = llm_server("ollama", models=("llama3.1:8b",))
    out = gen(MAZE_DOMAIN, "--url", fake.url, "--model", "qwen2.5:14b", "-o", tmp_path)
    assert out.returncode == 3 and "ollama pull qwen2.5:14b" in out.stderr and "llama3.1:8b" in out.stderr


def test_never_valid_exits_2_with_a_report_and_no_artifact(llm_server, tmp_path):
    bad = json.dumps({"rule0": stringify(MANUAL_RULE)})
    fake = llm_server("ollama").by_kind([bad] * 2, [GOOD_COMP])
    out = gen(MAZE_DOMAIN, "--url", fake.url, "-o", tmp_path, "--attempts", "2")
    assert out.returncode == 2, out.stderr
    assert "no answer without format errors in 2 attempt" in out.stderr and "is a string" in out.stderr
    assert not (tmp_path / "llm-gemma3-12b.json").exists()
    report = json.loads((tmp_path / "llm-gemma3-12b.report.json").read_text())
    assert report["ok"] is False and len(report["kinds"]["relaxation"]["attempts"]) == 2


def test_bad_domain_file(tmp_path):
    out = gen(tmp_path / "nope.pddl")
    assert out.returncode == 1 and "nope.pddl: no such file" in out.stderr
    broken = tmp_path / "broken.pddl"
    broken.write_text("(define (domain d) (:predicates (p ?x)")
    out = gen(broken, "--url", closed_port_url())
    assert out.returncode == 1 and "broken.pddl" in out.stderr and "cannot parse the domain" in out.stderr

"""What a row measured, by content: the domain and problem files, the rule artifact and GNN model a
configuration resolves to for that domain, and the code.

A row's key holds the digest of all of these, so resuming into a folder never reuses a row of
another domain file, another problem with the same name, another rule artifact or model behind
the same tag, or other code; the report lists them per configuration (and says so loudly when
one table mixes them).
"""

from __future__ import annotations

import functools
import hashlib
import json
import subprocess
from pathlib import Path
from typing import Any, Mapping

from ..errors import BenchError, LLMFlaxError
from ..planner import ANALYTIC, model_choice, rule_choice
from ..task.from_pddl import domain_task
from .configs import ConfigSpec

#: the packages whose source is the code a worker runs
SOURCE_ROOTS = ("up_llmflax", "scorers", "rulegen")


def _root() -> Path:
    return Path(__file__).resolve().parents[2]


def _sources() -> list[Path]:
    root = _root()
    return sorted(p for name in SOURCE_ROOTS for p in (root / name).rglob("*.py"))


@functools.lru_cache(maxsize=4)
def _digest_of(stamp: tuple) -> str:
    h = hashlib.sha256()
    root = _root()
    for path, _, _ in stamp:
        h.update(str(Path(path).relative_to(root)).encode() + b"\0")
        h.update(Path(path).read_bytes())
    return "src-" + h.hexdigest()[:12]


def source_digest() -> str:
    """A digest of the package's Python source: equal for equal code, whatever the checkout."""
    stamp = tuple((str(p), p.stat().st_mtime_ns, p.stat().st_size) for p in _sources())
    return _digest_of(stamp)


@functools.lru_cache(maxsize=1)
def git_commit() -> str:
    """The checkout's commit (``+dirty`` with local edits), for the reader; not part of any key."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short=10", "HEAD"], cwd=_root(), capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=_root(),
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "-"


@functools.lru_cache(maxsize=4096)
def _file_digest(path: str, mtime: int, size: int) -> str:
    return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def file_digest(path: str | Path) -> str:
    st = Path(path).stat()
    return _file_digest(str(path), st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=64)
def _domain(path: str, digest: str):
    return domain_task(path)


def artifacts(spec: ConfigSpec, domain: Path) -> dict[str, str]:
    """The rule artifact and GNN model ``spec`` resolves to on ``domain``, by content."""
    if spec.engine != "llmflax":
        return {}
    try:
        task = _domain(str(domain), file_digest(domain))
        rules = rule_choice(spec.params, task)
        model = model_choice(spec.params, task)
    except LLMFlaxError as exc:
        raise BenchError(f"configuration {spec.name!r} on {domain}: {exc}") from exc
    if rules is None:
        shown = "none"
    elif rules == ANALYTIC:
        shown = ANALYTIC  # made by the code, which the code digest covers
    elif isinstance(rules, str):
        shown = f"{Path(rules).name} {file_digest(rules)}"
    else:
        shown = "<in-memory RuleSet>"
    return {"rules": shown, "model": f"{model.name} {file_digest(model)}" if model is not None else "none"}


def job_content(spec: ConfigSpec, domain: Path, problem: Path, code: str) -> dict[str, str]:
    """Everything a row's numbers depend on besides the configuration's parameters."""
    return {"domain": file_digest(domain), "problem": file_digest(problem), **artifacts(spec, domain), "code": code}


def content_key(content: Mapping[str, Any]) -> str:
    return hashlib.sha256(json.dumps(dict(content), sort_keys=True).encode()).hexdigest()[:16]


__all__ = ["artifacts", "content_key", "file_digest", "git_commit", "job_content", "source_digest"]

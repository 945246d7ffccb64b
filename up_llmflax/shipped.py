"""The one lookup of what ships under ``domains/`` (and extra dirs): domain files, rule artifacts
and GNN models.

An artifact matches a task when its header's predicate fingerprint equals the task's; the
domain name is only a hint (UP problems carry no domain name).  Extra search directories can
be given in the ``LLMFLAX_DOMAINS_PATH`` environment variable (``os.pathsep``-separated), each
laid out like ``domains/``: ``<domain>/rules/<tag>.json``.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import domains

log = logging.getLogger(__name__)

#: Preferred tags when the user asks for no tag in particular, best first.
PREFERENCE = ("manual", "analytic", "llm")


@dataclass(frozen=True)
class ShippedArtifact:
    path: Path
    tag: str
    domain_name: str
    fingerprint: str


def domain_dirs() -> list[Path]:
    """``domains/`` of this package, then the folders of ``LLMFLAX_DOMAINS_PATH``."""
    dirs = [Path(domains.__file__).parent]
    extra = os.environ.get("LLMFLAX_DOMAINS_PATH", "")
    dirs += [Path(p) for p in extra.split(os.pathsep) if p]
    return dirs


def _heads(dirs: tuple[Path, ...], pattern: str, what: str, make):
    """``make(path, json)`` for every JSON file matching ``pattern`` under ``dirs``; bad files are skipped."""
    found = []
    for root in dirs:
        for path in sorted(root.glob(pattern)):
            try:
                found.append(make(path, json.loads(path.read_text())))
            except (OSError, ValueError, KeyError, TypeError) as exc:
                log.warning("ignoring %s: not a readable %s (%s)", path, what, exc)
    return tuple(found)


@lru_cache(maxsize=8)
def _scan(dirs: tuple[Path, ...]) -> tuple[ShippedArtifact, ...]:
    return _heads(dirs, "*/rules/*.json", "rule artifact", lambda path, head: ShippedArtifact(
        path, path.stem, head["domain"]["name"], head["domain"]["predicates_fingerprint"]))


def artifacts_for(fingerprint: str) -> list[ShippedArtifact]:
    """Shipped artifacts for a domain, preferred tags first."""
    matches = [a for a in _scan(tuple(domain_dirs())) if a.fingerprint == fingerprint]
    rank = {t: i for i, t in enumerate(PREFERENCE)}
    return sorted(matches, key=lambda a: (rank.get(a.tag, len(rank)), a.tag))


def domain_file(name: str) -> Path:
    """``<dir>/<name>/domain.pddl`` of the first domains folder that has it."""
    for root in domain_dirs():
        path = root / name / "domain.pddl"
        if path.is_file():
            return path
    raise FileNotFoundError(f"no shipped domain '{name}' (looked in {', '.join(map(str, domain_dirs()))})")


@dataclass(frozen=True)
class ShippedModel:
    path: Path
    domain_name: str
    fingerprint: str
    features: tuple[str, ...] = ()  # extra node features it was trained with (scorers.features)


@lru_cache(maxsize=8)
def _scan_models(dirs: tuple[Path, ...]) -> tuple[ShippedModel, ...]:
    return _heads(dirs, "*/models/*.meta.json", "model description", lambda meta, head: ShippedModel(
        meta.with_name(head["model_file"]), head["domain_name"], head["domain_fingerprint"],
        tuple(head["schema"].get("features", ()))))


def models_for(fingerprint: str) -> list[ShippedModel]:
    """Shipped GNN models trained for a domain (by predicate fingerprint): those without extra node
    features (the paper's kind) first, then by file name."""
    found = [m for m in _scan_models(tuple(domain_dirs())) if m.fingerprint == fingerprint and m.path.is_file()]
    return sorted(found, key=lambda m: (bool(m.features), m.path.name))

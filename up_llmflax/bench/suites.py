"""Problem suites: a directory of PDDL problems, or a named preset.

Presets point at the public benchmark sets in ``../shared/benchmarks`` (beside the repository;
``--shared`` moves it). A preset runs the dev set, problems 0–9 of each folder; ``--limit N``
takes the first N instead (the folders hold 100–300 problems):

* ``mazenamo-paper`` — the paper's eight MazeNamo benchmarks (``dev_10x10_easy`` …
  ``dev_15x15_hard``) at its timeouts: 10 s for 10x10, 30 s for 12x12, 40 s for 15x15. The LLM
  configurations default to the paper's Gemma3-12B rules (``paper-gemma3-12b``, transcribed).
* ``difficultlogistics`` — ``dev`` at 40 s.
* ``sokomindplus`` — ``dev_15x15``, ``dev_18x18``, ``dev_20x20`` at 40 s.
* ``ipc`` — seven classic IPC domains (blocks, elevators, freecell, gripper, logistics, miconic,
  transport; every task, each folder with its own ``domain.pddl``) at 30 s: domains we never
  tuned for, with no shipped rules or model.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from ..errors import BenchError


@dataclass(frozen=True)
class Suite:
    name: str          # e.g. "10x10_hard"; a row's benchmark key
    label: str         # e.g. "10x10 Hard" (the paper's task name)
    domain: Path
    problems: tuple[Path, ...]
    timeout: float
    group: str = ""    # grid size or other family (for "SR vs difficulty")
    level: str = ""    # difficulty within the group


@dataclass(frozen=True)
class Preset:
    name: str
    benchmark: str                      # folder under benchmarks/
    suites: tuple[tuple[str, float], ...]  # (folder, timeout)
    llm_rules: str | None = None        # default artifact of the LLM configurations
    description: str = ""
    problems: int | None = 10           # the dev sets are problems 0-9 of each folder


PRESETS = {
    "mazenamo-paper": Preset(
        "mazenamo-paper", "mazenamo",
        tuple((f"dev_{s}", t) for s, t in (("10x10_easy", 10), ("10x10_medium", 10), ("10x10_hard", 10),
                                           ("12x12_medium", 30), ("12x12_hard", 30), ("12x12_expert", 30),
                                           ("15x15_medium", 40), ("15x15_hard", 40))),
        llm_rules="paper-gemma3-12b",
        description="the paper's eight MazeNamo benchmarks at 10/30/40 s"),
    "difficultlogistics": Preset("difficultlogistics", "difficultlogistics", (("dev", 40.0),),
                                 description="DifficultLogistics dev at 40 s"),
    "sokomindplus": Preset("sokomindplus", "sokomindplus",
                           (("dev_15x15", 40.0), ("dev_18x18", 40.0), ("dev_20x20", 40.0)),
                           description="SokomindPlus dev sets at 40 s"),
    "ipc": Preset("ipc", "ipc",
                  tuple((d, 30.0) for d in ("blocks", "elevators", "freecell", "gripper", "logistics", "miconic",
                                            "transport")),
                  description="seven classic IPC domains, every task, at 30 s", problems=None),
}


def _natural(path: Path):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def problem_files(folder: Path) -> tuple[Path, ...]:
    if not folder.is_dir():
        raise BenchError(f"{folder}: no such problem directory")
    files = tuple(sorted((p for p in folder.glob("*.pddl") if "domain" not in p.name), key=_natural))
    if not files:
        raise BenchError(f"{folder}: no .pddl problem files in it")
    return files


def _label(name: str) -> tuple[str, str, str]:
    """"10x10_hard" -> ("10x10 Hard", "10x10", "hard"); other names keep their form."""
    m = re.fullmatch(r"(\d+x\d+)(?:_(\w+))?", name)
    if not m:
        return name, name, ""
    group, level = m.group(1), m.group(2) or ""
    return (f"{group} {level.capitalize()}".strip(), group, level)


def preset_suites(name: str, shared: Path, only: list[str] | None = None, limit: int | None = None) -> list[Suite]:
    if name not in PRESETS:
        raise BenchError(f"unknown preset {name!r}; choose from {', '.join(PRESETS)}")
    preset = PRESETS[name]
    root = shared / "benchmarks" / preset.benchmark
    if not root.is_dir():
        raise BenchError(f"preset {name!r}: {root} not found (set --shared to the folder holding benchmarks/)")
    names = [folder.removeprefix("dev_") for folder, _ in preset.suites]
    if only:
        unknown = [s for s in only if s not in names]
        if unknown:
            raise BenchError(f"preset {name!r} has no suite(s) {unknown}; it has {', '.join(names)}")
    out = []
    for (folder, timeout), short in zip(preset.suites, names):
        if only and short not in only:
            continue
        label, group, level = _label(short)
        domain = next((d for d in (root / folder / "domain.pddl", root / "domain.pddl") if d.is_file()), None)
        if domain is None:
            raise BenchError(f"preset {name!r}: no domain.pddl in {root / folder} or {root}")
        files = problem_files(root / folder)[:limit if limit is not None else preset.problems]
        out.append(Suite(short, label, domain, files, float(timeout), group, level))
    return out


def directory_suite(domain: Path, folder: Path, timeout: float, limit: int | None = None) -> Suite:
    if not domain.is_file():
        raise BenchError(f"--domain {domain}: no such file")
    label, group, level = _label(folder.name.removeprefix("dev_"))
    return Suite(folder.name, label, domain, problem_files(folder)[:limit], float(timeout), group, level)

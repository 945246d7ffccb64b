"""Run unified-planning's own engine report (``up_test_cases/report.py``) on the ``llmflax`` engine.

::

    .venv/bin/python tests/up_report_support.py llmflax fast-downward -m oneshot

runs UP's ``report.py`` unchanged -- its argument parser, case loading, ``report_oneshot`` and
``check_result`` (UP's validator judges every plan), its error list and exit code (1 when any
engine has an error) -- after two things the plain ``python .../up_test_cases/report.py llmflax``
cannot do with the unified-planning 1.3.0 wheel:

* register the engine: ``report.py`` builds UP's factory from ``up.ini`` files only, so
  ``import up_llmflax`` (which registers ``llmflax``) is done first;
* choose the case packages (``-p``, one of report.py's own options) when none are given: the
  largest packages of ``builtin`` whose cases can be built, plus ``unified_planning.test`` (the
  other default package).  report.py's default, ``builtin``, stops with ``AssertionError: Detected
  0 domains, only 1 is accepted`` because the wheel lacks the ``pddl_files`` folders that eight of
  its modules read (see :func:`report_packages`), and the ``-b`` option cannot help: it filters
  cases by name after all of them were loaded.

Then it prints a summary table per category of cases (:func:`summary_table`), parsed from the
report's own lines.  ``tests/test_up_report.py`` runs this and checks the figures.
"""

from __future__ import annotations

import ast
import functools
import importlib
import importlib.util
import io
import os
import pkgutil
import re
import runpy
import sys
from collections import Counter
from dataclasses import dataclass

import up_test_cases

UP_TEST_CASES = os.path.dirname(up_test_cases.__file__)
REPORT = os.path.join(UP_TEST_CASES, "report.py")


def _importable() -> None:
    # report.py and the case modules import their helpers as the top-level module "utils", and
    # name the cases' package "builtin": both live in up_test_cases' folder (a script's own folder
    # is on sys.path when report.py runs as a script; run from here, it must be added)
    if UP_TEST_CASES not in sys.path:
        sys.path.insert(0, UP_TEST_CASES)


def _helper(module) -> str | None:
    get = getattr(module, "get_test_cases", None)
    return get.func.__name__ if isinstance(get, functools.partial) else None


def report_packages() -> tuple[list[str], dict[str, str]]:
    """``(packages, left_out)``: the largest packages and modules of ``builtin`` whose subtree
    has no case module reading missing PDDL files, with ``unified_planning.test`` last; and each
    module left out with the folder it would read.

    A module's cases are PDDL-backed when its ``get_test_cases`` is ``partial(_get_pddl_test_cases,
    <its folder>/pddl_files, ...)`` (``up_test_cases/utils.py``); when that folder is missing,
    ``glob`` finds no domain and the function's first assertion fails.  A package whose
    ``get_test_cases`` is ``partial(_get_test_cases, <itself>)`` (or absent) gathers its modules'
    cases the way report.py does; one with a function of its own is a leaf."""
    _importable()
    left_out: dict[str, str] = {}

    def walk(name: str) -> list[str]:
        module = importlib.import_module(name)
        helper = _helper(module)
        if helper == "_get_pddl_test_cases":
            folder = module.get_test_cases.args[0]
            if not os.path.isdir(folder):
                left_out[name] = os.path.relpath(folder, UP_TEST_CASES)
                return []
            return [name]
        if not hasattr(module, "__path__") or (hasattr(module, "get_test_cases") and helper != "_get_test_cases"):
            return [name]
        children = [f"{name}.{child}" for _, child, _ in pkgutil.iter_modules(module.__path__)]
        parts = {child: walk(child) for child in children}
        if all(parts[child] == [child] for child in children):
            return [name]  # every module of it can be loaded: let report.py walk it
        return [leaf for child in children for leaf in parts[child]]

    return walk("builtin") + ["unified_planning.test"], left_out


def main(argv: list[str]) -> int:
    """Run report.py with ``argv`` (``-p`` from :func:`report_packages` unless given) and print
    the summary table; return report.py's exit code."""
    import up_llmflax  # noqa: F401  registers "llmflax" with UP's factory

    if not {"-p", "--packages", "-e", "--extra-packages"} & set(argv):
        argv = [*argv, "-p", *report_packages()[0]]
    _importable()
    out, tee = sys.stdout, _Tee(sys.stdout)
    sys.argv = [REPORT, *argv]
    code = 0
    try:
        sys.stdout = tee
        runpy.run_path(REPORT, run_name="__main__")
    except SystemExit as exc:  # report.py exits with 1 when any engine had an error
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        sys.stdout = out
    report = parse(tee.captured.getvalue())
    print("\nSummary (parsed from the report above):\n")
    for engine in report.engines:
        print(f"engine {engine}:\n")
        print(summary_table(report, engine))
        print()
    return code


class _Tee(io.TextIOBase):
    def __init__(self, stream):
        self.stream, self.captured = stream, io.StringIO()

    def write(self, text):
        self.captured.write(text)
        return self.stream.write(text)

    def flush(self):
        self.stream.flush()


# --- reading report.py's output ---------------------------------------------------------------

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_ROW = re.compile(r"^\|\s+(?P<engine>\S+)\s+(?P<status>CRASH|[A-Z_]+)\b\s*(?P<rest>.*)$")

#: outcome kinds, in the order of the table's columns
KINDS = ("valid", "unsolvable", "refused", "timeout", "no plan", "warning", "error")


@dataclass(frozen=True)
class Row:
    case: str
    engine: str
    status: str  # a PlanGenerationResultStatus name, or CRASH
    outcome: str  # report.py's outcome text: "OK(Valid)", "Err(...)", "WARN(...)", ...

    @property
    def kind(self) -> str:
        """One of :data:`KINDS`, from report.py's own verdict (``check_result``)."""
        if self.status == "CRASH" or "Err(" in self.outcome:
            return "error"  # report.py lists it under "Oneshot errors"
        if "WARN(" in self.outcome:
            return "warning"
        if "OK(Valid)" in self.outcome:
            return "valid"  # a plan UP's validator accepted
        if self.status.startswith("UNSOLVABLE_"):
            return "unsolvable"  # said of an unsolvable case (of a solvable one it is an error above)
        if self.status == "UNSUPPORTED_PROBLEM":
            return "refused"  # the kind was claimed, but solve refused it
        if self.status == "TIMEOUT":
            return "timeout"
        return "no plan"


@dataclass
class Report:
    rows: list[Row]
    cases: list[str]  # every case loaded, in report order (those run, then those skipped)
    skipped: list[str]  # "Oneshot problems skipped": no engine of the run supports their kind
    errors: list[tuple[str, str]]  # report.py's "Oneshot errors" list: (engine, case)

    @property
    def engines(self) -> list[str]:
        return list(dict.fromkeys(r.engine for r in self.rows))

    def of(self, engine: str) -> list[Row]:
        return [r for r in self.rows if r.engine == engine]


def parse(text: str) -> Report:
    """report.py's oneshot section: a case name on a line of its own, then one ``|  engine
    STATUS  time  outcome`` line per engine that supports its kind; then the cases skipped and
    the errors."""
    lines = [_ANSI.sub("", line).rstrip() for line in text.splitlines()]
    start = lines.index("ONESHOT PLANNING:")
    rows, cases, skipped, errors = [], [], [], []
    section, case = "cases", None
    for line in lines[start + 1:]:
        if not line.strip():
            continue
        if line.startswith("Oneshot problems skipped"):
            # "...: ALL" names none: no engine of the run took any case, and the cases are not listed
            section = "other" if line.endswith("ALL") else "skipped"
            continue
        if line.startswith("Oneshot errors:"):
            section = "errors"
            continue
        if line.endswith(":") and not line.startswith((" ", "|")) and section != "cases":
            section = "other"  # another mode's section, or another list
            continue
        if section == "cases":
            match = _ROW.match(line)
            if match:
                rows.append(Row(case, match["engine"], match["status"], match["rest"].strip()))
            elif line.startswith(("ANYTIME", "VALIDATION", "GROUNDING", "PLAN REPAIR")):
                section = "other"
            else:
                case = line.strip()
                cases.append(case)
        elif section == "skipped":
            skipped.append(line.strip())
        elif section == "errors":
            errors.append(tuple(ast.literal_eval(line.strip())))  # printed as str((engine, case))
    return Report(rows, cases + skipped, skipped, errors)


def category(case: str) -> str:
    """``builtin.classical.basic_problems:basic`` -> ``classical``; UP's examples
    (``unified_planning.test:test:...``) -> ``examples``."""
    package = case.split(":", 1)[0]
    if package == "unified_planning.test":
        return "examples"
    return package.split(".")[1]


def case_id(case: str) -> str:
    """The name ``tests/test_up_cases.py`` gives the same case: ``<module>:<the module's own name
    for it>``, the module dotted (report.py joins the modules under a ``-p`` package with ``:``:
    ``builtin.multiagent:depot:x`` -> ``builtin.multiagent.depot:x``, while
    ``builtin.hierarchical:htn:y`` stays, ``htn:y`` being the module's name for it); UP's examples
    as ``examples:<name>``."""
    parts = case.split(":")
    if parts[0] == "unified_planning.test":
        return "examples:" + ":".join(parts[2:])
    _importable()
    module = parts.pop(0)
    while len(parts) > 1 and importlib.util.find_spec(f"{module}.{parts[0]}") is not None:
        module += "." + parts.pop(0)
    return module + ":" + ":".join(parts)


def counts(report: Report, engine: str) -> dict[str, Counter]:
    """Per category: ``cases`` loaded, ``run`` (the engine supports the kind), ``unsupported``
    (report.py did not run it: the engine's ``supports`` says no), and one count per kind."""
    run = {r.case: r for r in report.of(engine)}
    out: dict[str, Counter] = {}
    for case in report.cases:
        c = out.setdefault(category(case), Counter())
        c["cases"] += 1
        if case in run:
            c["run"] += 1
            c[run[case].kind] += 1
        else:
            c["unsupported"] += 1
    return out


def summary_table(report: Report, engine: str) -> str:
    """A Markdown table of :func:`counts`, one row per category and a total."""
    per = counts(report, engine)
    total = sum(per.values(), Counter())
    columns = ["cases", "run", *KINDS, "unsupported"]
    lines = ["| category | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for name, c in [*sorted(per.items()), ("**total**", total)]:
        lines.append(f"| {name} | " + " | ".join(str(c[k]) for k in columns) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

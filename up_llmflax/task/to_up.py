"""PDDL files as a unified-planning ``Problem``, through our own parser.

UP's PDDL reader refuses some PDDL that real domains use and Fast Downward reads, ``either``
types above all.  :func:`read_pddl` parses with :mod:`.from_pddl` (which compiles ``either`` to a
common supertype plus a static predicate), writes the task back as plain PDDL and hands that to
UP's reader, so the engine gets a problem it can take.  Action names and parameters are kept, so
a plan of the returned problem is a plan of the files.
"""

from __future__ import annotations

from pathlib import Path

from unified_planning.io import PDDLReader

from ..errors import PDDLParseError
from .from_pddl import task_from_pddl
from .to_pddl import domain_pddl, problem_pddl


def read_pddl(domain_file: str | Path, problem_file: str | Path):
    """The unified-planning ``Problem`` of ``domain_file`` and ``problem_file``.

    Errors name the file and line (:class:`PDDLParseError`) or the unsupported feature
    (:class:`~up_llmflax.errors.UnsupportedProblemError`), as ``llmflax solve`` reports them."""
    task = task_from_pddl(domain_file, problem_file)
    try:
        return PDDLReader().parse_problem_string(domain_pddl(task), problem_pddl(task))
    except Exception as exc:  # UP's reader raises many types; none is expected on our own output
        raise PDDLParseError(f"{problem_file}: unified-planning cannot read the problem as we rewrote it: "
                             f"{type(exc).__name__}: {exc}") from exc


__all__ = ["read_pddl"]

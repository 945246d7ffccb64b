"""Build a :class:`~up_llmflax.task.model.Task` straight from PDDL files with tarski.

Parsing a 15x15 MazeNamo problem takes ~0.3 s this way against ~1.7 s through UP's reader,
which is why the command line uses it.
"""

from __future__ import annotations

from pathlib import Path

from tarski.fstrips import AddEffect, DelEffect
from tarski.io import PDDLReader
from tarski.syntax import CompoundFormula, Connective, Tautology
from tarski.syntax.formulas import Atom
from tarski.syntax.sorts import Interval

from ..errors import PDDLParseError, UnsupportedProblemError
from .model import EQUALITY, ROOT_TYPE, ActionSchema, Literal, Task, canonical_name


def domain_signature(domain_file: str | Path) -> tuple[str, dict[str, tuple[str, ...]]]:
    """The domain's name and its predicates' argument types (no problem file needed)."""
    name, preds, _ = domain_declarations(domain_file)
    return name, preds


def domain_arities(domain_file: str | Path) -> tuple[str, dict[str, int]]:
    """The domain's name and its predicates' arities."""
    name, sig = domain_signature(domain_file)
    return name, {p: len(types) for p, types in sig.items()}


def domain_declarations(domain_file: str | Path) -> tuple[str, dict[str, tuple[str, ...]], dict[str, str]]:
    """Name, predicate argument types, and each type's parent type, of a domain file."""
    reader = _read_domain(domain_file)
    lang = reader.problem.language
    return canonical_name(reader.problem.domain_name), _predicates(lang), _type_parents(lang)


def task_from_pddl(domain_file: str | Path, problem_file: str | Path) -> Task:
    """Parse ``domain_file`` and ``problem_file``; errors name the file."""
    return _build(domain_file, problem_file)


def domain_task(domain_file: str | Path) -> Task:
    """The domain alone as a :class:`Task`: its types, predicates, action schemas and constants,
    with no initial state and no goal (for analyses of the domain, e.g. rule synthesis)."""
    return _build(domain_file, None)


# ----------------------------------------------------------------------------- reading
def _read_domain(domain_file: str | Path) -> PDDLReader:
    reader = PDDLReader(raise_on_error=True, strict_with_requirements=False)
    try:
        reader.parse_domain(str(domain_file))
    except Exception as exc:  # tarski raises many types; keep the message, name the file
        raise PDDLParseError(f"{domain_file}: cannot parse domain: {exc}") from exc
    return reader


def _sort_name(sort) -> str:
    return ROOT_TYPE if sort.name == ROOT_TYPE else canonical_name(sort.name)


def _type_parents(lang) -> dict[str, str]:
    parents = {}
    for sort in lang.sorts:
        if sort.name == ROOT_TYPE or isinstance(sort, Interval) or sort.builtin:
            continue  # tarski's numeric sorts (number, real, int, ...) are intervals
        parent = lang.immediate_parent.get(sort)
        parents[canonical_name(sort.name)] = _sort_name(parent) if parent is not None else ROOT_TYPE
    return parents


def _predicates(lang) -> dict[str, tuple[str, ...]]:
    return {canonical_name(str(p.name)): tuple(_sort_name(s) for s in p.sort) for p in lang.predicates if not p.builtin}


class _Terms:
    """Tarski terms, atoms and formulas as the task model's tuples and literals."""

    def __init__(self, domain_file: str | Path):
        self.domain_file = domain_file

    @staticmethod
    def term(t) -> str:
        name = t.symbol if hasattr(t, "symbol") and str(getattr(t, "symbol", "")).startswith("?") else t.name
        return "?" + canonical_name(name.lstrip("?")) if name.startswith("?") else canonical_name(name)

    def atom(self, a) -> tuple:
        pname = str(a.predicate.name)
        if pname == "!=":
            raise UnsupportedProblemError(f"{self.domain_file}: '!=' is not supported")
        pred = EQUALITY if pname == "=" else canonical_name(pname)
        return (pred,) + tuple(self.term(t) for t in a.subterms)

    def literals(self, f, where: str) -> list[Literal]:
        if isinstance(f, Tautology):
            return []
        if isinstance(f, Atom):
            return [Literal(True, self.atom(f))]
        if isinstance(f, CompoundFormula) and f.connective == Connective.And:
            return [lit for sub in f.subformulas for lit in self.literals(sub, where)]
        if isinstance(f, CompoundFormula) and f.connective == Connective.Not and isinstance(f.subformulas[0], Atom):
            return [Literal(False, self.atom(f.subformulas[0]))]
        raise UnsupportedProblemError(f"{where}: condition '{f}' is not a conjunction of literals")

    def schema(self, act) -> ActionSchema:
        params = tuple(("?" + canonical_name(p.symbol.lstrip("?")), _sort_name(p.sort)) for p in act.parameters)
        pre = self.literals(act.precondition, f"{self.domain_file}: action '{act.name}'")
        adds, dels = [], []
        for e in act.effects:
            if not isinstance(e.condition, Tautology) or not isinstance(e, (AddEffect, DelEffect)):
                raise UnsupportedProblemError(f"{self.domain_file}: action '{act.name}': effect '{e}' is not a "
                                              "plain add/delete effect")
            (adds if isinstance(e, AddEffect) else dels).append(self.atom(e.atom))
        return ActionSchema(canonical_name(act.name), params, tuple(pre), tuple(adds), tuple(dels))


def _build(domain_file: str | Path, problem_file: str | Path | None) -> Task:
    reader = _read_domain(domain_file)
    constants = {canonical_name(c.name) for c in reader.problem.language.constants()}
    if problem_file is None:
        problem = reader.problem
    else:
        try:
            problem = reader.parse_instance(str(problem_file))
        except Exception as exc:
            raise PDDLParseError(f"{problem_file}: cannot parse problem: {exc}") from exc
    lang = problem.language
    terms = _Terms(domain_file)
    schemas = tuple(terms.schema(act) for act in problem.actions.values())
    if problem_file is None:
        init, goal = frozenset(), ()
    else:
        init = frozenset(terms.atom(a) for a in problem.init.as_atoms())
        goal = tuple(terms.literals(problem.goal, f"{problem_file}: goal"))
    return Task(
        domain_name=canonical_name(problem.domain_name),
        problem_name=canonical_name(problem.name) if problem_file is not None else "domain-only",
        types=_type_parents(lang), predicates=_predicates(lang), actions=schemas,
        objects={canonical_name(c.name): _sort_name(c.sort) for c in lang.constants()},
        constants=frozenset(constants), init=init, goal=goal,
    )


__all__ = ["task_from_pddl", "domain_task", "domain_signature", "domain_arities", "domain_declarations"]

"""Build a :class:`~up_llmflax.task.model.Task` straight from PDDL files.

Our own reader, for the PDDL that classical domains use: typing with types declared in any order
and ``(either ...)`` types, domain constants, negative preconditions and equality, ADL conditions
(``or``, ``imply``, ``forall``, ``exists``) and effects (``when``, ``forall``), and action costs
(``:action-costs``: ``(increase (total-cost) N)`` or a static function such as ``(distance ?a
?b)``, valued in the initial state, with ``(:metric minimize (total-cost))``).  What it cannot
plan with — numeric fluents beyond action costs, durative actions, processes and events, derived
predicates — is refused with one ``unsupported: ...`` message, in the words the engine uses for
the same problem.  Errors name the file and line.

It parses a 15x15 MazeNamo problem in a few tens of milliseconds.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

from ..errors import PDDLParseError, UnsupportedProblemError
from .model import (EQUALITY, ROOT_TYPE, ActionSchema, Literal, Task, canonical_name, conjoin, formula_literals,
                    is_conjunction, is_subtype, top_literals, type_ancestors)


def either_type(types) -> str:
    """The name of the union type ``(either a b ...)`` while reading (compiled away before the task)."""
    return "(either " + " ".join(sorted(set(types))) + ")"


def either_members(t: str) -> tuple[str, ...] | None:
    return tuple(t[len("(either "):-1].split()) if t.startswith("(either ") else None

#: the words both entry points use for what cannot be planned with (see ``up_llmflax.engine``)
UNSUPPORTED = {
    "durative": "durative actions",
    "numeric": "numeric fluents (beyond action costs)",
    "processes": "processes and events",
    "derived": "derived predicates",
}


def unsupported(*what: str) -> UnsupportedProblemError:
    return UnsupportedProblemError("unsupported: " + ", ".join(what))


# ----------------------------------------------------------------------------- s-expressions
class _List(list):
    line = 0


_TOKEN = re.compile(r"\(|\)|[^\s()]+")


def _parse(text: str, source: str) -> _List:
    """The single top-level list of a PDDL file; errors name the file and line. ``source`` reads
    ``"<path>: cannot parse the <domain|problem>"``."""
    stack: list[_List] = []
    top: list[_List] = []
    for lineno, line in enumerate(text.splitlines(), 1):
        for tok in _TOKEN.findall(line.split(";", 1)[0]):
            if tok == "(":
                node = _List()
                node.line = lineno
                stack.append(node)
            elif tok == ")":
                if not stack:
                    raise PDDLParseError(f"{source}: line {lineno}: ')' without a matching '('")
                node = stack.pop()
                (stack[-1] if stack else top).append(node)
            else:
                if not stack:
                    raise PDDLParseError(f"{source}: line {lineno}: {tok!r} outside of any parentheses")
                stack[-1].append(tok.lower())
    if stack:
        raise PDDLParseError(f"{source}: line {stack[-1].line}: '(' not closed by the end of the file")
    if len(top) != 1 or not top[0] or top[0][0] != "define":
        raise PDDLParseError(f"{source}: expected one (define ...) form")
    return top[0]


def _line(node) -> int:
    return getattr(node, "line", 0)


class _Reader:
    """One file being read: errors name it and the line."""

    what = "file"

    def __init__(self, source: str):
        self.path = source
        self.source = f"{source}: cannot parse the {self.what}"

    def error(self, node, message: str) -> PDDLParseError:
        return PDDLParseError(f"{self.source}: line {_line(node)}: {message}")

    def typed_list(self, items, node) -> list[tuple[str, str]]:
        """``a b - t c - (either x y) d`` -> [(a, t), (b, t), (c, (either x y)), (d, object)]."""
        out: list[tuple[str, str]] = []
        pending: list[str] = []
        i = 0
        while i < len(items):
            item = items[i]
            if item == "-":
                if i + 1 >= len(items):
                    raise self.error(node, "'-' without a type after it")
                t = self.type_name(items[i + 1], node)
                out += [(p, t) for p in pending]
                pending = []
                i += 2
                continue
            if isinstance(item, list):
                raise self.error(node, f"unexpected list {self.show(item)} in a typed list")
            pending.append(item)
            i += 1
        return out + [(p, ROOT_TYPE) for p in pending]

    def type_name(self, t, node) -> str:
        if isinstance(t, list):
            if len(t) >= 2 and t[0] == "either":
                return either_type(canonical_name(x) for x in t[1:])
            raise self.error(node, f"bad type {self.show(t)}")
        return ROOT_TYPE if t == ROOT_TYPE else canonical_name(t)

    @staticmethod
    def show(x) -> str:
        return x if isinstance(x, str) else "(" + " ".join(_Reader.show(y) for y in x) + ")"


# ----------------------------------------------------------------------------- the domain
class _Domain(_Reader):
    what = "domain"

    def __init__(self, text: str, source: str):
        super().__init__(source)
        root = _parse(text, self.source)
        self.name = ""
        self.types: dict[str, str] = {}
        self.constants: dict[str, str] = {}
        self.predicates: dict[str, tuple[str, ...]] = {}
        self.functions: dict[str, tuple[str, ...]] = {}
        self.actions: list[ActionSchema] = []
        self._actions_raw: list = []
        for part in root[1:]:
            self._part(part)
        self._check_types(root)
        self.actions = [self._action(a) for a in self._actions_raw]

    def _part(self, part) -> None:
        if not isinstance(part, list) or not part:
            raise self.error(part, f"unexpected {self.show(part)} in the domain")
        head = part[0]
        if head == "domain":
            self.name = canonical_name(part[1])
        elif head == ":requirements":
            return
        elif head == ":types":
            for t, parent in self.typed_list(part[1:], part):
                if parent.startswith("(either"):
                    raise self.error(part, f"type {t}: an (either ...) parent type is not supported")
                self.types[canonical_name(t)] = parent
        elif head == ":constants":
            self.constants.update((canonical_name(c), t) for c, t in self.typed_list(part[1:], part))
        elif head == ":predicates":
            for p in part[1:]:
                self.predicates[canonical_name(p[0])] = tuple(t for _, t in self.typed_list(p[1:], p))
        elif head == ":functions":
            self._functions(part)
        elif head == ":action":
            self._actions_raw.append(part)
        elif head == ":durative-action":
            raise unsupported(UNSUPPORTED["durative"])
        elif head in (":process", ":event"):
            raise unsupported(UNSUPPORTED["processes"])
        elif head == ":derived":
            raise unsupported(UNSUPPORTED["derived"])
        else:
            raise self.error(part, f"unknown domain section {head}")

    def _functions(self, part) -> None:
        items = part[1:]
        i = 0
        while i < len(items):
            f = items[i]
            if not isinstance(f, list) or not f:
                raise self.error(part, f"bad function declaration {self.show(f)}")
            i += 1
            if i < len(items) and items[i] == "-":
                i += 2  # the function's type: "- number"
            self.functions[canonical_name(f[0])] = tuple(t for _, t in self.typed_list(f[1:], f))

    def _check_types(self, root) -> None:
        for t, parent in list(self.types.items()):
            if parent != ROOT_TYPE and parent not in self.types:
                self.types[parent] = ROOT_TYPE  # a parent used but never declared itself
        for t in self.types:
            seen, cur = set(), t
            while cur in self.types and cur != ROOT_TYPE:
                if cur in seen:
                    raise self.error(root, f"the types {' -> '.join(sorted(seen))} form a cycle")
                seen.add(cur)
                cur = self.types[cur]
        self.types.pop(ROOT_TYPE, None)

    # ------------------------------------------------------------------ actions
    def _action(self, part) -> ActionSchema:
        name = canonical_name(part[1])
        fields = {part[i]: part[i + 1] for i in range(2, len(part) - 1, 2)}
        params = tuple(("?" + canonical_name(v.lstrip("?")), t)
                       for v, t in self.typed_list(fields.get(":parameters", []), part))
        where = f"action '{name}'"
        condition = self.condition(fields.get(":precondition", []), where, part)
        effects, cost = self.effects(fields.get(":effect", []), where, part)
        return ActionSchema.from_formulas(name, params, condition, effects, cost)

    def term(self, t, node) -> str:
        if isinstance(t, list):
            raise self.error(node, f"a function term {self.show(t)} where an object or variable belongs: "
                                   f"{UNSUPPORTED['numeric']}")
        return "?" + canonical_name(t[1:]) if t.startswith("?") else canonical_name(t)

    def atom(self, node, where: str) -> tuple:
        if not node:
            raise self.error(node, f"{where}: empty atom ()")
        head = node[0]
        if head == "=":
            if any(isinstance(x, list) for x in node[1:]):
                raise unsupported(UNSUPPORTED["numeric"])
            return (EQUALITY,) + tuple(self.term(t, node) for t in node[1:])
        if head in ("<", ">", "<=", ">="):
            raise unsupported(UNSUPPORTED["numeric"])
        if isinstance(head, list):
            raise self.error(node, f"{where}: {self.show(node)} is not an atom")
        pred = canonical_name(head)
        if pred not in self.predicates:
            raise self.error(node, f"{where}: unknown predicate {head}")
        if len(node) - 1 != len(self.predicates[pred]):
            raise self.error(node, f"{where}: {head} takes {len(self.predicates[pred])} argument(s), "
                                   f"got {len(node) - 1}")
        return (pred,) + tuple(self.term(t, node) for t in node[1:])

    def condition(self, node, where: str, parent) -> tuple | None:
        """A condition as a formula; None for the empty condition ``()``."""
        if isinstance(node, str):
            raise self.error(parent, f"{where}: a condition cannot be the word {node!r}")
        if not node:
            return None
        head = node[0]
        if head == "and":
            parts = [self.condition(c, where, node) for c in node[1:]]
            return ("and", *[p for p in parts if p is not None])
        if head == "or":
            return ("or", *[self.condition(c, where, node) for c in node[1:]])
        if head == "not":
            inner = self.condition(node[1], where, node)
            if inner[0] == "lit":
                return ("lit", Literal(not inner[1].positive, inner[1].fact))
            return ("not", inner)
        if head == "imply":
            return ("imply", self.condition(node[1], where, node), self.condition(node[2], where, node))
        if head in ("forall", "exists"):
            variables = tuple(("?" + canonical_name(v.lstrip("?")), t) for v, t in self.typed_list(node[1], node))
            return (head, variables, self.condition(node[2], where, node))
        return ("lit", Literal(True, self.atom(node, where)))

    def effects(self, node, where: str, parent) -> tuple[list[tuple], object]:
        """(effects, cost) of an action's effect."""
        out: list[tuple] = []
        cost = None
        if not node:
            return out, None
        items = node[1:] if node[0] == "and" else [node]
        for e in items:
            if not e:
                continue
            head = e[0]
            if head == "not":
                out.append(("del", self.atom(e[1], where)))
            elif head == "when":
                cond = self.condition(e[1], where, e)
                inner, c = self.effects(e[2], where, e)
                if c is not None:
                    raise unsupported("conditional action costs")
                out.append(("when", cond, tuple(inner)))
            elif head == "forall":
                variables = tuple(("?" + canonical_name(v.lstrip("?")), t) for v, t in self.typed_list(e[1], e))
                inner, c = self.effects(e[2], where, e)
                if c is not None:
                    raise unsupported("quantified action costs")
                out.append(("forall", variables, tuple(inner)))
            elif head == "increase":
                cost = self._cost(e, where, cost)
            elif head in ("decrease", "assign", "scale-up", "scale-down"):
                raise unsupported(UNSUPPORTED["numeric"])
            else:
                out.append(("add", self.atom(e, where)))
        return out, cost

    def _cost(self, e, where: str, previous):
        target, amount = e[1], e[2]
        if not (isinstance(target, list) and target == ["total-cost"]):
            raise unsupported(UNSUPPORTED["numeric"])
        if previous is not None:
            raise self.error(e, f"{where}: two action costs")
        if isinstance(amount, list):
            f = canonical_name(amount[0])
            if f not in self.functions:
                raise self.error(e, f"{where}: unknown function {amount[0]}")
            return (f,) + tuple(self.term(t, e) for t in amount[1:])
        try:
            return float(amount)
        except ValueError:
            raise self.error(e, f"{where}: the action cost {amount!r} is not a number") from None


# ----------------------------------------------------------------------------- the problem
class _Problem(_Reader):
    what = "problem"

    def __init__(self, text: str, source: str, domain: _Domain):
        super().__init__(source)
        root = _parse(text, self.source)
        self.name = "problem"
        self.objects: dict[str, str] = {}
        self.init: set[tuple] = set()
        self.numeric: dict[tuple, float] = {}
        self.goal = None
        self.metric = None
        self.domain = domain
        for part in root[1:]:
            self._part(part)

    def _part(self, part) -> None:
        head = part[0] if isinstance(part, list) and part else None
        if head == "problem":
            self.name = canonical_name(part[1])
        elif head == ":domain":
            if canonical_name(part[1]) != self.domain.name:
                raise self.error(part, f"the problem is for domain {part[1]}, the domain file is {self.domain.name}")
        elif head == ":requirements":
            return
        elif head == ":objects":
            self.objects.update((canonical_name(o), t) for o, t in self.typed_list(part[1:], part))
        elif head == ":init":
            for fact in part[1:]:
                self._init(fact)
        elif head == ":goal":
            self.goal = self.domain.condition(part[1], "goal", part)
        elif head == ":metric":
            if len(part) == 3 and part[1] == "minimize" and part[2] == ["total-cost"]:
                self.metric = "total-cost"
            else:
                raise unsupported(f"the metric {self.show(part[1:])}")
        else:
            raise self.error(part, f"unknown problem section {self.show(head) if head else self.show(part)}")

    def _init(self, fact) -> None:
        if fact and fact[0] == "=" and isinstance(fact[1], list):
            f = canonical_name(fact[1][0])
            if f == "total-cost":
                return
            if f not in self.domain.functions:
                raise self.error(fact, f"unknown function {fact[1][0]}")
            try:
                self.numeric[(f,) + tuple(canonical_name(a) for a in fact[1][1:])] = float(fact[2])
            except (ValueError, IndexError):
                raise self.error(fact, f"the value of {self.show(fact[1])} is not a number") from None
            return
        atom = self.domain.atom(fact, "init")
        if atom[0] == EQUALITY:
            raise self.error(fact, "equality facts in the initial state are not supported")
        self.init.add(atom)


# ----------------------------------------------------------------------------- tasks
def _read(path: str | Path, what: str) -> str:
    try:
        return Path(path).read_text()
    except OSError as exc:
        raise PDDLParseError(f"{path}: cannot read the {what}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise PDDLParseError(f"{path}: the {what} is not UTF-8 text (byte offset {exc.start})") from None


def _named(path, build):
    """``build()``, with an unsupported-feature error naming the file that uses the feature."""
    try:
        return build()
    except UnsupportedProblemError as exc:
        raise UnsupportedProblemError(f"{path}: {exc}") from None


def _domain(domain_file: str | Path) -> _Domain:
    return _named(domain_file, lambda: _Domain(_read(domain_file, "domain"), str(domain_file)))


def domain_declarations(domain_file: str | Path) -> tuple[str, dict[str, tuple[str, ...]], dict[str, str]]:
    """Name, predicate argument types, and each type's parent type, of a domain file (with the
    predicates that compile its ``either`` types away, as every task of the domain has them)."""
    task = domain_task(domain_file)
    return task.domain_name, dict(task.predicates), dict(task.types)


def domain_signature(domain_file: str | Path) -> tuple[str, dict[str, tuple[str, ...]]]:
    """The domain's name and its predicates' argument types (no problem file needed)."""
    name, preds, _ = domain_declarations(domain_file)
    return name, preds


def domain_arities(domain_file: str | Path) -> tuple[str, dict[str, int]]:
    """The domain's name and its predicates' arities."""
    name, sig = domain_signature(domain_file)
    return name, {p: len(types) for p, types in sig.items()}


def task_from_pddl(domain_file: str | Path, problem_file: str | Path) -> Task:
    """Parse ``domain_file`` and ``problem_file``; errors name the file and line."""
    d = _domain(domain_file)
    p = _named(problem_file, lambda: _Problem(_read(problem_file, "problem"), str(problem_file), d))
    return _task(d, p)


def domain_task(domain_file: str | Path) -> Task:
    """The domain alone as a :class:`Task`: its types, predicates, action schemas and constants,
    with no initial state and no goal (for analyses of the domain, e.g. rule synthesis)."""
    return _task(_domain(domain_file), None)


class _Eithers:
    """``(either a b)`` types compiled away, since Fast Downward's translator reads none: a parameter
    of that type gets the types' closest common ancestor and a precondition ``(either-a-b ?x)``, a
    static predicate true of every object of one of the types."""

    def __init__(self, d: _Domain):
        self.d = d
        self.found: dict[str, tuple[str, str]] = {}  # either type -> (predicate, common ancestor)

    def _ancestor(self, members) -> str:
        chains = [[m, *type_ancestors(self.d.types.get(m, ROOT_TYPE), self.d.types)] if m != ROOT_TYPE else []
                  for m in members]
        common = set(chains[0]).intersection(*map(set, chains[1:]))
        return next((t for t in chains[0] if t in common), ROOT_TYPE)

    def param(self, v: str, t: str) -> tuple[tuple[str, str], list[Literal]]:
        members = either_members(t)
        if members is None:
            return (v, t), []
        if t not in self.found:
            name = canonical_name("either-" + "-".join(members))
            self.found[t] = (name, self._ancestor(members))
        pred, parent = self.found[t]
        return (v, parent), [Literal(True, (pred, v))]

    def formula(self, f):
        if f is None or f[0] == "lit":
            return f
        if f[0] in ("forall", "exists"):
            variables, extra = self._vars(f[1])
            inner = self.formula(f[2])
            if extra:
                guard = ("and", *[("lit", lit) for lit in extra])
                inner = ("imply", guard, inner) if f[0] == "forall" else ("and", guard, inner)
            return (f[0], variables, inner)
        return (f[0], *[self.formula(g) for g in f[1:]])

    def effects(self, effects):
        if effects is None:
            return None
        out = []
        for e in effects:
            if e[0] == "when":
                out.append(("when", self.formula(e[1]), self.effects(e[2])))
            elif e[0] == "forall":
                variables, extra = self._vars(e[1])
                inner = self.effects(e[2])
                if extra:
                    inner = (("when", ("and", *[("lit", lit) for lit in extra]), tuple(inner)),)
                out.append(("forall", variables, tuple(inner)))
            else:
                out.append(e)
        return tuple(out)

    def _vars(self, variables):
        out, extra = [], []
        for v, t in variables:
            (v2, t2), lits = self.param(v, t)
            out.append((v2, t2))
            extra += lits
        return tuple(out), extra

    def action(self, a: ActionSchema) -> ActionSchema:
        params, extra = self._vars(a.parameters)
        condition = self.formula(a.condition)
        if extra and condition is not None:
            condition = conjoin([*[("lit", lit) for lit in extra], condition])
        effects = self.effects(a.effects)
        return replace(a, parameters=params, preconditions=tuple(extra) + a.preconditions, condition=condition,
                       effects=effects)


def _task(d: _Domain, p: _Problem | None) -> Task:
    eithers = _Eithers(d)
    actions = [eithers.action(a) for a in d.actions]
    objects = dict(d.constants)
    goal, goal_condition = (), None
    if p is not None:
        objects.update(p.objects)
        for o, t in objects.items():
            if t != ROOT_TYPE and t not in d.types:
                raise PDDLParseError(f"{p.path}: object {o} has the undeclared type {t}")
        goal = top_literals(p.goal)
        goal_condition = None if is_conjunction(p.goal) else p.goal
    uses_costs = any(a.cost is not None for a in d.actions)
    predicates = dict(d.predicates)
    init = set(p.init) if p else set()
    for t, (pred, parent) in eithers.found.items():
        predicates[pred] = (parent,)
        members = either_members(t)
        init |= {(pred, o) for o, ot in objects.items() if any(is_subtype(ot, m, d.types) for m in members)}
    return Task(
        domain_name=d.name, problem_name=p.name if p is not None else "domain-only",
        types=d.types, predicates=predicates, actions=tuple(actions), objects=objects,
        constants=frozenset(d.constants), init=frozenset(init), goal=goal,
        goal_condition=goal_condition, numeric=dict(p.numeric) if p else {},
        metric=(p.metric if p and p.metric else ("total-cost" if uses_costs else None)),
    )


__all__ = ["UNSUPPORTED", "domain_arities", "domain_declarations", "domain_signature", "domain_task",
           "task_from_pddl", "unsupported", "formula_literals"]

"""Rule synthesis from the domain's action schemas alone, with no model (``--backend analytic``).

The analysis works on the lifted schemas (:func:`up_llmflax.task.from_pddl.domain_task`):

1. **Static and fluent predicates.** A predicate no action adds or deletes is *static*: it is a
   fixed property (``isLight``, ``OBJ``) or fixed structure (grid adjacency, roads).

2. **Relaxation: what "removing an object" must restore.** An object is in the way when some
   action can *take it out of its place*: the action deletes a binary fluent ``B(?o, ?p)`` (the
   object at its place) and adds a unary fluent ``F(?p)`` (the place is free) — e.g. MazeNamo's
   pick-up deletes ``oAt(?o, ?p)`` and adds ``posEmpty(?p)``, DifficultLogistics' loading deletes
   ``at(?obj, ?loc)`` and adds ``ground-free(?loc)``.  Removing such an object from the task, and
   asserting ``F(p)`` for its place, gives a task the object could have been moved out of anyway —
   a relaxation, never a contradiction.  The rule keeps the *static* unary preconditions the action
   demands of the object (only objects with those properties can be taken away: light boxes),
   looks the place up with ``pre_compute {B: [0, 1]}``, retracts ``B`` and the object's unary
   facts, and asserts ``F``.  Actions that take the object away for good (``B`` deleted, no other
   ``B(?o, ?q)`` added: pick-up, load) give the first, least aggressive level; actions that move it
   elsewhere (``B(?o, ?q)`` added: push) give a second level with their own static preconditions
   (every moveable box) when those differ.
   A unary fluent some action requires *false* (``(not (locked ?l))``) is a blocker: a rule
   retracts it (the place is unlocked), in the first level (a level of its own would give a
   "relaxed" task as large as the real one).

   The rules of a level run one after another on one state, so no rule retracts a fact a later
   rule of its level selects on: the static properties that pick the objects (``OBJ``) stay in place
   (they go with the removed objects anyway, and goal objects keep them), so that every rule sees
   every object.  Otherwise the first removal of a package (``at``) would hide it from the second
   (``on``), and the package under it would never be made ``clear``.

3. **Relaxation: what a kept object needs once its support is removed.** Goal objects stay, and
   a fact tying one to a removed object, ``B(kept, removed)``, goes with the removed one; a kept
   object that stood on a removed one would then stand nowhere.  The schemas say what replaces
   it: an action ``a`` with a precondition ``B(?v, ?s)`` over a binary fluent has a *substitute*
   ``b`` when ``b`` contains all of ``a`` that does not mention ``?s`` (preconditions, adds and
   deletes, under a renaming of the parameters) and asks for exactly one precondition more, a
   unary fluent ``U(?v)`` that some action makes true.  Then ``b`` does to ``?v`` what ``a`` does,
   without ``?s``, given ``U(?v)``: LOAD-TRUCK-FROM-GROUND is LOAD-TRUCK-FROM-STACK without the
   package below, given ``on-ground(?obj)``; MazeNamo's pick-up from the ground is the pick-up
   from an obstacle, given ``onGround``.  Each level gets, first (before any rule retracts what it
   reads), a *support rule* per substitute and per object selection of its removal rules:
   ``precond {sel: [1], B: [0, 1]} -> assert U(x0)`` (a package on a removed package is on the
   ground).  Asserting ``U`` for an object that is removed too is harmless; for a kept one it is
   a fact some action makes true (the package could have been unloaded onto the ground), so the
   relaxed task stays a relaxation.  A substitute
   whose support is the very fact a removal rule already asserts (UNLOAD-ONTO's
   ``at(?below, ?loc)`` replaced by ``ground-free(?loc)``) adds nothing.

4. **Complementary rules: what must come along.** A binary *fluent* links two objects through the
   state (a box and its cell, a package and its truck, a stacked box and the one below): keeping
   one without the other would leave the kept one with no place, so both directions are added.
   Static binary predicates (adjacency, roads) are left out: following them pulls in the whole
   map, which is what pruning is there to avoid.  Objects carrying a blocker property are always
   kept (``{"locked": {"cond": [[0]], "cmpl": [[0]]}}``): leaving one out would open a path that
   does not exist.  So is what clearing a blocker takes: the static relation that ties another
   object to the blocked one in the clearing action (``switch-for(?panel, ?loc)``, both directions)
   and the static properties that action demands of the objects it uses (``key-package(?key)``,
   always kept).

:func:`critique` is the same analysis used as a critic of any rule set: it flags relaxation rules
that assert a fact no action makes true (a contradiction), remove objects no action can take
away, or do nothing, and complementary rules over static predicates or that are no-ops.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from up_llmflax.rules import ComplementaryRule, RelaxationRule, RuleSet, check_rules
from up_llmflax.rules.artifact import now_iso
from up_llmflax.task import ActionSchema, Literal, Task, predicates_fingerprint
from up_llmflax.task.from_pddl import domain_task

from .source import Generated


@dataclass(frozen=True)
class Removal:
    """An action that takes a parameter ``var`` out of its place."""

    action: str
    var: str
    at: str           # the binary fluent B(var, place)
    free: str         # the unary fluent F(place) it adds
    keeps_place: bool  # True when it puts the object at another place (a move, not a take)
    requires: tuple[str, ...]  # static unary preconditions on var


def static_predicates(task: Task) -> set[str]:
    changed = {f[0] for a in task.analysis_actions for f in a.add_effects + a.del_effects}
    return set(task.predicates) - changed


def _removals(task: Task, static: set[str]) -> list[Removal]:
    out = []
    for a in task.analysis_actions:
        adds = {f for f in a.add_effects}
        for d in a.del_effects:
            if len(d) != 3 or d[0] in static:
                continue
            pred, obj, place = d
            freed = [f[0] for f in adds if len(f) == 2 and f[1] == place and f[0] not in static]
            if not freed:
                continue
            # a move puts the object somewhere else (another B fact, or any binary fluent led by it:
            # a push adds oAt(o, q), a load adds in(obj, truck)); a take leaves it nowhere (pick-up
            # adds holding(r, o), with the robot first)
            moved = any(len(f) == 3 and f[1] == obj and f[0] not in static and f != d for f in adds)
            requires = tuple(sorted({lit.fact[0] for lit in a.preconditions
                                     if lit.positive and len(lit.fact) == 2 and lit.fact[1] == obj
                                     and lit.fact[0] in static}))
            for free in freed:
                out.append(Removal(a.name, obj, pred, free, moved, requires))
    return out


@dataclass(frozen=True)
class Substitute:
    """Action ``instead`` does what ``action`` does to an object ``v`` without the object ``s`` that
    ``action``'s precondition ``link`` ties it to (``link(v, s)`` when ``var_first``, else
    ``link(s, v)``), once ``support(v)`` holds: LOAD-FROM-GROUND is LOAD-FROM-STACK without the
    package below, given ``on-ground``."""

    action: str
    instead: str
    link: str
    var_first: bool
    support: str


def _embeddings(pre, add, dele, params: list[str], types: dict, b: ActionSchema):
    """Injective renamings of ``params`` into ``b``'s (same types) under which the given literals
    are all among ``b``'s: precondition to precondition, add to add, delete to delete."""
    b_types = dict(b.parameters)
    lists = [(lit.fact, [x.fact for x in b.preconditions if x.positive == lit.positive]) for lit in pre]
    lists += [(f, list(b.add_effects)) for f in add] + [(f, list(b.del_effects)) for f in dele]
    lists.sort(key=lambda item: len(item[1]))

    def extend(i: int, sigma: dict):
        if i == len(lists):
            yield dict(sigma)
            return
        src, candidates = lists[i]
        for dst in candidates:
            if src[0] != dst[0] or len(src) != len(dst):
                continue
            new, ok = dict(sigma), True
            for a, v in zip(src[1:], dst[1:]):
                if not a.startswith("?"):
                    ok = a == v
                elif a in new:
                    ok = new[a] == v
                elif v not in b_types or b_types[v] != types[a] or v in new.values():
                    ok = False
                else:
                    new[a] = v
                if not ok:
                    break
            if ok:
                yield from extend(i + 1, new)

    for sigma in extend(0, {}):
        if all(p in sigma for p in params):
            yield sigma


def _substitutes(task: Task, static: set[str]) -> list[Substitute]:
    """Pairs of actions where one is the other minus an object it stands on, plus a support fact.

    For an action ``a`` with a positive precondition ``B(?v, ?s)`` over a binary fluent, drop every
    literal of ``a`` that mentions ``?s``.  If another action ``b`` contains all that is left (its
    preconditions, adds and deletes, under a renaming of the parameters) and asks for exactly one
    precondition more, a unary fluent ``U`` of ``?v`` that some action makes true, then ``b`` is
    ``a`` without ``?s``: ``U(?v)`` is what lets ``?v`` do without ``?s``."""
    made_true = {f[0] for a in task.analysis_actions for f in a.add_effects}
    out: list[Substitute] = []
    for a in task.analysis_actions:
        types = dict(a.parameters)
        for lit in a.preconditions:
            f = lit.fact
            if not lit.positive or len(f) != 3 or f[0] in static or f[1] == f[2] or f[0] == "=":
                continue
            for var_first in (True, False):
                v, s = (f[1], f[2]) if var_first else (f[2], f[1])
                if not (v.startswith("?") and s.startswith("?")):
                    continue
                pre = [x for x in a.preconditions if s not in x.fact[1:]]
                add = [x for x in a.add_effects if s not in x[1:]]
                dele = [x for x in a.del_effects if s not in x[1:]]
                params = [p for p, _ in a.parameters if p != s]
                for b in task.analysis_actions:
                    if b is a:
                        continue
                    for sigma in _embeddings(pre, add, dele, params, types, b):
                        mapped = {Literal(x.positive, (x.fact[0],) + tuple(sigma.get(t, t) for t in x.fact[1:]))
                                  for x in pre}
                        extra = [x for x in b.preconditions if x not in mapped]
                        if (len(extra) == 1 and extra[0].positive and len(extra[0].fact) == 2
                                and extra[0].fact[1] == sigma[v] and extra[0].fact[0] not in static
                                and extra[0].fact[0] in made_true):
                            sub = Substitute(a.name, b.name, f[0], var_first, extra[0].fact[0])
                            if sub not in out:
                                out.append(sub)
    return out


def _unary_of(task: Task, a: ActionSchema, var: str) -> set[str]:
    return {lit.fact[0] for lit in a.preconditions if len(lit.fact) == 2 and lit.fact[1] == var}


def _blockers(task: Task, static: set[str]) -> list[str]:
    """Unary fluents some action requires false: a property that stands in the way."""
    return sorted({lit.fact[0] for a in task.analysis_actions for lit in a.preconditions
                   if not lit.positive and len(lit.fact) == 2 and lit.fact[0] not in static})


def _unlock_needs(task: Task, static: set[str], blocker: str) -> tuple[list[str], list[str]]:
    """What the actions that clear ``blocker`` need: static binary predicates tying another object
    to the blocked one (a switch for a lock), and static unary properties of other parameters
    that no other action asks for (a key; not a type-like ``OBJ``)."""
    binary, unary = set(), set()
    clearing = {a.name for a in task.analysis_actions if any(d[0] == blocker for d in a.del_effects)}
    # a property other actions use too is a type-like predicate (OBJ, TRUCK), not what clearing needs
    used_elsewhere = {lit.fact[0] for a in task.analysis_actions if a.name not in clearing for lit in a.preconditions}
    for a in task.analysis_actions:
        for d in a.del_effects:
            if d[0] != blocker:
                continue
            x = d[1]
            for lit in a.preconditions:
                f = lit.fact
                if lit.positive and f[0] in static and len(f) == 3 and x in f[1:]:
                    binary.add(f[0])
                elif lit.positive and f[0] in static and len(f) == 2 and f[1] != x and f[0] not in used_elsewhere:
                    unary.add(f[0])
    return sorted(binary), sorted(unary)


def _with_supports(level: list[RelaxationRule], subs: list[Substitute], why: list[str],
                   n: int) -> list[RelaxationRule]:
    """One level's rules with its support rules first, and no rule retracting what a later one
    selects on."""
    supports: dict[str, RelaxationRule] = {}
    removals = [r for r in level if r.delete_objects and r.pre_compute]
    for sub in subs:
        for r in removals:
            (at, _), = r.pre_compute
            if not sub.var_first and at == sub.link and r.add_effects == ((sub.support, (1,)),):
                break  # the removal rule itself frees the place: nothing to add
        else:
            for precond in dict.fromkeys(r.precond for r in removals):
                link = (sub.link, (0, 1) if sub.var_first else (1, 0))
                rule = RelaxationRule(name="", precond=tuple((p, (1,)) for p, _ in precond) + (link,),
                                      pre_compute=(), delete_objects=(), delete_effects=(),
                                      add_effects=((sub.support, (0,)),))
                if rule.content_key() not in supports:
                    supports[rule.content_key()] = rule
                    tied = f"{sub.link}(x0, x1)" if sub.var_first else f"{sub.link}(x1, x0)"
                    why.append(f"{sub.instead} is {sub.action} without the object x1 of {tied}, given "
                               f"{sub.support}(x0): a kept x0 tied to a removed {'/'.join(p for p, _ in precond)} "
                               f"x1 gets {sub.support}(x0) -> level {n} support rule")
    out = list(supports.values()) + level
    for i, r in enumerate(out):
        later = {p for r2 in out[i + 1:] for p, _ in r2.precond + r2.pre_compute}
        kept = tuple((p, idx) for p, idx in r.delete_effects if p not in later)
        if kept != r.delete_effects:
            left = ", ".join(sorted({p for p, _ in r.delete_effects} & later))
            via = "/".join(p for p, _ in r.pre_compute) or "/".join(p for p, _ in r.precond)
            why.append(f"level {n}: the {via} rule leaves {left} in place for the later rules that select on it")
            out[i] = RelaxationRule(r.name, r.precond, r.pre_compute, r.delete_objects, kept, r.add_effects)
    return out


def synthesize(domain_file: str | Path) -> tuple[RuleSet, list[str]]:
    """Rules for ``domain_file`` and, line by line, why each was made."""
    return synthesize_task(domain_task(domain_file), Path(domain_file).name)


def synthesize_task(task: Task, source: str) -> tuple[RuleSet, list[str]]:
    """Rules for the domain of ``task`` (its schemas; the state plays no part) and why each was made."""
    static = static_predicates(task)
    why: list[str] = [f"static predicates: {', '.join(sorted(static)) or 'none'}"]
    relaxation = _relaxation_levels(task, static, why)
    comp = _complementary(task, static, why)
    arity = {p: len(t) for p, t in task.predicates.items()}
    rules = RuleSet(relaxation=relaxation, complementary=tuple(comp), domain_name=task.domain_name,
                    fingerprint=predicates_fingerprint(arity.items()), predicates=arity,
                    provenance={"author": "rulegen.analytic", "method": "analytic", "created": now_iso(),
                                "source": source, "notes": " ".join(why)})
    errors = check_rules(rules, arity)
    if errors:  # the analysis only writes rules it can check; anything else is a bug here
        raise AssertionError("analytic rules fail validation: " + "; ".join(errors))
    return rules, why


def _relaxation_levels(task: Task, static: set[str], why: list[str]) -> tuple[tuple[RelaxationRule, ...], ...]:
    """Level 0: actions that take an object away (and the blockers); level 1: actions that move it."""
    by_action = {a.name: a for a in task.analysis_actions}
    levels: dict[int, dict[str, RelaxationRule]] = {0: {}, 1: {}}
    for r in _removals(task, static):
        if not r.requires:
            why.append(f"{r.action}: takes {r.var} out of {r.at} but demands no static property of it; no rule")
            continue
        unary = sorted(_unary_of(task, by_action[r.action], r.var) | set(r.requires))
        rule = RelaxationRule(
            name="", precond=tuple((p, (0,)) for p in r.requires), pre_compute=((r.at, (0, 1)),),
            delete_objects=(0,), delete_effects=tuple((p, (0,)) for p in unary) + ((r.at, (0, 1)),),
            add_effects=((r.free, (1,)),))
        level = 1 if r.keeps_place else 0
        key = rule.content_key()
        if key not in levels[0] and key not in levels[1]:
            levels[level][key] = rule
            why.append(f"{r.action}: {'moves' if r.keeps_place else 'takes'} a {'/'.join(r.requires)} "
                       f"{r.var} out of {r.at}(x0, x1) and makes {r.free}(x1) true -> level {level}")
    first = 0 if levels[0] or not levels[1] else 1  # blockers go with the first level there is
    for b in _blockers(task, static):
        rule = RelaxationRule(name="", precond=((b, (0,)),), pre_compute=(), delete_objects=(),
                              delete_effects=((b, (0,)),), add_effects=())
        levels[first][rule.content_key()] = rule
        why.append(f"{b}: some action requires it false (a blocker) -> the first level retracts it")
    subs = _substitutes(task, static)
    rel_levels = [_with_supports(list(levels[n].values()), subs, why, n) for n in (0, 1) if levels[n]]
    return tuple(tuple(RelaxationRule(f"rule{i}", r.precond, r.pre_compute, r.delete_objects, r.delete_effects,
                                      r.add_effects) for i, r in enumerate(lv)) for lv in rel_levels)


def _complementary(task: Task, static: set[str], why: list[str]) -> list[ComplementaryRule]:
    """Both directions of every binary fluent; blockers and what clearing them takes."""
    comp = []
    for p, types in sorted(task.predicates.items()):
        if len(types) == 2 and p not in static:
            comp.append(ComplementaryRule(p, (((0,), (1,)), ((1,), (0,)))))
            why.append(f"{p}: a binary fluent links its two objects -> both directions")
    have = {r.predicate for r in comp}
    for b in _blockers(task, static):
        comp.append(ComplementaryRule(b, (((0,), (0,)),)))
        have.add(b)
        why.append(f"{b}: a blocker property -> always keep its objects")
        binary, unary = _unlock_needs(task, static, b)
        for p in binary:
            if p not in have:
                comp.append(ComplementaryRule(p, (((0,), (1,)), ((1,), (0,)))))
                have.add(p)
                why.append(f"{p}: ties an object to a {b} one in the action that clears {b} -> both directions")
        for p in unary:
            if p not in have and task.predicates.get(p) is not None:
                comp.append(ComplementaryRule(p, (((0,), (0,)),)))
                have.add(p)
                why.append(f"{p}: a property the action that clears {b} demands -> always keep its objects")
    return comp


def critique(rules: RuleSet, domain_file: str | Path) -> list[str]:
    """What the analysis considers unsafe or pointless in ``rules``, one line per finding."""
    task = domain_task(domain_file)
    static = static_predicates(task)
    added = {f[0] for a in task.analysis_actions for f in a.add_effects}
    taken_via = {r.at for r in _removals(task, static)}
    out = []
    for li, level in enumerate(rules.relaxation):
        for r in level:
            where = f"relaxation[{li}].{r.name}"
            if not (r.delete_objects or r.delete_effects or r.add_effects):
                out.append(f"{where}: pointless: it changes nothing")
            for p, _ in r.add_effects:
                if p in static or p not in added:
                    out.append(f"{where}: unsafe: asserts {p}, which no action makes true, so the relaxed task "
                               "may contain states the real one can never reach")
            if r.delete_objects:
                lookups = {p for p, _ in r.pre_compute} | {p for p, idx in r.precond if len(idx) == 2}
                if not lookups & taken_via:
                    out.append(f"{where}: unsafe: removes objects without finding their place through a relation "
                               f"that some action frees ({', '.join(sorted(taken_via)) or 'none'}); their place "
                               "stays occupied or the task loses its meaning")
    justified = {p for b in _blockers(task, static) for p in _unlock_needs(task, static, b)[0]}
    for r in rules.complementary:
        where = f"complementary.{r.predicate}"
        if r.predicate in static and len(r.pairs) > 1 and r.predicate not in justified:
            out.append(f"{where}: costly: {r.predicate} is static structure (no action changes it); following it "
                       "pulls in whole regions of the map")
        if all(c == m for c, m in r.pairs) and len(r.pairs) > 1:
            out.append(f"{where}: pointless: every pair brings the objects it starts from")
    return out


def rule_source(domain_file: str | Path, progress=None) -> Generated:
    """The ``analytic`` entry of :data:`rulegen.RULE_SOURCES`: :func:`synthesize`, no model."""
    if progress is not None:
        progress("analysing the action schemas ...")
    rules, why = synthesize(domain_file)
    return Generated(rules, tuple(why))

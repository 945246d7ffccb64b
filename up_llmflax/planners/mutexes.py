"""Mutex groups of a grounded task, from Fast Downward's own invariant synthesis.

Fast Downward's search is much faster on multi-valued variables than on one binary variable per
fact: on generated SokomindPlus 15x15 tasks, the translator's binary encoding
(``--invariant-generation-max-candidates 0``) made ``lama-first``'s search 10× slower.  The
invariants cost little to find on the lifted task (a few hundredths of a second on MazeNamo);
what the translator spends its time on is grounding and translating, which :mod:`.sas` does
instead.  So this module runs FD's invariant finder (its ``invariant_finder`` module, the same
code the translator runs) on FD's parse of the task's PDDL, with the inequalities the grounding
shows (parameters never equal in any reachable action, as the translator passes them), and
instantiates the lifted groups over the facts that can change.

A group is a list of facts of which at most one holds in every reachable state.
"""

from __future__ import annotations

import contextlib
import heapq
import io
import os
import tempfile
from collections import defaultdict

from ..task.instantiate import Grounding
from ..task.model import Task
from ..task.to_pddl import domain_pddl, problem_pddl

#: the counted argument of a lifted group's atom (FD's convention)
COUNTED = "?X"


def lifted_groups(task: Task, grounding: Grounding, folder: str | None = None) -> list[list[tuple]]:
    """FD's invariant groups of ``task`` with their parameters instantiated, as facts; a fact may
    hold :data:`COUNTED` where the group ranges over every object.  FD's parser reads the task's
    PDDL from files written in ``folder`` (a call's own folder, so nothing is left behind should
    the process be killed; None: a temporary folder)."""
    from fast_downward.translate import invariant_finder, normalize
    from fast_downward.translate import options as fd_options
    from fast_downward.translate import pddl_parser

    with contextlib.ExitStack() as stack:
        tmp = folder if folder is not None else stack.enter_context(tempfile.TemporaryDirectory(prefix="llmflax-inv-"))
        d, p = os.path.join(tmp, "groups-domain.pddl"), os.path.join(tmp, "groups-problem.pddl")
        with open(d, "w") as f:
            f.write(domain_pddl(task))
        with open(p, "w") as f:
            f.write(problem_pddl(task))
        quiet = io.StringIO()
        with contextlib.redirect_stdout(quiet):
            if fd_options.options is None:
                fd_options.set_options([d, p])
            fd_task = pddl_parser.open(d, p)
            normalize.normalize(fd_task)
            params = defaultdict(list)
            for si, args in grounding.actions:
                params[task.actions[si].name].append(args)
            reachable = {a: params.get(a.name, []) for a in fd_task.actions}
            groups = invariant_finder.get_groups(fd_task, reachable)
    return [[(atom.predicate, *atom.args) for atom in group] for group in groups]


def ground_groups(lifted: list[list[tuple]], facts: set[tuple]) -> list[list[tuple]]:
    """The groups over ``facts`` only: counted arguments expanded to the facts that match, each
    group's facts sorted, empty groups dropped."""
    by_pattern: dict[tuple[str, int], dict[tuple, list[tuple]]] = {}

    def matching(pred: str, pos: int, rest: tuple) -> list[tuple]:
        key = (pred, pos)
        if key not in by_pattern:
            index: dict[tuple, list[tuple]] = defaultdict(list)
            for f in facts:
                if f[0] == pred and len(f) > pos:
                    index[f[1:pos] + f[pos + 1:]].append(f)
            by_pattern[key] = index
        return by_pattern[key].get(rest, [])

    out = []
    for group in lifted:
        members: set[tuple] = set()
        for atom in group:
            if COUNTED not in atom[1:]:
                if atom in facts:
                    members.add(atom)
                continue
            pos = atom.index(COUNTED)
            members.update(f for f in matching(atom[0], pos, atom[1:pos] + atom[pos + 1:]) if len(f) == len(atom))
        if members:
            out.append(sorted(members))
    return out


def choose_groups(groups: list[list[tuple]]) -> list[list[tuple]]:
    """A partial cover of the groups' facts, largest group first (as FD's translator chooses): a
    chosen group's facts leave every other group; groups of one fact are not chosen."""
    live = [set(g) for g in groups]
    by_fact: dict[tuple, list[int]] = defaultdict(list)
    for i, g in enumerate(live):
        for f in g:
            by_fact[f].append(i)
    heap = [(-len(g), i) for i, g in enumerate(live) if len(g) > 1]
    heapq.heapify(heap)
    chosen = []
    while heap:
        size, i = heapq.heappop(heap)
        g = live[i]
        if -size != len(g):  # shrank since it was pushed
            if len(g) > 1:
                heapq.heappush(heap, (-len(g), i))
            continue
        members = sorted(g)
        chosen.append(members)
        for f in members:
            for j in by_fact[f]:
                if j != i:
                    live[j].discard(f)
        g.clear()
    return chosen

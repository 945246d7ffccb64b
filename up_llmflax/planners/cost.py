"""What a sub-task planner call will cost, predicted before it is made, calibrated by this problem's calls.

On object-rich tasks Fast Downward's time is the translator's, and the translator's time grows
linearly with the ground operators it produces: measured on generated MazeNamo 15x15 sub-tasks of
12 to 300 objects, about 0.2 s of start-up plus 0.22 to 0.28 ms per operator, search a tenth of
that.  :func:`~up_llmflax.task.grounding.estimate_ground_actions` counts the operators of a set
cheaply but generously (fluent preconditions are ignored): exact on small sets, 2 to 6 times too
many on large ones, the factor stable within a problem.  So the model predicts

    seconds(S) = start-up + seconds_per_operator * estimate(S) / overcount(S)

with the priors above, and corrects them from every call the problem has made: FD reports the
operators it ground (the overcount of that set) and the translator's seconds (seconds per
operator); a call that timed out before the translator finished says the set costs more than
its limit.  The overcount grows with the set, so a prediction for a set larger than every
calibrated one uses the prior overcount, never a smaller one seen on a small set.

The priors are the translator's; a planner gives its own through
:meth:`~.base.SubtaskPlanner.cost_priors` (Fast Downward fed by our own grounding,
``fd_grounder="direct"``, grounds about four times faster: :data:`DIRECT_PRIORS`), and the
calibration is the same for both.

``predict`` is an estimate, not a promise: the loop uses it to skip calls that cannot finish in
the time they would get and to size its growth steps, with a safety factor.
"""

from __future__ import annotations

import statistics
from collections.abc import Iterable
from dataclasses import dataclass, field

from ..results import Status
from ..task.grounding import estimate_ground_actions
from ..task.model import Task
from .base import PlanOutcome

#: priors, measured on generated MazeNamo problems (see the module docstring)
START_UP = 0.2
SECONDS_PER_OPERATOR = 2.5e-4
OVERCOUNT = 4.0
SEARCH_SHARE = 0.15
#: with ``CostModel.strict``, a call teaches the seconds per operator only when its translator
#: took at least this many times the start-up
STRICT_START_UPS = 2.0
#: the priors when Fast Downward's search gets our own grounding (``fd_grounder="direct"``):
#: grounding, FD's invariant synthesis and writing took 0.34 s for 5 184 operators (SokomindPlus
#: 15x15) and 0.78 s for 11 782 (MazeNamo 10x10), about 7e-5 s an operator, against 2.1 s and
#: 5.1 s for the translator; the search binary then reads the larger input itself (0.1 to 0.3 s
#: of its time on those tasks before it searches), so the search share is higher.  Measured before
#: the grounding was made faster (docs/BENCHMARKS.md, "2026-12-23 (evening)"): it now takes about
#: 2e-5 s an operator on MazeNamo 12x12 and 15x15 tasks, and the search's share of a large call is
#: about 1; these priors are kept (pessimistic) until the loop is retuned with new ones
DIRECT_PRIORS = {"start_up": 0.15, "seconds_per_operator": 7e-5, "search_share": 0.4}


@dataclass
class CostModel:
    """Predicts planner seconds per object set of one task; see the module docstring."""

    task: Task
    start_up: float = START_UP
    seconds_per_operator: float = SECONDS_PER_OPERATOR
    overcount: float = OVERCOUNT
    search_share: float = SEARCH_SHARE
    #: learn the seconds per operator only from calls whose translator took at least
    #: STRICT_START_UPS times the start-up (below, the start-up is most of it and the quotient is
    #: noise: our grounding of a 1 000-operator MazeNamo set takes less than the start-up, which
    #: made the operators look free), and the search share only from calls that settled their task
    #: (a search cut off on a small unsolvable set says nothing about the full task's search).
    #: False (the behaviour before; the loop's default is true, ``Budget.cost_strict``): every call
    #: with 500 operators or more teaches both
    strict: bool = False
    #: predict the full task's search from the calls that found a plan only: a proof that a
    #: pruned set is unsolvable searches that set's whole state space (lama took 2.2 s to prove a
    #: 41-object MazeNamo 10x10 set unsolvable after a 0.1 s translation), which says nothing of
    #: the search of a task with a plan.  Pruned sets, mostly unsolvable ones, still learn from
    #: both.  False (the behaviour before): the full task learns from every settled call
    proofs_apart: bool = False
    _estimates: dict[frozenset[str], int] = field(default_factory=dict, repr=False)
    _ratios: list[tuple[int, float]] = field(default_factory=list, repr=False)   # (estimate, overcount)
    _speeds: list[float] = field(default_factory=list, repr=False)               # seconds per operator
    _shares: list[float] = field(default_factory=list, repr=False)               # search / translate
    _plan_shares: list[float] = field(default_factory=list, repr=False)          # the same, solved calls
    _cut_shares: list[float] = field(default_factory=list, repr=False)           # at least, calls cut in search
    _floors: dict[frozenset[str], float] = field(default_factory=dict, repr=False)  # timed out after

    def estimate(self, keep: Iterable[str]) -> int:
        """The (generous) operator count of the sub-task on ``keep`` (protected objects added)."""
        key = frozenset(keep) | self.task.protected_objects
        if key not in self._estimates:
            self._estimates[key] = estimate_ground_actions(self.task, key)
        return self._estimates[key]

    def operators(self, keep: Iterable[str]) -> float:
        """The operators FD will probably ground for ``keep``."""
        est = self.estimate(keep)
        return est / self._overcount_for(est)

    def _overcount_for(self, est: int) -> float:
        """The overcount for a set of estimate ``est``: from calls on sets of similar size when
        there are some; else it grows with the set, so larger sets get at least the prior."""
        similar = [r for e, r in self._ratios if 0.5 * est <= e <= 2 * est]
        if similar:
            return max(1.0, statistics.median(similar))
        smaller = [r for e, r in self._ratios if e < 0.5 * est]
        larger = [r for e, r in self._ratios if e > 2 * est]
        if larger:
            return max(1.0, min(larger))
        if est <= 2000:  # small sets are counted almost exactly
            return 1.0
        return max([self.overcount, *smaller])

    def speed(self) -> float:
        return statistics.median(self._speeds) if self._speeds else self.seconds_per_operator

    def predict(self, keep: Iterable[str], pessimistic: bool = False) -> float:
        """Seconds the call on ``keep`` will probably take (translator and search); ``pessimistic``
        takes the estimate at its word (no overcount), for decisions a wrong guess makes costly."""
        key = frozenset(keep) | self.task.protected_objects
        shares = self._plan_shares if self.proofs_apart and len(key) == len(self.task.objects) else self._shares
        ops = self.estimate(key) if pessimistic else self.operators(key)
        return max(self._seconds(ops, self._share(shares)), self._floors.get(key, 0.0))

    def _share(self, shares: list[float]) -> float:
        """The search share learned from ``shares``, the prior before there is one."""
        return statistics.median(shares) if shares else self.search_share

    def _seconds(self, ops: float, share: float) -> float:
        """A call's seconds: the start-up, then translation and a search ``share`` of it."""
        return self.start_up + self.speed() * ops * (1.0 + share)

    def cut_search_share(self) -> float | None:
        """The median search share (search seconds per translate second) that this problem's
        calls cut in their search showed at least (each was cut, so its share is a lower bound),
        or None before there is one.  Strict learning keeps these out of :meth:`predict`."""
        return statistics.median(self._cut_shares) if self._cut_shares else None

    def predict_searching(self, keep: Iterable[str]) -> float | None:
        """Seconds the call on ``keep`` would take if its search took, relative to its
        translation, at least what the cut calls' searches did (:meth:`cut_search_share`); None
        before a call was cut in its search."""
        cut = self.cut_search_share()
        if cut is None:
            return None
        key = frozenset(keep) | self.task.protected_objects
        return self._seconds(self.operators(key), max(cut, self._share(self._shares)))

    def observe(self, keep: Iterable[str], outcome: PlanOutcome, time_limit: float) -> None:
        """Learn from a call on ``keep`` that gave ``outcome`` within ``time_limit`` seconds."""
        key = frozenset(keep) | self.task.protected_objects
        est = self.estimate(key)
        ops = outcome.ground_operators
        translate = outcome.translate_seconds
        if ops and translate is not None:
            self._ratios.append((est, est / ops))
            # below 500 operators (or, strict, STRICT_START_UPS start-ups) the start-up dominates
            # and the per-operator time is noise
            if ops >= 500 and (not self.strict or translate >= STRICT_START_UPS * self.start_up):
                self._speeds.append(max(1e-6, (translate - self.start_up) / ops))
            settled = outcome.status == Status.SOLVED or outcome.status.unsolvable  # its search ran to its end
            if ops >= 500 and outcome.search_seconds is not None and (not self.strict or settled):
                # (not strict: a search cut off by the limit took at least that long, a lower bound)
                self._shares.append(outcome.search_seconds / max(0.05, translate))
                if outcome.status == Status.SOLVED:
                    self._plan_shares.append(self._shares[-1])
            if ops >= 500 and outcome.status == Status.TIMEOUT and outcome.search_seconds is not None:
                # the translator finished and the search was cut: its share is at least this
                self._cut_shares.append(outcome.search_seconds / max(0.05, translate))
        if outcome.status == Status.TIMEOUT:
            self._floors[key] = max(self._floors.get(key, 0.0), time_limit)
            if ops is None and est > 2000:  # the translator did not finish: its speed is lower than hoped
                predicted_ops = est / self._overcount_for(est)
                self._speeds.append(max(self.speed(), (time_limit - self.start_up) / predicted_ops))

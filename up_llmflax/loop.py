"""The Flax planning loop: one loop, pluggable steps, one result type.

A configuration is a list of steps run in order on a shared :class:`Context` until one of them
returns a plan that validates on the full task, or time runs out:

* :class:`ThresholdDecay` (Step 1): plan on ``goal objects ∪ {o | s(o) ≥ q}``, q from 0.81
  decayed by γ = 0.9 whenever the pruned task is unsolvable, within a sub-budget (T/6).
* :class:`Relaxation` (Step 2): relaxation rules on the full task give a rough plan (deadline
  T/2) whose objects are merged into the current set.
* :class:`Complementary` (Step 3): complementary rules expand the set; plan with the time left.
* :class:`Grow` (ours, after Step 3): grow the set until it is the full task, in steps sized to
  the time left, never returning early with time left.
* :class:`FullTask`: plain Fast Downward on the whole task (the ``pure`` configuration); in our
  loop also first, when the full task is predicted to be cheap.

``pure`` = [FullTask], ``ploi`` = [ThresholdDecay until the full task], ``paper`` = Steps 1–3 as
the LLM-Flax paper writes them, ``flax`` (ours, the default) = all of them with the deviations
below.

**Ours is cost-aware** (:class:`~up_llmflax.planners.cost.CostModel`): before every call the
planner's seconds on the set are predicted (a cheap count of its ground operators, calibrated by
this problem's earlier calls), and

* a call predicted not to finish in the time it would get is not made (the trace says so);
* a pruned set gets at most a few times its predicted cost, so an unsolvable set whose search
  stalls does not eat the budget (with ``Budget.cpu_caps``, counted in the CPU seconds of the
  call's own processes: :mod:`~up_llmflax.planners.cpu_cap`);
* Step 1 decays the threshold in steps that at least double the predicted cost (DifficultLogistics'
  many distinct scores no longer mean one call per object), and stops when the next set cannot
  finish in its sub-budget; when its first set is already every object (the scores leave nothing
  to prune) and the full task is predicted to fit, it plans the full task at once;
* a set whose goal is unreachable even in the delete relaxation is *diagnosed*: a relaxed plan of
  the full task that avoids excluded objects names the ones the goal needs, and they are added
  before any larger jump (:func:`~up_llmflax.task.relaxed.missing_objects`);
* with ``Budget.border_walk`` (off by default), the first set proven unsolvable although its
  relaxed goal is reachable starts a *border walk* (:meth:`Context.border_walk`): its reachable
  states are enumerated (:mod:`~up_llmflax.task.explore`), the excluded objects of the actions
  applicable at the border of what they reach are named, and the cheaper half of them is added,
  until a set has a plan (a MazeNamo robot boxed in by boxes gets the few cells and boxes it
  needs next, not a ring of every neighbour);
* after Step 3's first set fails, Step 3 plans on what the relaxation kept, alone
  (``Budget.room_walls``: in SokomindPlus every box but the goal boxes a wall); when those alone
  are proven unsolvable, it climbs a ladder that adds the relaxed-away objects of the rough plan's
  cells one at a time, in the order the rough plan reaches them (``Budget.room_ladder``); then it
  plans on the relaxation's room, all of them (``Budget.room_share``);
* after Step 3, :class:`Grow` takes the next set from the failure: the diagnosed objects, a ring of
  neighbours (room to move a box) or its best-scored part, Step 1's set, the next threshold — the
  smallest that at least doubles the predicted cost and fits half the time left;
* after a pruned set timed out in *search* (``Budget.search_bound_full``, ``search_bound_run``; the
  translator finished and search took most of the call: SokomindPlus), Grow plans the full task
  next with all the time left when it is predicted to fit, since a larger pruned set only makes
  the search harder; but it gets three quarters of the time left (``search_bound_share``), then
  Grow alternates pruned calls with turns of the full task in that proportion, a hedge for the
  tasks a mid-size set solves and the full search does not (``search_bound_room`` is another,
  off by default, see :class:`Budget`);
* with ``Budget.cut_retries`` (off by default), a pruned set cut in its search (its cap or its
  step's time ran out after the translator) gets another try with twice the time before Grow's
  next call, when that call is worth at least four times as much (a larger set's cap, the full
  task's predicted cost): a small set cut at the least cap may need only a little more search,
  and a try that proves it unsolvable ends the run of search time-outs above;
* the full task is one call, paused when its time is up (its processes stopped,
  :class:`~up_llmflax.planners.gate.PausableCall`) and resumed by every later full-task attempt
  (``Budget.full_task_resume``), so a short first try or a turn is never thrown away;
* the full task keeps the time it is predicted to need whenever that fits in the time left (a
  problem plain Fast Downward solves must not be lost to pruned attempts), goes first when it
  is predicted to be cheap (and, with ``Budget.full_instead_share``, off by default, replaces a
  pruned set predicted to cost nearly as much as it).

Other deviations from the paper, kept from earlier versions: Step 1 leaves the full task to the
end (a problem too big for plain FD does not burn T/6 on it); Steps 2–3 start from the largest set
Step 1 *finished*, not the one it timed out on; Step 3 tries ``Comp(goal ∪ rough)`` before
``Comp(O1 ∪ rough)``.  ``loop="paper"`` (``config="paper"``) runs the paper's Flax exactly, for
comparison.
"""

from __future__ import annotations

import dataclasses
import logging
import statistics
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field

from .errors import ConfigError, UnsupportedProblemError
from .planners import MIN_CALL_SECONDS, PlanOutcome, SubtaskPlanner, cpu_cap
from .planners.cost import CostModel
from .planners.fast_downward import COMPANION, MAIN, RACE, FastDownward
from .planners.gate import PausableCall
from .results import Attempt, PlanningResult, Status
from .rules import EMPTY_RULES, RuleSet
from .rules.apply import apply_relaxation, complementary_expand
from .task import Task
from .task.explore import border_objects, explore
from .task.instantiate import GroundingTimeout
from .task.relaxed import missing_objects
from .task.validate import check_plan

log = logging.getLogger(__name__)

#: a pruned call is not made when its predicted seconds exceed the time it would get this many times
SKIP_FACTOR = 1.5
#: a pruned call gets at most this many times its predicted seconds (and at least
#: ``Budget.cap_min`` seconds)
CAP_FACTOR = 3.0
#: with ``Budget.cpu_caps``, a pruned call whose cap is c CPU seconds may take at most this many
#: times c wall-clock seconds (plus CAP_WALL_SLACK): a call on a machine busy enough to give it
#: under half a core ends at that bound as before
CAP_WALL_FACTOR, CAP_WALL_SLACK = 2.0, 0.5
#: the full task is kept this many times its predicted seconds, and tried first when cheaper than
#: ``Budget.full_first_seconds`` and FIRST_SHARE of T
RESERVE_FACTOR = 1.25
FIRST_SHARE = 0.1
#: growth steps at least multiply the predicted cost by this
GROWTH = 2.0
#: Grow also proposes these shares of the ring (the neighbours of the last set), best-scored first
RING_PARTS = (("quarter ring", 0.25), ("half ring", 0.5))
#: a cut set's next try (``Budget.cut_retries``) gets this many times the time it had (at least
#: ``Budget.cap_min``)
RETRY_GROWTH = 2.0
#: ... and goes first when it costs at most this share of what Grow's next call is worth: on
#: generated MazeNamo 10x10 problems (our seeds) the small sets lama cannot settle were unsolvable
#: and the full task, predicted under 2 s, solved; at a share of 1 the tries only cost time there
RETRY_SHARE = 0.25
#: a border walk's exploration of a set takes at most this many seconds and states (and half the
#: time left to its step's end); a set it cannot enumerate in them ends the walk
WALK_SECONDS, WALK_STATES = 0.5, 20000
#: ``Budget.full_instead_share`` weighs sets only when the full task's predicted seconds past the
#: start-up are at least this many (below, every choice costs about the same)
FULL_INSTEAD_MIN_SECONDS = 0.5


@dataclass(frozen=True)
class Budget:
    """Budget fractions of the total timeout T and the threshold schedule (all parameters)."""

    step1_fraction: float = 1 / 6
    step2_deadline_fraction: float = 1 / 2
    initial_threshold: float = 0.81
    gamma: float = 0.9
    #: Flax lets Step 1's decay reach the full task; by default we leave the full task to the
    #: fallback, so a problem too big for plain FD does not burn T/6 on it before the rules run
    step1_full_task: bool = False
    #: ours: plain planning on the full task goes first when it is predicted to take under this
    #: many seconds (and a tenth of T); 0 turns it off
    full_first_seconds: float = 1.0
    #: ours: when no growth step fits, Grow gives the rest of the time to the full task only when
    #: it is predicted to need at most this many times that rest; past it (the full task is
    #: hopeless in the time left) the rest goes to the largest pruned proposal predicted to fit
    #: in it.  ``inf`` always gives it to the full task (the behaviour before this budget existed)
    full_task_factor: float = 2.0
    #: ours, off by default (``inf``): a pruned set predicted to cost at least this share of the
    #: full task is replaced by the full task when the full task has not had its chance and is
    #: predicted to fit in the time left.  At 0.75 it lost two MazeNamo 15x15 hard dev problems
    #: (6/10 against 8/10): the cost model under-predicts search-bound full tasks
    full_instead_share: float = float("inf")
    #: ours: Grow also proposes a quarter and a half of the ring around the last set (its
    #: best-scored neighbours), built on the diagnosed objects when there are some
    partial_rings: bool = True
    #: ours: after ``search_bound_run`` pruned sets in a row timed out in search (the translator
    #: finished and search took most of the call), Grow plans the full task next with the time
    #: left, when it is predicted to fit: a larger pruned set only makes the search harder
    search_bound_full: bool = True
    #: 1 rather than 2: on generated SokomindPlus 15x15 problems 5-8-0 (a timed-out pruned set
    #: there is nearly always unsolvable, with more states than a call can search), on MazeNamo
    #: train_10x10 2-27-1
    search_bound_run: int = 1
    #: ours: a pruned call's time-out counts towards ``search_bound_run`` only when its search had
    #: at least this many seconds (a set cut at a small cap, ``cap_min``, after half a second of
    #: search says less about larger sets).  0, every one counts: at 1, in one interleaved run on
    #: generated problems (our seeds; medians), MazeNamo 15x15 loop-hard 2.48 s against 2.49 s
    #: (one problem 3.1 s against 13.3 s) and 10x10/12x12 1.74 s against 1.95 s (2-3-2), but
    #: SokomindPlus 15x15 12.06 s against 7.46 s (1-3-8): there a small set's search time-out is
    #: the right sign that the full task's search is what solves
    search_bound_min: float = 0.0
    #: ours, off: a pruned set smaller than the last one that timed out in search and proven to
    #: have no plan does not end the run of search time-outs (it says nothing about the larger
    #: set's search), so Grow still turns to the full task after Step 3's small sets fail.  On
    #: generated problems our default does not solve in Step 1 (``gen-problems --loop-hard``) it
    #: won one MazeNamo 10x10 problem (2.3 s against 3.9 s, in three runs of three) and lost one
    #: 12x12 (14.4 s against 10.0 s); on SokomindPlus soko15h/soko18b it lost two by 8 and 29 s
    #: (the full task took the time a mid-size set needed) and won one by 2 s: 15x15 MazeNamo 0-8-0
    search_bound_carry: bool = False
    #: ours: ``search_bound_full`` plans the full task only when this many times the time kept for
    #: it (its predicted seconds with a margin) fits in the time left: above 1, the full task's
    #: translation must leave room for its search, else Grow goes on with pruned sets.  At 3 it
    #: changed nothing on generated problems plain FD does not finish (MazeNamo 15x15, SokomindPlus
    #: 18x18): there the full task's translation is cheap and its search is what fails
    search_bound_room: float = 1.0
    #: ours: the share of the time left that ``search_bound_full`` gives the full task; below 1,
    #: when the full task times out in it, Grow goes on with pruned sets in the rest (a hedge for
    #: tasks whose full search is hopeless but a mid-size set solves).  Without
    #: ``full_task_resume``, at 0.5 on 29 generated SokomindPlus 15x15/18x18 problems: 22 solved
    #: against 23 (6-20-3), since where the full task is what solves it needs most of the time and
    #: lost what it had done.  With it (the default), 0.75 kept every problem on 28 generated ones
    #: (22/28 both, 3-23-2 against the full task with all the time left) and on 42 MazeNamo ones
    search_bound_share: float = 0.75
    #: ours: the full task is planned by one call that is paused, not ended, when its time is up
    #: (its processes stopped, its progress kept: :class:`~.planners.gate.PausableCall`), and
    #: every later full-task attempt resumes it.  With ``search_bound_share`` below 1 the full
    #: task then keeps that share of the time after its first turn: every pruned call Grow makes
    #: is followed by a turn of the full task in that proportion.  Needs a planner whose calls can
    #: be stopped (Fast Downward); with another, or with ``parallel=2``, it has no effect
    full_task_resume: bool = True
    #: ours: a pruned call's cap is CAP_FACTOR times its predicted seconds, and at least this many
    #: seconds: the predictions are the translator's, so a small set whose search stalls (lama
    #: cannot prove a 500-operator MazeNamo set unsolvable in seconds) is cut here.  0.75 rather
    #: than 1.5, in one interleaved run on generated problems (our seeds; medians): MazeNamo 15x15
    #: loop-hard 2.87 s against 3.59 s (2 faster, 3 ties, 1 slower: 26.8 s against 7.3 s), 10x10 and
    #: 12x12 loop-hard 1.93 s against 3.02 s (7 of 7 faster), SokomindPlus 15x15 8.48 s against
    #: 10.18 s (8 faster, 4 ties), train_10x10 30/30 both (2 faster); 0.5 was about as good, with
    #: one SokomindPlus problem slower.  On the dev sets (not tuned on) it won more problems than it
    #: lost, but lost four by 5-30 s (a set that needs 0.75-1.5 s of search is cut): docs/BENCHMARKS.md
    cap_min: float = 0.75
    #: ours: a pruned call's cap (CAP_FACTOR times its predicted seconds, at least ``cap_min``)
    #: counts the CPU seconds of its own processes, not wall-clock seconds
    #: (:mod:`~.planners.cpu_cap`), and the cost model learns CPU seconds from such calls, so what
    #: a neighbour on the machine takes does not decide which sets "time out"; the call's
    #: wall-clock bound is then CAP_WALL_FACTOR times its cap.  On 20 generated SokomindPlus
    #: problems beside a CPU hog on each core, the loop made the decisions of the quiet run on
    #: 20 and 19 of them in two runs (wall-clock caps: 16 and 18); on the quiet machine the times
    #: tie (0-20-0)
    cpu_caps: bool = True
    #: ours: a pruned set whose call was cut in its search (the translator finished; the call's cap
    #: or its step's time ran out) gets up to this many more tries, each with RETRY_GROWTH times the
    #: time it had: Grow makes one before its next call when that call is worth at least four times
    #: as much (a larger set's cap, or the full task's predicted cost), the largest such set first.
    #: A set cut at a small cap (``cap_min``) may need only a little more search, and a next try
    #: that proves it unsolvable ends the run of search time-outs that would send the full task its
    #: share (``search_bound_full``).  0 (off), the behaviour before: in interleaved runs on
    #: generated problems (our seeds) one try changed nothing (MazeNamo 12x12 0-5-0, 15x15 0-4-0);
    #: made before every larger call it lost MazeNamo 10x10 problems (6.7 s against 3.6 s, 8.2 s
    #: against 3.0 s), where the sets lama cannot settle are unsolvable and the full task solves in
    #: a second
    cut_retries: int = 0
    #: ours: the cost model learns the seconds per operator only from calls whose translator took
    #: at least twice its start-up, and the search share only from calls that settled their task
    #: (:attr:`~.planners.cost.CostModel.strict`); false: from every call of 500 operators or more,
    #: the behaviour before, where our grounding of small sets (faster than the start-up) made
    #: operators look free: a 293 046-operator MazeNamo 15x15 full task predicted at 0.8 s (it took
    #: 22 s) and a 20 900-operator set at 0.2 s, cut in its translation at ``cap_min``.  Retuned on
    #: generated problems (our seeds; interleaved runs per set, with ``cap_min`` 1.5 and
    #: ``search_bound_share`` 0.5 beside it, and ``cap_min`` 0.5 in a second run): against false,
    #: MazeNamo 12x12/15x15 2-11-4 (sum 185 s against 193 s; its one large win 1.6 s against
    #: 17.5 s), 10x10 2-32-0, SokomindPlus 15x15 1-11-0; the other values of ``cap_min`` and
    #: ``search_bound_share`` did not do better beside it (docs/BENCHMARKS.md)
    cost_strict: bool = True
    #: ours, off by default: the first pruned set proven unsolvable although its relaxed goal is
    #: reachable (in Step 1, else in Step 3) starts a border walk (:meth:`Context.border_walk`): the
    #: set's states are enumerated, the excluded objects of the actions applicable at the border
    #: of what they reach are named, the cheaper half of them is added, and so on until a set has a
    #: plan, within half the time left to the step's end; it ends at a set too large to enumerate.
    #: In one interleaved run on generated problems (our seeds) it solved a MazeNamo 15x15 problem
    #: in 0.6 s against 19.3 s (a 63-object set whose robot had been boxed in), but cost 0.3-0.7 s
    #: on most others where it ends without a plan: MazeNamo 12x12/15x15 2-8-7 (sum 180 s against
    #: 196 s), 10x10 1-27-6, SokomindPlus 15x15 1-7-4 (sum 106 s against 96 s); docs/BENCHMARKS.md
    border_walk: bool = False
    #: ours, 0.25 (0: off): after Step 3's first set fails, Step 3 also plans on the relaxation's
    #: room: every object the relaxation rules did not remove, with the rough plan's objects and
    #: what the complementary rules bring with them (not with what they bring for the rest).  In
    #: SokomindPlus that is every cell with only the goal boxes and the boxes on the rough plan's
    #: cells movable: the others stay where they are, as walls.  Its call gets at least this share
    #: of the time left for pruned sets (its search, not its grounding, is what it costs).  On
    #: generated SokomindPlus 20x20 problems known to be solvable that plain FD does not finish in
    #: 40 s (our seeds): 8/16 against 4/16 (0.5: 10/16).  On generated problems plain FD solves it
    #: took 38.5 s of 40 on one and lost it in the next run, which ``room_walls`` solves in 2.9 s
    #: (0.5 came within 8 s of the time-out on others); docs/BENCHMARKS.md
    room_share: float = 0.25
    #: ours, on (with ``room_share`` above 0): before the room, plan on the relaxation's kept
    #: objects alone (every object it removed left as it is: in SokomindPlus every box but the goal
    #: boxes is a wall), with the cost model's cap for a pruned set.  Only the goal's objects move,
    #: so its search is small: on generated SokomindPlus 20x20 problems known to be solvable that
    #: plain FD does not finish (our seeds) 9/16 against 7/16 without it, on generated ones plain FD
    #: solves 36/44 against 35/44, MazeNamo 18/21 both; docs/BENCHMARKS.md
    room_walls: bool = True
    #: ours, 0 (off): with ``room_walls``, the call on the relaxation's kept objects alone gets at
    #: least this share of the time left for pruned sets, not only the cost model's cap for a
    #: pruned set (its grounding is cheap; its search is what it costs).  At 0.25, on generated
    #: SokomindPlus 20x20 problems known to be solvable that plain FD does not finish (our seeds)
    #: 10/16 both (1-10-5), on 44 generated 15x15/18x18 ones 36/44 both (5-35-4): the few such
    #: sets that are not settled at once are seldom the ones that solve; docs/BENCHMARKS.md
    walls_share: float = 0.0
    #: ours, 0.25 (0: off): with ``room_walls``, between the relaxation's kept objects alone and
    #: the room, Step 3 climbs a ladder: the relaxed-away objects the room brings back are added
    #: one at a time, in the order the rough plan first needs them (in SokomindPlus the boxes on
    #: its way, the first box in the way first), each rung capped at half of this share of the time
    #: left for pruned sets, the rungs together at the share; then the room as before.  Only when
    #: the kept objects alone were proven unsolvable: where their search was cut (MazeNamo, whose
    #: small sets lama seldom settles), more objects that move only make it harder.  A rung
    #: proven unsolvable costs a fraction of a second, and the first rung with a plan moves only
    #: the boxes that had to move.  On generated SokomindPlus 20x20 problems known to be solvable
    #: that plain FD does not finish (our seeds): 12/16 against 9/16 (5-6-5), and 13/16 against
    #: 11/16 (4-10-2) once it climbs only above proven-unsolvable kept objects; on 44 generated
    #: 15x15/18x18 ones (34 of which plain FD solves) 36/44 both (8-27-9; where the full task is
    #: what solves, it comes 5-8 s later); MazeNamo 18/21 both (1-19-1, then 0-20-1).  A second
    #: pass after the room, with the first at a pruned set's cap, also solved 12/16 but made the
    #: full task later still (1-16-10 on 27 problems plain FD solves); docs/BENCHMARKS.md
    room_ladder: float = 0.25
    #: ours, on: the ladder (``room_ladder``) ends when its first rung timed out in its search (not
    #: in its translation), and Step 3 goes on to the room: where one relaxed-away object more than
    #: kept objects proven unsolvable is already a search lama cannot finish, the next rungs are
    #: larger searches still (a cut rung further up does not end it: in SokomindPlus the rung after
    #: one is often the one that solves).  On generated problems (our seeds) it seldom acts
    #: (SokomindPlus 20x20 1-14-1, 15x15/18x18 4-38-2, MazeNamo 1-49-1); on generated MazeNamo 12x12
    #: problems that reach Step 3 5-10-1, and in a second run with two more such sets 6-12-3, where
    #: it won the two problems it acted on (14.8 s to 12.3 s, 21.9 s to 17.6 s); its three losses
    #: (0.2-0.7 s) made the same calls or differed before Step 3.  Off before 2026-12-24 (night);
    #: docs/BENCHMARKS.md
    ladder_first_cut: bool = True

    def __post_init__(self):
        if not 0 < self.step1_fraction <= 1:
            raise ConfigError(f"step1_fraction must be in (0, 1], got {self.step1_fraction}")
        if not 0 < self.step2_deadline_fraction <= 1:
            raise ConfigError(f"step2_deadline_fraction must be in (0, 1], got {self.step2_deadline_fraction}")
        if not 0 < self.gamma < 1:
            raise ConfigError(f"gamma must be in (0, 1), got {self.gamma}")
        if not 0 < self.initial_threshold <= 1:
            raise ConfigError(f"initial_threshold must be in (0, 1], got {self.initial_threshold}")
        if not self.full_first_seconds >= 0:
            raise ConfigError(f"full_first_seconds must be at least 0, got {self.full_first_seconds}")
        if not self.full_task_factor > 0:
            raise ConfigError(f"full_task_factor must be positive, got {self.full_task_factor}")
        if not self.full_instead_share > 0:
            raise ConfigError(f"full_instead_share must be positive, got {self.full_instead_share}")
        if not 0 < self.search_bound_share <= 1:
            raise ConfigError(f"search_bound_share must be in (0, 1], got {self.search_bound_share}")
        if not (_is_number(self.cap_min) and self.cap_min > 0):
            raise ConfigError(f"cap_min must be a positive number of seconds, got {self.cap_min!r}")
        if not (_is_number(self.search_bound_min) and self.search_bound_min >= 0):
            raise ConfigError(f"search_bound_min must be a number of seconds of at least 0, got {self.search_bound_min!r}")
        if not (_is_number(self.room_share) and 0 <= self.room_share < 1):
            raise ConfigError(f"room_share must be a share of the time in [0, 1), got {self.room_share!r}")
        if not (_is_number(self.room_ladder) and 0 <= self.room_ladder < 1):
            raise ConfigError(f"room_ladder must be a share of the time in [0, 1), got {self.room_ladder!r}")
        if not (_is_number(self.walls_share) and 0 <= self.walls_share < 1):
            raise ConfigError(f"walls_share must be a share of the time in [0, 1), got {self.walls_share!r}")
        if not self.search_bound_room >= 1:
            raise ConfigError(f"search_bound_room must be at least 1, got {self.search_bound_room}")
        for name in ("cpu_caps", "full_task_resume", "step1_full_task", "partial_rings", "search_bound_full",
                     "search_bound_carry", "cost_strict", "border_walk", "room_walls", "ladder_first_cut"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name}: must be true or false, got {getattr(self, name)!r}")
        if isinstance(self.search_bound_run, bool) or not isinstance(self.search_bound_run, int) \
                or self.search_bound_run < 1:
            raise ConfigError(f"search_bound_run must be a whole number of at least 1, got {self.search_bound_run!r}")
        if isinstance(self.cut_retries, bool) or not isinstance(self.cut_retries, int) or self.cut_retries < 0:
            raise ConfigError(f"cut_retries must be a whole number of at least 0, got {self.cut_retries!r}")


def _is_number(value) -> bool:
    """True for an int or a float (a bool is neither here)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


#: the outcome of a call that was not made because it was predicted not to finish
_SKIPPED = PlanOutcome(Status.SKIPPED, None, 0.0, None, "")


@dataclass
class Cut:
    """A pruned set whose call was cut in its search (``Budget.cut_retries``)."""

    #: the seconds its last call had (CPU seconds when it was CPU-capped)
    limit: float
    #: the further tries it has had
    retries: int = 0


@dataclass
class Context:
    """What the steps share during one ``solve``."""

    task: Task
    #: object scores, or a function that makes them (with the attempts to record for it): called
    #: on first use, so a task solved before any step needs scores never pays for scoring
    given_scores: Mapping[str, float] | Callable[[], tuple[Mapping[str, float], Sequence[Attempt]]]
    rules: RuleSet
    planner: SubtaskPlanner
    budget: Budget
    start: float
    timeout: float
    attempts: list[Attempt] = field(default_factory=list)
    objects: frozenset[str] = frozenset()
    threshold: float = 1.0
    #: object set -> time limit it had (inf when FD finished): a set that timed out is tried
    #: again only with more time than before
    tried: dict[frozenset[str], float] = field(default_factory=dict)
    proven_unsolvable: bool = False
    rough: frozenset[str] = frozenset()  # objects of Step 2's rough plan
    rough_order: tuple[str, ...] = ()  # the same, in the order the rough plan first uses them
    relaxed_away: frozenset[str] = frozenset()  # the objects the relaxation that gave it removed
    step1_timed_out: frozenset[str] = frozenset()  # the set Step 1 timed out on (what Stage 2 recovery reacts to)
    step2_min_seconds: float = 0.0        # Step 2 runs at least this long, past its deadline if need be
    errors: list[str] = field(default_factory=list)
    last_log: str = ""
    plan_cost: float | None = None  # the accepted plan's cost (tasks with action costs)
    clock: Callable[[], float] = time.monotonic
    #: our cost-aware loop (False: the paper's, which plans every set it meets with the time there is)
    aware: bool = True
    cost: CostModel | None = None
    #: the last pruned set tried, and how its attempt ended
    last: frozenset[str] = frozenset()
    last_outcome: PlanOutcome | None = None
    #: True while another process plans on the full task beside the loop (``parallel``): the loop
    #: then keeps no time for the full task and makes no full-task attempt of its own
    full_elsewhere: Callable[[], bool] | None = None
    #: True once the loop must end (the run beside it has answered): no time is left from then on
    stop: Callable[[], bool] | None = None
    #: pruned sets in a row whose call timed out in search (see ``Budget.search_bound_full``)
    search_timeouts: int = 0
    #: objects of the last pruned set that timed out in search (``Budget.search_bound_carry``)
    search_timeout_size: int = 0
    #: True once the full task had its share after search time-outs (``Budget.search_bound_share``)
    #: and timed out: no time is kept for it from then on
    full_share_spent: bool = False
    #: the full task's one call when it is resumed (``Budget.full_task_resume``), and what makes it
    full_run: PausableCall | None = None
    pausable: Callable[..., PausableCall] = PausableCall
    #: True when the last call ``plan_on`` made was a turn of the paused full task that ended paused
    paused: bool = False
    #: the attempt of the full task's last turn that ended paused (it gets the call's costs at the end)
    paused_turn: int | None = None
    #: pruned sets whose last call was cut in its search, and what it had (``Budget.cut_retries``)
    cut: dict[frozenset[str], Cut] = field(default_factory=dict)
    #: True once a border walk was made (``Budget.border_walk``: one per problem)
    walked: bool = False
    _missing: dict[frozenset[str], frozenset[str]] = field(default_factory=dict)

    def __post_init__(self):
        if self.cost is None:
            priors = getattr(self.planner, "cost_priors", None)  # a planner of a test may lack the hook
            self.cost = CostModel(self.task, **(priors(self.task) if priors else {}), strict=self.budget.cost_strict)

    @property
    def deadline(self) -> float:
        return self.start + self.timeout

    @property
    def everything(self) -> frozenset[str]:
        return frozenset(self.task.objects)

    def at_fraction(self, fraction: float) -> float:
        return min(self.deadline, self.start + fraction * self.timeout)

    def time_left(self, until: float | None = None) -> float:
        if self.stop is not None and self.stop():
            return 0.0
        return min(until or self.deadline, self.deadline) - self.clock()

    def full_is_elsewhere(self) -> bool:
        return self.full_elsewhere is not None and self.full_elsewhere()

    def resumes_full(self) -> bool:
        """True when full-task attempts resume one paused call (``Budget.full_task_resume``)."""
        return self.aware and self.budget.full_task_resume and getattr(self.planner, "stoppable", False) \
            and not self.full_is_elsewhere() and not (self.full_run is not None and self.full_run.done)

    def finish(self) -> None:
        """End what the loop left running (the paused full task); its processes are gone after.
        A paused call's costs are known only at its end: its last turn's attempt gets them."""
        run = self.full_run
        if run is None:
            return
        ended_here = not run.done  # else the turn it ended in has its costs already
        run.finish()
        out, i = run.outcome, self.paused_turn
        if ended_here and out is not None and i is not None:
            self.attempts[i] = dataclasses.replace(
                self.attempts[i], detail=self.attempts[i].detail + "; ended unfinished when the loop ended",
                ground_operators=out.ground_operators, translate_seconds=out.translate_seconds,
                search_seconds=out.search_seconds)

    # ------------------------------------------------------------------ the cost model's advice
    def full_reserve(self) -> float:
        """Seconds kept for the full task: its predicted cost (with a margin) when that fits in the
        time left, else nothing (then it only gets what is left at the end)."""
        if not self.aware or self.tried.get(self.everything) == float("inf") or self.full_is_elsewhere() \
                or self.full_share_spent:
            return 0.0
        need = RESERVE_FACTOR * self.cost.predict(self.everything)
        return need if need <= self.time_left() else 0.0

    def _dominated(self, kept: frozenset[str]) -> bool:
        """True when planning on ``kept`` would cost nearly what the full task costs
        (``Budget.full_instead_share``), the full task has not had its chance, it fits in the time
        left and no other process plans it: then the full task is the better call."""
        if not self.aware or self.full_is_elsewhere() or self.everything in self.tried:
            return False
        full = self.cost.predict(self.everything)
        base = self.cost.start_up  # paid by every call: small sets are not "nearly the full task" by it
        return (RESERVE_FACTOR * full <= self.time_left() and full - base >= FULL_INSTEAD_MIN_SECONDS
                and self.cost.predict(kept) - base >= self.budget.full_instead_share * (full - base))

    def search_bound(self) -> bool:
        """True when the last pruned sets timed out in search (``Budget.search_bound_full``) and
        the full task, not planned elsewhere and not yet tried with the time left now (a first
        short try of a task predicted cheap does not count), is predicted to fit in that time."""
        if not (self.aware and self.budget.search_bound_full and self.search_timeouts >= self.budget.search_bound_run):
            return False
        if self.tried.get(self.everything, -1.0) >= self.time_left() - 0.5:
            return False
        need = self.full_reserve()  # > 0: predicted to fit, and not planned elsewhere
        return need > 0 and self.budget.search_bound_room * need <= self.time_left()

    def pruned_cap(self, keep: frozenset[str]) -> float:
        """The cap of a pruned call on ``keep``: CAP_FACTOR times its predicted seconds, at least
        ``Budget.cap_min``."""
        return max(self.budget.cap_min, CAP_FACTOR * self.cost.predict(keep))

    def pruned_until(self, until: float) -> float:
        """``until`` for a pruned call: not into the time kept for the full task."""
        return min(until, self.deadline - self.full_reserve()) if self.aware else until

    def pruned_left(self) -> float:
        """The seconds left for pruned sets: up to the time kept for the full task."""
        return self.time_left(self.pruned_until(self.deadline))

    def share_cap(self, keep: frozenset[str], share: float) -> float:
        """The cap of a pruned call on ``keep`` that gets at least ``share`` of :meth:`pruned_left`."""
        return max(self.pruned_cap(keep), share * self.pruned_left())

    def missing(self, keep: frozenset[str]) -> frozenset[str]:
        """The excluded objects a relaxed plan of the full task needs (cached per set)."""
        if keep not in self._missing:
            limit = max(0.1, min(2.0, self.time_left() / 10))
            self._missing[keep] = missing_objects(self.task, keep, limit)[0]
        return self._missing[keep]

    # ------------------------------------------------------------------ attempts
    def record(self, stage: str, objects: int, status: Status, seconds: float, detail: str = "",
               llm_seconds: float = 0.0, kept: frozenset[str] | None = None,
               outcome: PlanOutcome | None = None) -> None:
        costs = {} if outcome is None else {"ground_operators": outcome.ground_operators,
                                            "translate_seconds": outcome.translate_seconds,
                                            "search_seconds": outcome.search_seconds}
        a = Attempt(stage, objects, status, seconds, detail, llm_seconds, **costs, kept=kept)
        self.attempts.append(a)
        log.info("%s: %d/%d objects -> %s in %.2fs%s%s", stage, objects, len(self.task.objects), status,
                 seconds, f" ({detail})" if detail else "", a.cost_text())

    def searches(self, full: bool) -> str | None:
        """Which searches a call of a planner with a companion search runs (None: the planner has
        none): on a pruned set both, raced (a small set the main search cannot settle in its cap
        is often one whose state space the companion exhausts at once); on the full task the main
        search alone (where the companion would slow the search that has to solve the problem)."""
        if not getattr(self.planner, "races", False):
            return None
        return MAIN if full else RACE

    def plan_on(self, stage: str, task: Task, until: float, detail: str = "",
                cpu: float | None = None) -> PlanOutcome:
        """Run the sub-task planner on ``task`` until the absolute time ``until``, and until its
        processes have used ``cpu`` CPU seconds when that is given (:mod:`~.planners.cpu_cap`)."""
        t0 = self.clock()
        limit = self.time_left(until)
        self.paused = False
        full = len(task.objects) == len(self.task.objects)
        searches = self.searches(full)
        options = {} if searches is None else {"searches": searches}
        if limit < MIN_CALL_SECONDS:  # a planner is never handed a limit it cannot start with
            out = PlanOutcome(Status.TIMEOUT, None, 0.0, None, "not started: no time left")
        elif full and self.resumes_full():
            if self.full_run is None:  # its hard limit is the deadline: it only runs in its turns
                self.full_run = self.pausable(self.planner, task, self.time_left(), clock=self.clock,
                                              **({"options": options} if options else {}))
            run = self.full_run
            out = run.run_for(limit)
            self.paused = not run.done
            if self.paused:
                detail = (f"{detail}; " if detail else "") + out.log
            elif run.slices > 1:
                detail = (f"{detail}; " if detail else "") + (
                    f"ended in its turn {run.slices}, {run.given:.1f}s given in all")
        else:
            with cpu_cap.capped(cpu) as cap:
                out = self.planner.solve(task, limit, **options)
            if cap is not None and cap.reached and out.status == Status.TIMEOUT:
                detail = (f"{detail}; " if detail else "") + f"its CPU cap of {cpu:.1f}s reached"
        if searches == RACE and out.settled_by == COMPANION and out.status in (Status.SOLVED, Status.UNSOLVABLE_PROVEN):
            detail = (f"{detail}; " if detail else "") + "settled by the companion search"
        self.record(stage, len(task.objects), out.status, self.clock() - t0, detail, kept=frozenset(task.objects),
                    outcome=out)
        if self.paused:
            self.paused_turn = len(self.attempts) - 1
        if out.status in (Status.ERROR, Status.MEMOUT):
            tail = out.log_tail(15)
            name = self.planner.name
            self.errors.append(f"{stage}: {name} {out.status} (exit code {out.exit_code}):\n{tail}")
            self.last_log = tail
            log.warning("%s: %s %s (exit code %s); last lines of its log:\n%s",
                        stage, name, out.status, out.exit_code, tail)
        return out

    @property
    def scores(self) -> Mapping[str, float]:
        if callable(self.given_scores):
            values, attempts = self.given_scores()
            self.attempts.extend(attempts)
            self.given_scores = values or dict.fromkeys(self.task.objects, 0.5)
        return self.given_scores

    @property
    def scored(self) -> bool:
        """True once the scores exist (a lazy scorer has run)."""
        return not callable(self.given_scores)

    def accept(self, stage: str, steps) -> bool:
        """True if ``steps`` solves the full task; otherwise log and record why not."""
        check = check_plan(self.task, steps)
        self.plan_cost = check.cost
        if not check:
            self.record(stage, len(self.task.objects), Status.INVALID_PLAN, 0.0, check.message)
            log.error("%s: plan rejected on the full task: %s", stage, check.message)
        return check.valid

    def subtask_attempt(self, stage: str, keep: frozenset[str], until: float, detail: str = "",
                        cap_seconds: float | None = None, aside: bool = False):
        """Plan on the sub-task over ``keep``; returns (outcome, plan): the outcome is None when the
        set was already tried with as much time, ``SKIPPED`` when it is predicted not to finish.
        ``cap_seconds`` replaces a pruned call's cap; a set tried ``aside`` (a cut set's next try,
        :meth:`retry_cut`, or Step 3's room) is not the loop's last set (Grow grows from the set
        before it)."""
        sub = self.task.restrict(keep, name_suffix="_pruned")
        kept = frozenset(sub.objects)
        full = len(kept) == len(self.task.objects)
        if not full and self._dominated(kept):
            predicted = self.cost.predict(kept)
            detail = (f"{detail}, " if detail else "") + (
                f"the full task instead of {len(kept)} objects predicted {predicted:.1f}s of its "
                f"{self.cost.predict(self.everything):.1f}s")
            sub, kept, full, until = self.task, self.everything, True, self.deadline
        if full and self.full_is_elsewhere():
            self.record(stage, len(kept), Status.SKIPPED, 0.0, "the full task runs beside the loop")
            return _SKIPPED, None
        cpu = None
        if not full:
            until = self.pruned_until(until)
        resumed = full and self.full_run is not None and self.resumes_full()
        if self.tried.get(kept, -1.0) >= self.time_left(until) - 0.5 and not resumed:
            return None, None  # (a paused full task goes on from where it was: never the same call again)
        if self.aware:
            predicted = self.cost.predict(kept)
            available = self.time_left(until)
            if not full and predicted > SKIP_FACTOR * available:
                self.record(stage, len(kept), Status.SKIPPED, 0.0,
                            f"predicted {predicted:.1f}s > {available:.1f}s it would get")
                self.tried[kept] = available
                return _SKIPPED, None
            if not full:
                cap = self.pruned_cap(kept) if cap_seconds is None else cap_seconds
                if self.budget.cpu_caps and cpu_cap.available():
                    cpu = cap
                    until = min(until, self.clock() + CAP_WALL_FACTOR * cap + CAP_WALL_SLACK)
                else:
                    until = min(until, self.clock() + cap)
            detail = f"{detail}, " if detail else ""
            detail += f"predicted {predicted:.1f}s"
        limit = self.time_left(until)
        if cpu is not None:
            limit = min(limit, cpu)  # what the call had: a set is tried again only with more
        self.tried[kept] = limit
        out = self.plan_on(stage, sub, until, detail, cpu=cpu)
        if self.aware and self.clock() < self.deadline and not self.paused:
            # only a loop that predicts learns, and only while it can still use what it learns:
            # the estimate of a set never predicted (the full task in `pure`) costs seconds
            self.cost.observe(kept, out, limit)
        if out.status != Status.TIMEOUT:
            self.tried[kept] = float("inf")
        if not full:
            if not aside:
                self.last, self.last_outcome = kept, out
            if self.aware and timed_out_in_search(out):
                self.cut[kept] = Cut(limit, self.cut[kept].retries if kept in self.cut else 0)
            else:
                self.cut.pop(kept, None)
            if timed_out_in_search(out):
                if (out.search_seconds or 0.0) >= self.budget.search_bound_min:
                    self.search_timeouts, self.search_timeout_size = self.search_timeouts + 1, len(kept)
            elif not (self.budget.search_bound_carry and out.proven and len(kept) < self.search_timeout_size):
                self.search_timeouts = 0
        if out.status == Status.SOLVED and self.accept(stage, out.plan):
            return out, out.plan
        if out.proven and full:
            self.proven_unsolvable = True
        return out, None


    # ------------------------------------------------------------------ border walk
    def border_walk(self, stage: str, keep: frozenset[str], until: float):
        """From the pruned set ``keep`` (proven unsolvable), grow the set by what its own states
        say it lacks (``Budget.border_walk``), until a set has a plan or ``until``; returns the plan
        or None.  Each set's reachable states are enumerated (:func:`~.task.explore.explore`): a
        plan found there is checked on the full task and returned; an exhausted search proves the
        set unsolvable, and the cheaper half of its border objects
        (:func:`~.task.explore.border_objects`) is added.  The walk ends at a set with more states
        than the exploration's bound: the planner could settle it only at a cost (lama cannot
        prove a MazeNamo set with a few movable boxes unsolvable in seconds), and the loop's own
        sets go on from there.  One walk per problem, in half the time left until ``until``."""
        if not (self.aware and self.budget.border_walk and self.task.strips) or self.walked:
            return None
        self.walked = True
        until = self.pruned_until(until)
        until = self.clock() + self.time_left(until) / 2
        current = frozenset(self.task.restrict(keep).objects)
        while self.time_left(until) >= MIN_CALL_SECONDS:
            sub = self.task.restrict(current, name_suffix="_pruned")
            seconds = min(WALK_SECONDS, self.time_left(until) / 2)
            try:
                e = explore(sub, WALK_STATES, seconds)
            except (UnsupportedProblemError, GroundingTimeout):
                return None
            how = f"border walk: {e.states} states explored" + ("" if e.exhausted or e.plan else ", not all")
            if e.plan is not None:
                self.record(stage, len(current), Status.SOLVED, e.seconds, how, kept=current)
                self.tried[current] = float("inf")
                return e.plan if self.accept(stage, e.plan) else None
            if e.exhausted:
                self.record(stage, len(current), Status.UNSOLVABLE_PROVEN, e.seconds, how, kept=current)
                self.tried[current] = float("inf")
            else:  # past what the walk settles cheaply: the loop's own sets take over
                self.record(stage, len(current), Status.TIMEOUT, e.seconds, how, kept=current)
                return None
            try:
                border = border_objects(self.task, current, e.reached, deadline=time.monotonic() + self.time_left(until))
            except GroundingTimeout:
                return None
            if not border:
                return None
            median = statistics.median(border.values())
            current = current | {o for o, added in border.items() if added <= median}
        return None

    # ------------------------------------------------------------------ cut sets
    def retry_seconds(self, keep: frozenset[str]) -> float:
        """What the next try of the cut set ``keep`` gets (``Budget.cut_retries``)."""
        return RETRY_GROWTH * max(self.cut[keep].limit, self.budget.cap_min)

    def retry_due(self, move: float, exclude: frozenset[str] = frozenset()) -> frozenset[str] | None:
        """The cut set to try again before a call worth ``move`` seconds: the largest one with
        tries left whose next try gets no more than RETRY_SHARE of that and half the time left for
        pruned sets; None when there is none (``Budget.cut_retries``)."""
        if not self.aware or self.budget.cut_retries <= 0 or not self.cut:
            return None
        room = self.pruned_left() / 2
        due = [s for s, c in self.cut.items()
               if s != exclude and c.retries < self.budget.cut_retries
               and self.retry_seconds(s) <= min(RETRY_SHARE * move, room)]
        return max(due, key=len) if due else None

    def retry_cut(self, stage: str, keep: frozenset[str]):
        """The next try of the cut set ``keep``, with RETRY_GROWTH times the time its last call had."""
        cut = self.cut[keep]
        seconds = self.retry_seconds(keep)
        cut.retries += 1
        return self.subtask_attempt(stage, keep, self.deadline,
                                    f"try {cut.retries + 1} of a set cut after {cut.limit:.1f}s, {seconds:.1f}s now",
                                    cap_seconds=seconds, aside=True)


class Step:
    """A step of the loop: returns a validated plan, or None to hand over to the next step."""

    name = "step"

    def run(self, ctx: Context):  # pragma: no cover - interface
        raise NotImplementedError


def timed_out_in_search(out: PlanOutcome) -> bool:
    """True when a call timed out after its translation, in a search that took most of the call."""
    return (out.status == Status.TIMEOUT and out.ground_operators is not None and out.search_seconds is not None
            and out.search_seconds >= (out.translate_seconds or 0.0))


def decay_sets(task: Task, scores: Mapping[str, float], base: frozenset[str], q: float,
               gamma: float) -> Iterator[tuple[float, frozenset[str]]]:
    """Distinct object sets ``base ∪ {o | s(o) ≥ q}`` for q, qγ, qγ², …, ending with all objects."""
    everything = frozenset(task.objects)
    previous = None
    while True:
        chosen = base | {o for o, s in scores.items() if s >= q and o in task.objects}
        if q < 1e-6:
            chosen = everything
        if chosen != previous:
            yield q, chosen
            previous = chosen
        if chosen == everything:
            return
        q *= gamma


def _worth(ctx: Context, bigger: frozenset[str], last: frozenset[str]) -> bool:
    """A larger set is worth a call after ``last`` when it at least doubles the predicted cost, or
    adds a tenth more objects (small sets cost the planner's start-up whatever their size)."""
    if not last:
        return True
    return len(bigger) >= 1.1 * len(last) + 1 or ctx.cost.predict(bigger) >= GROWTH * ctx.cost.predict(last)


class FullTask(Step):
    """Plain planning on the whole task; with ``only_if_cheap`` (ours, first) only when it is
    predicted to take under a second and a tenth of T."""

    name = "pure"

    def __init__(self, only_if_cheap: bool = False, name: str = "pure"):
        self.only_if_cheap = only_if_cheap
        self.name = name

    def run(self, ctx: Context):
        until = ctx.deadline
        if self.only_if_cheap:
            if not ctx.aware:
                return None
            predicted = ctx.cost.predict(ctx.everything, pessimistic=True)
            if predicted > min(ctx.budget.full_first_seconds, FIRST_SHARE * ctx.timeout):
                return None
            until = min(until, ctx.clock() + max(ctx.budget.cap_min, CAP_FACTOR * predicted))  # a first try, not the last
        out, plan = ctx.subtask_attempt(self.name, ctx.everything, until)
        return plan


class ThresholdDecay(Step):
    """Step 1; with ``fraction=None`` it runs to the deadline and ends on the full task (PLOI)."""

    def __init__(self, fraction: float | None = None, name: str = "step1", full_task: bool = True):
        self.fraction = fraction
        self.name = name
        self.full_task = full_task

    def run(self, ctx: Context):
        until = ctx.deadline if self.fraction is None else ctx.at_fraction(self.fraction)
        base = ctx.task.protected_objects
        ctx.objects = frozenset(base)
        ctx.threshold = ctx.budget.initial_threshold
        for n, (q, chosen) in enumerate(decay_sets(ctx.task, ctx.scores, base, ctx.budget.initial_threshold,
                                                    ctx.budget.gamma)):
            if ctx.time_left(until) < MIN_CALL_SECONDS:
                break
            if not self.full_task and len(chosen) == len(ctx.task.objects):
                if n == 0 and ctx.full_reserve() > 0:
                    # every object scores above the first threshold: the scores leave nothing to
                    # prune, and the full task is predicted to fit, so it is planned now (FreeCell:
                    # every card goes home) rather than after smaller sets the scores advise against
                    out, plan = ctx.subtask_attempt(self.name, chosen, ctx.deadline,
                                                    f"q={q:.3f}: every object scores above it")
                    return plan
                break  # leave the full task to the fallback, after the rules had their turn
            if ctx.aware and len(chosen) < len(ctx.task.objects) and not _worth(ctx, chosen, ctx.last):
                continue  # a coarser step: this set would cost hardly more than the last one
            out, plan = ctx.subtask_attempt(self.name, chosen, until, f"q={q:.3f}")
            if plan is not None:
                return plan
            if out is not None and out.status in (Status.TIMEOUT, Status.SKIPPED):
                ctx.step1_timed_out = frozenset(chosen)  # too big to finish in Step 1 (what recovery reacts to)
                break
            ctx.objects, ctx.threshold = chosen, q * ctx.budget.gamma
            if ctx.proven_unsolvable:
                break
            if ctx.aware and out is not None and out.relaxed_unsolvable:
                plan = self._diagnosed(ctx, chosen, until)
                if plan is not None:
                    return plan
            elif out is not None and out.proven:
                plan = ctx.border_walk(self.name, chosen, until)  # the first such set only
                if plan is not None:
                    return plan
        return None

    def _diagnosed(self, ctx: Context, chosen: frozenset[str], until: float):
        """After a relaxed-unsolvable set: the set with the objects the relaxed goal needs."""
        missing = ctx.missing(frozenset(ctx.task.restrict(chosen).objects))
        if not missing:
            return None
        keep = chosen | missing
        out, plan = ctx.subtask_attempt(self.name, keep, until, f"diagnosis: +{len(missing)} objects")
        if out is not None and out.status not in (Status.TIMEOUT, Status.SKIPPED):
            ctx.objects = keep
        return plan


class Relaxation(Step):
    """Step 2: rough plans on relaxed full tasks, one rule level after another."""

    name = "step2"

    def run(self, ctx: Context):
        levels = [lv for lv in ctx.rules.relaxation if lv]
        if not levels:
            ctx.record(self.name, len(ctx.objects), Status.SKIPPED, 0.0, "no relaxation rules")
            return None
        until = max(ctx.at_fraction(ctx.budget.step2_deadline_fraction),
                    min(ctx.deadline, ctx.clock() + ctx.step2_min_seconds))
        for n, level in enumerate(levels):
            if ctx.time_left(until) < MIN_CALL_SECONDS:
                break
            relaxed = apply_relaxation(ctx.task, level)
            out = ctx.plan_on(self.name, relaxed.task, ctx.pruned_until(until),
                              f"level {n}, {len(relaxed.removed)} objects relaxed away")
            if out.status == Status.SOLVED:
                if not check_plan(ctx.task, out.plan).valid:
                    order = tuple(dict.fromkeys(a for step in out.plan for a in step[1:] if a in ctx.task.objects))
                    ctx.rough, ctx.rough_order, ctx.relaxed_away = frozenset(order), order, relaxed.removed
                    ctx.objects = ctx.objects | ctx.rough
                    return None
                return out.plan  # the rough plan happens to solve the real task
            if out.status == Status.TIMEOUT:
                break
        return None


class Complementary(Step):
    """Step 3: expand with complementary rules and plan.

    Flax plans on ``Comp(O1 ∪ rough)`` with the time left (``paper=True``).  Ours tries
    ``Comp(goal ∪ rough)`` first when there is a rough plan: it is much smaller than O1 on large
    problems, so it fails or succeeds fast; every attempt but the last gets at most half of the
    time left.
    """

    name = "step3"

    def __init__(self, paper: bool = False):
        self.paper = paper

    def run(self, ctx: Context):
        full = complementary_expand(ctx.task, ctx.objects, ctx.rules.complementary)
        candidates = []
        # the rough plan's objects with their complementary ones: Step 3's first set, and what the
        # room brings back
        small = complementary_expand(ctx.task, ctx.task.protected_objects | ctx.rough, ctx.rules.complementary) \
            if ctx.rough else frozenset()
        if ctx.rough and not self.paper and small != full:
            candidates.append(small)
        candidates.append(full)
        ctx.objects = full
        for n, keep in enumerate(candidates):
            last = n == len(candidates) - 1
            until = ctx.deadline if last or len(keep) == len(ctx.task.objects) else ctx.clock() + ctx.time_left() / 2
            if ctx.aware and not last and len(keep) < len(ctx.task.objects):
                until = ctx.pruned_until(until)
            out, plan = ctx.subtask_attempt(self.name, keep, until)
            if plan is not None:
                return plan
            if out is None:
                ctx.record(self.name, len(keep), Status.SKIPPED, 0.0, "same object set already tried")
            if out is not None and out.proven and not out.relaxed_unsolvable and len(keep) < len(ctx.task.objects):
                plan = ctx.border_walk(self.name, keep, ctx.deadline)
                if plan is not None:
                    return plan
            if ctx.aware and out is not None and out.status != Status.SKIPPED:
                break  # the first failure hands over to Grow (after the room, when it is on)
        return self._room(ctx, keep, small)

    def _room(self, ctx: Context, tried: frozenset[str], needed: frozenset[str]):
        """The relaxation's room (``Budget.room_share``) after the set ``tried`` failed: the objects
        the relaxation kept with ``needed`` (the rough plan's, with their complementary ones); a plan or None.
        With ``Budget.room_walls`` what the relaxation kept is tried alone first."""
        if not (ctx.aware and ctx.budget.room_share > 0 and ctx.rough and ctx.relaxed_away) or ctx.proven_unsolvable:
            return None
        walls = ctx.everything - ctx.relaxed_away
        keep = walls | needed
        if keep == ctx.everything or len(keep) <= len(tried):
            return None
        if ctx.budget.room_walls and walls != keep and not walls <= tried:
            # what the relaxation kept, alone: the objects it removed stand still (in SokomindPlus
            # every box off the goal is a wall), so only the goal's objects move and the search is small
            cap = ctx.share_cap(walls, ctx.budget.walls_share)
            out, plan = ctx.subtask_attempt(self.name, walls, ctx.deadline,
                                            f"the relaxation's kept objects, {len(ctx.relaxed_away)} objects left as they are",
                                            cap_seconds=cap, aside=True)
            if plan is not None:
                return plan
            if out is not None and out.proven:
                # only above a settled set: where its search was cut, more objects that move make it harder
                plan = self._ladder(ctx, walls, keep)
                if plan is not None:
                    return plan
        cap = ctx.share_cap(keep, ctx.budget.room_share)
        _, plan = ctx.subtask_attempt(self.name, keep, ctx.deadline,
                                      f"the relaxation's room, {len(ctx.relaxed_away - needed)} objects left as they are",
                                      cap_seconds=cap, aside=True)
        return plan

    @staticmethod
    def rungs(ctx: Context, walls: frozenset[str], room: frozenset[str]) -> list[frozenset[str]]:
        """The sets between ``walls`` (what the relaxation kept) and ``room`` (``Budget.room_ladder``):
        the relaxed-away objects of the room added one at a time, in the order the rough plan first
        needs them (each rough-plan object brings what the complementary rules bring with it).
        Neither end is a rung."""
        base, movable = ctx.task.protected_objects, room - walls
        extra: dict[str, None] = {}
        for o in ctx.rough_order:
            extra.update(dict.fromkeys(sorted(complementary_expand(ctx.task, base | {o}, ctx.rules.complementary) & movable)))
        extra.update(dict.fromkeys(sorted(movable - extra.keys())))
        added = list(extra)
        return [walls | frozenset(added[:j]) for j in range(1, len(added))]

    def _ladder(self, ctx: Context, walls: frozenset[str], room: frozenset[str]):
        """Plan on each rung between ``walls`` and ``room`` in turn (``Budget.room_ladder``) until one
        has a plan or the ladder's share of the time is spent; a plan or None."""
        share = ctx.budget.room_ladder
        if share <= 0 or not ctx.rough_order:
            return None
        budget = share * ctx.pruned_left()
        end = ctx.clock() + budget
        rungs = self.rungs(ctx, walls, room)
        for j, rung in enumerate(rungs, 1):
            left = end - ctx.clock()
            if left < max(MIN_CALL_SECONDS, ctx.budget.cap_min):
                break
            cap = min(left, max(ctx.pruned_cap(rung), budget / 2))
            out, plan = ctx.subtask_attempt(self.name, rung, ctx.deadline,
                                            f"the room's rung {j} of {len(rungs) + 1}, "
                                            f"{len(ctx.relaxed_away - rung)} objects left as they are",
                                            cap_seconds=cap, aside=True)
            if plan is not None:
                return plan
            if j == 1 and ctx.budget.ladder_first_cut and out is not None and timed_out_in_search(out):
                break  # one object more than a proven-unsolvable set is already past lama: on to the room
        return None


class Grow(Step):
    """Ours, after Step 3: grow the set until it is the full task, never returning early with
    time left.

    Each round looks at how the last pruned set failed and proposes larger sets: the objects a
    relaxed plan of the full task needs (when the goal was relaxed-unreachable), the set with its
    neighbours (objects sharing an initial fact with a member: in MazeNamo the cells around the
    path and what stands on them — a cleared cell needs room to put the box), a quarter and a half
    of that ring (its best-scored neighbours, with ``Budget.partial_rings``: the whole ring can
    multiply the ground operators), two rings, the set
    with Step 1's and Step 2's objects, the set with the objects of the next threshold — each with
    the complementary rules applied — and the full task.  It plans on the smallest proposal that
    at least doubles the last call's predicted cost and is predicted to fit in half the time left
    before the full task's reserve; when none fits, on the largest that does; when none does, on
    the full task with whatever time is left, unless the full task is predicted to need more than
    ``Budget.full_task_factor`` times that time: then on the largest proposal predicted to finish
    in it (the full task still comes last, with what is left after).
    """

    name = "fallback"

    def run(self, ctx: Context):
        if ctx.proven_unsolvable:
            return None
        everything = ctx.everything
        current, q = (ctx.last or frozenset(ctx.objects)) | ctx.task.protected_objects, ctx.threshold
        while ctx.time_left() >= MIN_CALL_SECONDS:
            until, share = ctx.deadline, 1.0
            if ctx.search_bound():
                n = ctx.search_timeouts
                keep, why = everything, ("a pruned set" if n == 1 else f"{n} pruned sets in a row") + " timed out in search"
                share = ctx.budget.search_bound_share
                if share < 1:
                    until = ctx.clock() + share * ctx.time_left()
                    why += f", {share:g} of the time left"
            else:
                proposals = self._proposals(ctx, current, q)
                keep = self._choose(ctx, current, proposals)
                why = "" if keep == everything else self._why(keep, proposals)
            full = keep == everything
            retry = ctx.retry_due(self._call_seconds(ctx, keep, until), exclude=keep) if ctx.budget.cut_retries else None
            if retry is not None:  # a cut set's next try costs a fraction of this call: it goes first
                _, plan = ctx.retry_cut(self.name, retry)
                if plan is not None:
                    return plan
                continue
            # a pruned set stops at the full task's reserve and at a few times its predicted cost
            out, plan = ctx.subtask_attempt(self.name, keep, until, why)
            if plan is not None:
                return plan
            if full and share < 1 and out is not None and out.status == Status.TIMEOUT:
                ctx.full_share_spent = True  # the rest goes to pruned sets
                continue
            if ctx.proven_unsolvable or full:
                break
            plan = self._full_turn(ctx, out)
            if plan is not None:
                return plan
            current, q = keep, q * ctx.budget.gamma
        return None

    @staticmethod
    def _call_seconds(ctx: Context, keep: frozenset[str], until: float) -> float:
        """What a call on ``keep`` until ``until`` is worth in seconds: the full task's predicted
        cost (it solves what it finishes) within the time it gets, a pruned set's cap."""
        if keep == ctx.everything:
            return min(ctx.time_left(until), ctx.cost.predict(keep))
        return min(ctx.pruned_cap(keep), ctx.time_left(ctx.pruned_until(until)))

    def _full_turn(self, ctx: Context, out: PlanOutcome | None):
        """After a pruned call, once the full task had its share and was paused: its turn, sized so
        that it keeps ``search_bound_share`` of the time (``Budget.full_task_resume``)."""
        share = ctx.budget.search_bound_share
        if not (ctx.full_share_spent and share < 1 and ctx.full_run is not None and ctx.resumes_full()) \
                or out is None or out.seconds <= 0 or ctx.proven_unsolvable:
            return None
        turn = min(ctx.time_left(), out.seconds * share / (1 - share))
        if turn < MIN_CALL_SECONDS:
            return None
        _, plan = ctx.subtask_attempt(self.name, ctx.everything, ctx.clock() + turn,
                                      f"the full task's turn: {share:g} of the time")
        return plan

    @staticmethod
    def _proposals(ctx: Context, current: frozenset[str], q: float) -> dict[str, frozenset[str]]:
        def comp(objects) -> frozenset[str]:
            return complementary_expand(ctx.task, frozenset(objects) | ctx.task.protected_objects,
                                        ctx.rules.complementary)

        out = {}
        around = ctx.task.neighbours(current)
        base = current
        if ctx.last_outcome is not None and ctx.last_outcome.relaxed_unsolvable:
            missing = ctx.missing(current)
            if missing:
                out["diagnosis"] = comp(current | missing)
                if ctx.budget.partial_rings:  # a part of a ring without them stays relaxed-unsolvable
                    base = out["diagnosis"]
        if ctx.budget.partial_rings:
            # parts of the ring, its best-scored neighbours first: the whole ring can multiply the
            # ground operators (every neighbouring cell brings what stands on it), so smaller
            # steps towards it are on offer for when the time left does not hold the whole ring
            ranked = sorted(around if base == current else ctx.task.neighbours(base), key=lambda o: (-ctx.scores.get(o, 0.0), o))
            for why, share in RING_PARTS:
                k = int(len(ranked) * share)
                if 0 < k < len(ranked):
                    out[why] = comp(base | frozenset(ranked[:k]))
        ring = current | around
        out["ring"] = comp(ring)
        out["two rings"] = comp(ring | ctx.task.neighbours(ring))
        out["step 1 and 2 objects"] = comp(current | ctx.objects | ctx.rough)
        out["next threshold"] = comp(current | {o for o, s in ctx.scores.items() if s >= q and o in ctx.task.objects})
        return {why: s for why, s in out.items() if len(s) > len(current) and ctx.tried.get(s) != float("inf")}

    @staticmethod
    def _choose(ctx: Context, current: frozenset[str], proposals: Mapping[str, frozenset[str]]) -> frozenset[str]:
        everything = ctx.everything
        candidates = sorted(set(proposals.values()), key=lambda s: (ctx.cost.predict(s), len(s)))
        if not ctx.aware:
            return candidates[0] if candidates else everything
        room = ctx.time_left(ctx.pruned_until(ctx.deadline)) / 2  # not pruned_left(): tests hand _choose a stand-in context
        if log.isEnabledFor(logging.DEBUG):
            log.debug("fallback proposals (room %.1fs): %s", room, "; ".join(
                f"{len(s)} objects {ctx.cost.predict(s):.1f}s ({Grow._why(s, proposals)})" for s in candidates))
        fitting = [s for s in candidates if ctx.cost.predict(s) <= room and s != everything]
        worth = [s for s in fitting if _worth(ctx, s, current)]
        if worth:
            return worth[0]
        if fitting:
            return fitting[-1]
        pruned = [s for s in candidates if s != everything]
        if pruned and ctx.full_is_elsewhere():  # the full task is planned beside the loop: the cheapest set
            return pruned[0]
        left = ctx.time_left()
        if pruned and ctx.cost.predict(everything) > ctx.budget.full_task_factor * left:
            # the full task cannot finish in the time left: a pruned set that can is the better bet
            in_time = [s for s in pruned if ctx.cost.predict(s) <= left]
            if in_time:
                return in_time[-1]
        return everything

    @staticmethod
    def _why(keep: frozenset[str], proposals: Mapping[str, frozenset[str]]) -> str:
        return " = ".join(why for why, s in proposals.items() if s == keep)


def configuration(name: str, budget: Budget, recovery: Step | None = None) -> list[Step]:
    """The steps of a configuration; ``recovery`` (Stage 2) goes between Step 1 and Step 2."""
    if name == "pure":
        return [FullTask()]
    if name == "ploi":
        return [ThresholdDecay(None, name="ploi")]
    rec = [recovery] if recovery is not None else []
    if name == "paper":
        return [ThresholdDecay(budget.step1_fraction, full_task=True), *rec, Relaxation(), Complementary(paper=True)]
    if name in ("flax", "full"):
        return [FullTask(only_if_cheap=True, name="pure"),
                ThresholdDecay(budget.step1_fraction, full_task=budget.step1_full_task),
                *rec, Relaxation(), Complementary(), Grow()]
    raise ConfigError(f"unknown config '{name}'; choose one of: {', '.join(CONFIGS)}")


#: ``full`` is ``flax`` with the LLM stages: generated rules, the LLM scorer and recovery (see
#: planner); ``paper`` is the LLM-Flax paper's loop, written as it is there (no cost model)
CONFIGS = ("flax", "ploi", "pure", "full", "paper")


def run_loop(task: Task, *, config: str = "flax",
             scores: Mapping[str, float] | Callable[[], tuple[Mapping[str, float], Sequence[Attempt]]] | None = None,
             rules: RuleSet = EMPTY_RULES, planner: SubtaskPlanner | None = None,
             budget: Budget = Budget(), timeout: float = 60.0, start: float | None = None,
             steps: Sequence[Step] | None = None,
             clock: Callable[[], float] = time.monotonic, preface: Sequence[Attempt] = (),
             full_elsewhere: Callable[[], bool] | None = None,
             stop: Callable[[], bool] | None = None) -> PlanningResult:
    """Run one configuration on ``task`` within ``timeout`` seconds counted from ``start``.

    ``scores`` may be a function returning (scores, attempts): it is called when a step first
    needs scores, and its attempts (object scoring) go into the trace there.  ``preface`` holds
    attempts made before the loop, so they appear in the result's trace and metrics.
    ``full_elsewhere`` and ``stop`` are for a run beside the loop (see :class:`Context`).
    """
    ctx = Context(task=task, given_scores=scores or dict.fromkeys(task.objects, 0.5), rules=rules,
                  planner=planner or FastDownward(), budget=budget,
                  start=clock() if start is None else start, timeout=timeout, clock=clock,
                  attempts=list(preface), aware=config in ("flax", "full"), full_elsewhere=full_elsewhere,
                  stop=stop)
    plan, stage = None, None
    try:
        for step in steps if steps is not None else configuration(config, budget):
            if ctx.time_left() < MIN_CALL_SECONDS or ctx.proven_unsolvable:
                break
            plan = step.run(ctx)
            if plan is not None:
                stage = step.name
                break
    finally:
        ctx.finish()
    seconds = ctx.clock() - ctx.start
    if plan is not None:
        status, message = Status.SOLVED, f"solved by {stage}"
    elif ctx.proven_unsolvable:
        status, message = Status.UNSOLVABLE_PROVEN, f"{ctx.planner.name} proved the full task unsolvable"
    elif ctx.time_left() < MIN_CALL_SECONDS or any(a.status == Status.TIMEOUT for a in ctx.attempts[-1:]):
        status, message = Status.TIMEOUT, f"no plan within {timeout:.1f}s"
    elif ctx.errors:
        status, message = Status.ERROR, ctx.errors[-1]
    else:
        status, message = Status.UNSOLVABLE_INCOMPLETE, "every attempted (pruned) task was unsolvable"
    return PlanningResult(status, plan, stage, tuple(ctx.attempts), seconds, len(task.objects), message,
                          ctx.last_log, rules.source if not rules.empty else "", "",
                          dict(ctx.scores) if ctx.scored else {},
                          plan_cost=ctx.plan_cost if plan is not None else None)

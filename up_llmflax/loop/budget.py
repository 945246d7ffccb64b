"""The loop's budget: every knob of the cost-aware loop (:class:`Budget`), validated, and the
constants its rules share; what each knob does and how its default was chosen is in its comment."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConfigError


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
    #: (its processes stopped, its progress kept: :class:`~up_llmflax.planners.gate.PausableCall`), and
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
    #: (:mod:`~up_llmflax.planners.cpu_cap`), and the cost model learns CPU seconds from such calls, so what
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
    #: (:attr:`~up_llmflax.planners.cost.CostModel.strict`); false: from every call of 500 operators or more,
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
    #: ours, on: the cost model predicts the full task's search from the calls that found a plan
    #: only, not from proofs that a pruned set is unsolvable (:attr:`~up_llmflax.planners.cost.CostModel.proofs_apart`):
    #: one such proof can make the full task look ten times dearer than it is (a 41-object MazeNamo
    #: 10x10 set proven unsolvable after 2.2 s of search and 0.1 s of translation), and then no time
    #: is kept for it.  On generated problems and the training sets (our seeds) it seldom acts:
    #: MazeNamo 10x10 and 12x12 loop-hard 4-22-3 (where it acted 0-1-1, the loss 4.3 s against
    #: 3.7 s), MazeNamo and DifficultLogistics training sets never, SokomindPlus 15x15/18x18 loop-hard
    #: 2-8-1, where it acted once, 1.3 s against 8.7 s.  Off before 2026-12-24 (late night);
    #: docs/BENCHMARKS.md
    cost_proofs_apart: bool = True
    #: ours, off: once a pruned call was cut in its search (the translator finished), a pruned
    #: call's cap is at least RETRY_GROWTH times what it would take with a search as long, against
    #: its translation, as the cut calls' searches were at least (the median of their lower
    #: bounds, :meth:`~up_llmflax.planners.cost.CostModel.predict_searching`).  Caps are otherwise
    #: sized by the translator's prediction, and where search is the time (MazeNamo 15x15 hard 1:
    #: the ring of Step 3's first set solves in 2.3 s, the loop cuts sets at 0.8 s) every pruned
    #: call is cut at its first second.  Off: on generated MazeNamo problems (our seeds) 12x12
    #: loop-hard 1-1-6 (sums 36.0 s against 52.1 s: small unsolvable sets got seconds each),
    #: 10x10 1-6-1; docs/BENCHMARKS.md
    search_sized_caps: bool = False
    #: ours: when Step 3's first set fails and the room is to run (``room_share``), the full task gets
    #: a short try after the relaxation's kept objects alone (``room_walls``) and before the ladder
    #: and the room, when the calls so far predict it at most this share of the time left.  Its limit:
    #: RESERVE_FACTOR times that prediction (at least ``cap_min``, at most the share of the time
    #: left); with ``full_task_resume`` a later full-task attempt goes on from it.  On generated
    #: problems (our seeds): MazeNamo 10x10/12x12 loop-hard 5-9-2, sums 73.0 s against 55.0 s (12.3 s
    #: to 2.8 s, 8.6 s to 3.2 s: the full task solved in 1-2 s where the room and its ladder took
    #: 4-6 s first); SokomindPlus 15x15 loop-hard and 20x20 beyond plain FD 1-10-2 (20x20: sums 147.0 s
    #: against 151.0 s, the try costs about 2 s where the room solves); the training sets never act.
    #: 0: off (the behaviour before 2026-12-25); docs/BENCHMARKS.md
    full_again_share: float = 0.25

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
        if not (_is_number(self.full_again_share) and 0 <= self.full_again_share < 1):
            raise ConfigError(f"full_again_share must be a share of the time in [0, 1), got {self.full_again_share!r}")
        if not (_is_number(self.walls_share) and 0 <= self.walls_share < 1):
            raise ConfigError(f"walls_share must be a share of the time in [0, 1), got {self.walls_share!r}")
        if not self.search_bound_room >= 1:
            raise ConfigError(f"search_bound_room must be at least 1, got {self.search_bound_room}")
        for name in ("cpu_caps", "full_task_resume", "step1_full_task", "partial_rings", "search_bound_full",
                     "search_bound_carry", "cost_strict", "border_walk", "room_walls", "ladder_first_cut",
                     "cost_proofs_apart", "search_sized_caps"):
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

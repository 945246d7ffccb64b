"""Step 3's room (``Budget.room_share``): after Step 3's first set fails, the loop plans on every
object the relaxation kept, with only the rough plan's relaxed-away objects brought back.

The tests of the room and its ladder turn off the full task's short try before them
(``full_again_share=0``): on these tiny tasks it would solve, or settle, the full task first."""

from __future__ import annotations

import pytest

from conftest import REPO, FakeClock, up_problem, up_validate
from up_llmflax.errors import ConfigError
from up_llmflax.generators.sokomindplus import SokoGrid, soko_to_pddl
from up_llmflax.loop import Budget, Complementary, Context, Grow, Step, ThresholdDecay, run_loop
from up_llmflax.planner import LLMFlaxPlanner
from up_llmflax.planners import PlanOutcome, SubtaskPlanner
from up_llmflax.results import Status
from up_llmflax.rules.artifact import load_rules
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.from_up import task_from_up
from up_llmflax.task.validate import check_plan

SOKO_DOMAIN = REPO / "domains" / "sokomindplus" / "domain.pddl"
SOKO_RULES = REPO / "domains" / "sokomindplus" / "rules" / "manual.json"

# 6x6, cells row-major.  Row 1: the robot (6), the goal box b0 (7), an empty cell, the box b1 (9)
# on the way to b0's goal cell (10).  Rows 0 and 2 are free; row 3 is wall; b2 and b3 stand in
# row 4, out of the robot's reach, and row 5 is wall.
#
#   . . . . . .
#   R G . b x .
#   . . . . . .
#   # # # # # #
#   . b . . b .
#   # # # # # #
GRID = SokoGrid(size=6, walls=tuple(range(18, 24)) + tuple(range(30, 36)), boxes=(7, 9, 25, 28), robot=6,
                goals=((0, 10),))
# the rough plan (every box but b0 relaxed away) pushes b0 right along row 1: its set, with b1
# brought back by the complementary rules, cannot move b1 out of the way; the room can (b1 pushed
# along row 1 or into row 0 or 2) and leaves b2 and b3 where they are
ROOM = frozenset({"r", "b0", "b1"} | {f"p{i}" for i in range(36)})


@pytest.fixture
def soko(tmp_path):
    path = tmp_path / "blocked.pddl"
    path.write_text(soko_to_pddl(GRID))
    return path


def _scores(task):
    # Step 1's one set is the robot with the goal's objects: it cannot move b0
    return {o: (0.9 if o in ("r", "b0", "p10") else 0.0) for o in task.objects}


@pytest.mark.parametrize("budget", [Budget(full_first_seconds=0, room_share=0.5, full_again_share=0), Budget(full_first_seconds=0, full_again_share=0)],
                         ids=["0.5", "the-default"])
def test_the_room_solves_where_the_rough_plans_set_cannot_move_the_box_in_the_way(soko, budget):
    task = task_from_pddl(SOKO_DOMAIN, soko)
    planner = LLMFlaxPlanner().subtask_planner
    res = run_loop(task, config="flax", scores=_scores(task), rules=load_rules(SOKO_RULES), planner=planner,
                   timeout=30.0, budget=budget)
    assert res.status == Status.SOLVED and res.stage == "step3", res.trace()
    # the rough plan's set (Step 3's first; Step 1's diagnosis reaches it too) has b1 and no room to move it
    small = frozenset({"r", "b0", "b1"} | {f"p{i}" for i in range(6, 11)})
    assert any(a.kept == small and a.status == Status.UNSOLVABLE_PROVEN for a in res.attempts), res.trace()
    room = res.attempts[-1]
    assert room.status == Status.SOLVED and room.kept == ROOM, room.detail
    assert "the relaxation's room, 2 objects left as they are" in room.detail
    # b2 and b3 are not in the plan's task: their cells are walls there, and the plan holds in the full task
    assert check_plan(task, res.plan).valid
    problem = up_problem(SOKO_DOMAIN, soko)
    _, mapping = task_from_up(problem)
    assert up_validate(problem, mapping.to_up_plan(problem, res.plan))


class Scripted(SubtaskPlanner):
    """Proves every set but the room unsolvable and finds no plan in the room; records the calls."""

    name = "scripted"

    def __init__(self, clock):
        self.clock, self.calls = clock, []

    def solve(self, task, time_limit):
        self.calls.append((frozenset(task.objects), time_limit))
        self.clock.now += 0.1
        if frozenset(task.objects) == ROOM:
            return PlanOutcome(Status.TIMEOUT, None, time_limit, None, "", 900, 0.1, time_limit - 0.1)
        return PlanOutcome(Status.UNSOLVABLE_PROVEN, None, 0.1, 1, "", 100, 0.05, 0.05)


@pytest.mark.parametrize("share", [0.0, 0.25, 0.5])
def test_the_room_gets_its_share_of_the_time_and_grow_goes_on_from_the_set_before_it(soko, share):
    task = task_from_pddl(SOKO_DOMAIN, soko)
    clock = FakeClock()
    planner = Scripted(clock)
    # a scripted planner cannot tell the rough plan: Step 2 is given it (b0 pushed right along row 1)
    res = run_loop(task, config="flax", scores=_scores(task), rules=load_rules(SOKO_RULES), planner=planner,
                   timeout=40.0, clock=clock, budget=Budget(full_first_seconds=0, full_again_share=0, room_share=share, room_walls=False, cpu_caps=False),
                   steps=_steps_with_rough())
    rooms = [(i, limit) for i, (kept, limit) in enumerate(planner.calls) if kept == ROOM]
    if share == 0:
        assert not any("relaxation's room" in a.detail for a in res.attempts)
        return
    (i, limit), = rooms
    before = planner.calls[i - 1][0]  # Step 3's first set, proven unsolvable
    assert "b1" in before and len(before) < len(ROOM)
    # the time left then (each call advances the clock by 0.1 s); the share is of it less the full task's reserve
    left = 40.0 - 0.1 * i
    assert share * (left - 2.0) <= limit <= share * left
    # Grow then grows from Step 3's first set, not from the room
    nxt = planner.calls[i + 1][0]
    assert nxt != ROOM and before < nxt


def _steps_with_rough(rough=("r", "b0", "p6", "p7", "p8", "p9", "p10"), relaxed_away=("b1", "b2", "b3")):
    class GivenRough(Step):
        name = "step2"

        def run(self, ctx):
            ctx.rough, ctx.rough_order = frozenset(rough), tuple(rough)
            ctx.relaxed_away = frozenset(relaxed_away)
            ctx.objects = ctx.objects | ctx.rough
            return None

    return [ThresholdDecay(1 / 6, full_task=False), GivenRough(), Complementary(), Grow()]


@pytest.mark.parametrize("value", [-0.1, 1.0, True, "half"])
def test_room_share_must_be_a_share_below_one(value):
    with pytest.raises(ConfigError, match="room_share"):
        Budget(room_share=value)


# 7x7, no walls.  The robot (21), the goal box b0 (22) and its goal cell (26) in row 3, the box b1
# (24) between them; b2 (0) and b3 (48) in the corners.  With b1 left as a wall b0 goes round it
# through row 2: the relaxation's kept objects alone have a plan.
AROUND = SokoGrid(size=7, walls=(), boxes=(22, 24, 0, 48), robot=21, goals=((0, 26),))


@pytest.mark.parametrize("grid, solved_by", [(GRID, "room"), (AROUND, "walls")], ids=["blocked", "around"])
def test_room_walls_first_plans_on_the_relaxations_kept_objects_alone(tmp_path, grid, solved_by):
    path = tmp_path / "p.pddl"
    path.write_text(soko_to_pddl(grid))
    task = task_from_pddl(SOKO_DOMAIN, path)
    res = run_loop(task, config="flax", scores=_scores(task), rules=load_rules(SOKO_RULES),
                   planner=LLMFlaxPlanner().subtask_planner, timeout=30.0,
                   budget=Budget(full_first_seconds=0, full_again_share=0, room_walls=True, cap_min=5.0))
    # (cap_min 5: every pruned call of this tiny task settles in well under a second on a quiet
    # core; a cap of a second could cut one on a loaded machine and send the loop another way)
    assert res.status == Status.SOLVED and res.stage == "step3", res.trace()
    walls = frozenset(task.objects) - {f"b{k}" for k in range(1, len(grid.boxes))}
    [alone] = [a for a in res.attempts if "relaxation's kept objects" in a.detail]
    assert alone.kept == walls
    if solved_by == "walls":  # b0 round b1, which stays where it is
        assert alone is res.attempts[-1] and alone.status == Status.SOLVED
        assert not any(s[0].startswith("pushbox") and s[2] != "b0" for s in res.plan)
    else:  # b1 blocks row 1 for good: proven at once, and the room solves
        assert alone.status == Status.UNSOLVABLE_PROVEN and "relaxation's room" in res.attempts[-1].detail
    assert check_plan(task, res.plan).valid


class Undecided(Scripted):
    """As :class:`Scripted`, but one given set times out too, in its search (a long search): the
    relaxation's kept objects alone, or the ladder's first rung.  With ``in_translation`` it times
    out before its search starts, in a translation that takes the whole call."""

    def __init__(self, clock, undecided, in_translation=False):
        super().__init__(clock)
        self.undecided, self.in_translation = undecided, in_translation

    def solve(self, task, time_limit):
        if frozenset(task.objects) == self.undecided:
            self.calls.append((self.undecided, time_limit))
            self.clock.now += time_limit
            if self.in_translation:
                return PlanOutcome(Status.TIMEOUT, None, time_limit, None, "", None, time_limit, None)
            return PlanOutcome(Status.TIMEOUT, None, time_limit, None, "", 300, 0.05, time_limit - 0.05)
        return super().solve(task, time_limit)


@pytest.mark.parametrize("share", [0.0, 0.25])
def test_walls_share_gives_the_relaxations_kept_objects_alone_a_share_of_the_time(soko, share):
    task = task_from_pddl(SOKO_DOMAIN, soko)
    walls = frozenset(task.objects) - {"b1", "b2", "b3"}
    clock = FakeClock()
    planner = Undecided(clock, walls)
    run_loop(task, config="flax", scores=_scores(task), rules=load_rules(SOKO_RULES), planner=planner,
             timeout=40.0, clock=clock, steps=_steps_with_rough(),
             budget=Budget(full_first_seconds=0, full_again_share=0, room_walls=True, walls_share=share, cpu_caps=False))
    [(i, limit)] = [(i, limit) for i, (kept, limit) in enumerate(planner.calls) if kept == walls]
    cap = Budget().cap_min * 2  # a pruned set's cap here: CAP_FACTOR times a prediction well under a second
    if share == 0:
        assert limit <= cap
    else:  # the share of the time left then, less the full task's reserve
        left = 40.0 - 0.1 * i
        assert share * (left - 2.0) <= limit <= share * left
    # the room comes after it, with its own share of what is left
    assert planner.calls[i + 1][0] == ROOM


@pytest.mark.parametrize("share", [0.0, 0.25])
def test_room_ladder_adds_the_rough_plans_relaxed_away_objects_one_at_a_time(soko, share):
    task = task_from_pddl(SOKO_DOMAIN, soko)
    # a rough plan that also walks over b2's cell (25): the room brings b1 and b2 back, b1 first
    rough = ("r", "b0", "p6", "p7", "p8", "p9", "p10", "p25")
    res = run_loop(task, config="flax", scores=_scores(task), rules=load_rules(SOKO_RULES),
                   planner=LLMFlaxPlanner().subtask_planner, timeout=30.0, steps=_steps_with_rough(rough),
                   budget=Budget(full_first_seconds=0, full_again_share=0, room_walls=True, room_ladder=share))
    assert res.status == Status.SOLVED and res.stage == "step3", res.trace()
    walls = frozenset(task.objects) - {"b1", "b2", "b3"}
    [alone] = [a for a in res.attempts if "relaxation's kept objects" in a.detail]
    assert alone.kept == walls and alone.status == Status.UNSOLVABLE_PROVEN
    last = res.attempts[-1]
    if share == 0:  # no rungs: the room (b1 and b2 movable) solves
        assert not any("rung" in a.detail for a in res.attempts)
        assert last.kept == walls | {"b1", "b2"} and "relaxation's room" in last.detail
    else:  # the one rung, b1 movable and b2 a wall, solves before the room
        assert last.kept == walls | {"b1"} and "the room's rung 1 of 2" in last.detail, res.trace()
        assert not any("relaxation's room" in a.detail for a in res.attempts)
        assert not any(s[0].startswith("pushbox") and s[2] == "b2" for s in res.plan)
    assert check_plan(task, res.plan).valid
    problem = up_problem(SOKO_DOMAIN, soko)
    _, mapping = task_from_up(problem)
    assert up_validate(problem, mapping.to_up_plan(problem, res.plan))


def test_the_rungs_follow_the_rough_plans_order(soko):
    task = task_from_pddl(SOKO_DOMAIN, soko)
    ctx = Context(task=task, given_scores={}, rules=load_rules(SOKO_RULES), planner=LLMFlaxPlanner().subtask_planner,
                  budget=Budget(), start=0.0, timeout=10.0)
    ctx.relaxed_away = frozenset({"b1", "b2", "b3"})
    walls = frozenset(task.objects) - ctx.relaxed_away
    for order, first in ((("r", "p28", "p9"), "b3"), (("r", "p9", "p28"), "b1")):
        ctx.rough_order = order
        room = walls | {"b1", "b3"}
        assert Complementary.rungs(ctx, walls, room) == [walls | {first}]
    ctx.rough_order = ("r", "p9")
    assert Complementary.rungs(ctx, walls, walls | {"b1"}) == []  # one object more is the room itself


def test_no_ladder_above_kept_objects_whose_search_was_cut(soko):
    task = task_from_pddl(SOKO_DOMAIN, soko)
    walls = frozenset(task.objects) - {"b1", "b2", "b3"}
    clock = FakeClock()
    planner = Undecided(clock, walls)
    rough = ("r", "b0", "p6", "p7", "p8", "p9", "p10", "p25")  # b1 and b2 on its cells: one rung
    res = run_loop(task, config="flax", scores=_scores(task), rules=load_rules(SOKO_RULES), planner=planner,
                   timeout=40.0, clock=clock, steps=_steps_with_rough(rough),
                   budget=Budget(full_first_seconds=0, full_again_share=0, room_walls=True, room_ladder=0.25, cpu_caps=False))
    [i] = [i for i, (kept, _) in enumerate(planner.calls) if kept == walls]
    assert planner.calls[i + 1][0] == walls | {"b1", "b2"}, res.trace()  # the room, no rung between
    assert not any("rung" in a.detail for a in res.attempts)


@pytest.mark.parametrize("first_cut, in_translation", [(False, False), (True, False), (True, True)],
                         ids=["off", "search-cut", "translation-cut"])
def test_ladder_first_cut_ends_the_ladder_when_its_first_rung_is_cut(tmp_path, first_cut, in_translation):
    # GRID with a fifth box, b4, in row 4 (cell 26), off the rough plan below
    path = tmp_path / "five.pddl"
    path.write_text(soko_to_pddl(SokoGrid(size=6, walls=GRID.walls, boxes=GRID.boxes + (26,), robot=6, goals=GRID.goals)))
    task = task_from_pddl(SOKO_DOMAIN, path)
    away = ("b1", "b2", "b3", "b4")
    walls = frozenset(task.objects) - set(away)
    clock = FakeClock()
    planner = Undecided(clock, walls | {"b1"}, in_translation)  # the first rung is cut
    # b1, b2 and b3 on the rough plan's cells, in that order: rungs b1, then b1 and b2; the room all three
    rough = ("r", "b0", "p6", "p7", "p8", "p9", "p10", "p25", "p28")
    res = run_loop(task, config="flax", scores=_scores(task), rules=load_rules(SOKO_RULES), planner=planner,
                   timeout=40.0, clock=clock, steps=_steps_with_rough(rough, away),
                   budget=Budget(full_first_seconds=0, full_again_share=0, room_walls=True, room_ladder=0.25, cpu_caps=False,
                                 ladder_first_cut=first_cut))
    [i] = [i for i, (kept, _) in enumerate(planner.calls) if kept == walls]
    after = [kept for kept, _ in planner.calls[i + 1:i + 4]]
    room = walls | {"b1", "b2", "b3"}
    ends = first_cut and not in_translation  # a rung cut in its translation says nothing of its search
    if ends:  # proven walls, a first rung cut in its search: straight on to the room
        assert after[:2] == [walls | {"b1"}, room], res.trace()
    else:
        assert after == [walls | {"b1"}, walls | {"b1", "b2"}, room], res.trace()
    assert sum("rung" in a.detail for a in res.attempts) == (1 if ends else 2)


def test_ladder_first_cut_must_be_true_or_false():
    with pytest.raises(ConfigError, match="ladder_first_cut"):
        Budget(ladder_first_cut=1)


@pytest.mark.parametrize("value", [-0.1, 1.0, True, "half"])
def test_room_ladder_must_be_a_share_below_one(value):
    with pytest.raises(ConfigError, match="room_ladder"):
        Budget(room_ladder=value)


@pytest.mark.parametrize("value", [-0.1, 1.0, True, "half"])
def test_walls_share_must_be_a_share_below_one(value):
    with pytest.raises(ConfigError, match="walls_share"):
        Budget(walls_share=value)


def test_room_walls_must_be_true_or_false():
    with pytest.raises(ConfigError, match="room_walls"):
        Budget(room_walls="yes")


class FullUndecided(Scripted):
    """As :class:`Scripted`, and the full task times out in its search."""

    def solve(self, task, time_limit):
        if len(task.objects) == len(self.everything):
            self.calls.append((frozenset(task.objects), time_limit))
            self.clock.now += time_limit
            return PlanOutcome(Status.TIMEOUT, None, time_limit, None, "", 900, 0.1, time_limit - 0.1)
        return super().solve(task, time_limit)


@pytest.mark.parametrize("share, walls, elsewhere", [(0.0, False, False), (0.25, False, False), (0.25, True, False),
                                                     (0.001, True, False), (0.25, True, True)])
def test_full_again_tries_the_full_task_before_the_room_when_it_looks_cheap(soko, share, walls, elsewhere):
    from up_llmflax.loop.budget import RESERVE_FACTOR

    task = task_from_pddl(SOKO_DOMAIN, soko)
    clock = FakeClock()
    planner = FullUndecided(clock)
    planner.everything = frozenset(task.objects)
    res = run_loop(task, config="flax", scores=_scores(task), rules=load_rules(SOKO_RULES), planner=planner,
                   timeout=40.0, clock=clock, steps=_steps_with_rough(),
                   budget=Budget(full_first_seconds=0, room_walls=walls, cpu_caps=False, full_again_share=share),
                   full_elsewhere=(lambda: True) if elsewhere else None)
    sizes = [kept for kept, _ in planner.calls]
    room = sizes.index(ROOM)
    full = [i for i, kept in enumerate(sizes) if kept == planner.everything]
    kept_alone = frozenset(task.objects) - {"b1", "b2", "b3"}
    if share == 0.25 and not elsewhere:  # a short try of the full task before the ladder and the room
        i = full[0]
        assert i < room and sizes[i - 1] < ROOM, sizes
        if walls:  # right after the relaxation's kept objects alone
            assert sizes[i - 1] == kept_alone, sizes
        else:  # right after Step 3's first set, just before the room
            assert i == room - 1
        [attempt] = [a for a in res.attempts if "before the room" in a.detail]
        limit = planner.calls[i][1]
        assert limit <= share * (40.0 - 0.1 * i) + 1e-9
        # RESERVE_FACTOR times the prediction (the detail rounds it to a tenth), at least cap_min
        predicted = float(attempt.detail.rsplit("predicted ", 1)[1].rstrip("s"))
        assert limit == pytest.approx(max(Budget().cap_min, RESERVE_FACTOR * predicted), abs=RESERVE_FACTOR * 0.05 + 1e-9)
    else:  # off, the full task predicted above the share of the time left, or planned beside the loop: the room first
        assert not full or full[0] > room, sizes
        assert not any("before the room" in a.detail for a in res.attempts)
        # beside the loop: not even a skipped attempt of the full task in Step 3
        assert not any(a.stage == "step3" and "beside the loop" in a.detail for a in res.attempts)


@pytest.mark.parametrize("value", [-0.1, 1.0, True, "quarter"])
def test_full_again_share_must_be_a_share_below_one(value):
    with pytest.raises(ConfigError, match="full_again_share"):
        Budget(full_again_share=value)

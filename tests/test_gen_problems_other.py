"""tools/gen_problems for SokomindPlus and DifficultLogistics: form, determinism, filtering, CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from types import SimpleNamespace

import pytest
from conftest import REPO, shared_path

from up_llmflax.errors import ProblemGenerationError
from up_llmflax.generators.common import DIFFICULTIES, derive_seed
from up_llmflax.generators.difficultlogistics import DifficultLogisticsFamily
from up_llmflax.generators.generate import generate_family
from up_llmflax.generators.sokomindplus import SokomindPlusFamily
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.generators import difficultlogistics as dl
from up_llmflax.generators import sokomindplus as sk
from up_llmflax.task.validate import check_plan

SOKO_DOMAIN = REPO / "domains" / "sokomindplus" / "domain.pddl"
DL_DOMAIN = REPO / "domains" / "difficultlogistics" / "domain.pddl"
#: the shipped train set's form: small, quick for FD
DL_TRAIN = {"cities": 2, "locations": (3, 5), "packages": (2, 4), "max_height": 2,
            "lock_prob": 0.24, "goals": (1, 2), "goal_bottom": 0.9}


class FakePlanner:
    """Stands in for FastDownward: a fixed time and a plan of ``length`` dummy steps."""

    def __init__(self, seconds=0.1, length=12, status="solved"):
        self.seconds, self.length, self.status, self.calls = seconds, length, status, 0

    def plan(self, domain_text, problem_text, time_limit):
        self.calls += 1
        steps = tuple(("noop",) for _ in range(self.length)) if self.status == "solved" else None
        return SimpleNamespace(status=self.status, plan=steps, seconds=self.seconds)


def no_check(domain_file, text, plan):
    return ""


FAMILIES = {
    "sokomindplus": lambda: SokomindPlusFamily(8),
    "difficultlogistics": lambda: DifficultLogisticsFamily(**DL_TRAIN),
}


# ------------------------------------------------------------------ form of the PDDL

def test_soko_writer_reproduces_every_shipped_problem_byte_for_byte():
    files = sorted(shared_path("benchmarks", "sokomindplus").glob("*/problem_*.pddl"))
    assert len(files) == 450
    for f in files:
        text = f.read_text()
        assert sk.soko_to_pddl(sk.soko_from_pddl(text)) == text, f


def test_logistics_writer_reproduces_every_shipped_problem_byte_for_byte():
    files = sorted(shared_path("benchmarks", "difficultlogistics").glob("*/problem_*.pddl"))
    assert len(files) == 300
    for f in files:
        text = f.read_text()
        assert dl.logistics_to_pddl(dl.logistics_from_pddl(text)) == text, f


def _preds(task):
    return {f[0] for f in task.init}


@pytest.mark.parametrize("domain", sorted(FAMILIES))
def test_generated_problems_parse_with_our_parser_and_up_like_the_shipped_ones(tmp_path, domain):
    from unified_planning.io import PDDLReader

    family = FAMILIES[domain]()
    dom = SOKO_DOMAIN if domain == "sokomindplus" else DL_DOMAIN
    shipped = task_from_pddl(dom, shared_path("benchmarks", domain, "train", "problem_1.pddl"))
    for seed in range(3):
        inst = family.draw(derive_seed(0, seed, domain))
        path = tmp_path / f"{seed}.pddl"
        path.write_text(family.to_pddl(inst))
        task = task_from_pddl(dom, path)
        assert _preds(task) <= _preds(shipped) | {"locked", "switch-for"}
        assert set(task.objects.values()) <= set(shipped.objects.values())
        problem = PDDLReader().parse_problem(str(dom), str(path))
        assert len(problem.goals) >= 1 and problem.name


def test_generated_problems_read_back_to_the_same_instance():
    for seed in range(20):
        g = sk.random_soko(9, seed)
        assert sk.soko_from_pddl(sk.soko_to_pddl(g)) == g
        p = dl.random_logistics(dl.LogisticsParams(), seed)
        assert dl.logistics_from_pddl(dl.logistics_to_pddl(p)) == p


# ------------------------------------------------------------------ determinism

@pytest.mark.parametrize("domain", sorted(FAMILIES))
def test_same_seed_same_text_and_problem_n_independent_of_count(tmp_path, domain):
    fam = FAMILIES[domain]()
    a = fam.to_pddl(fam.draw(42))
    assert a == FAMILIES[domain]().to_pddl(FAMILIES[domain]().draw(42))
    assert a != fam.to_pddl(fam.draw(43))
    assert derive_seed(0, 1, domain) != derive_seed(0, 1, "mazenamo")
    generate_family(fam, tmp_path / "a", 2, seed=7, planner=FakePlanner(), validate=no_check)
    generate_family(fam, tmp_path / "b", 4, seed=7, planner=FakePlanner(), validate=no_check)
    for n in range(2):
        assert (tmp_path / "a" / f"problem_{n}.pddl").read_bytes() == (tmp_path / "b" / f"problem_{n}.pddl").read_bytes()
    assert (tmp_path / "a" / "problem_0.pddl").read_bytes() != (tmp_path / "a" / "problem_1.pddl").read_bytes()
    index = json.loads((tmp_path / "a" / "index.json").read_text())
    assert index["domain"] == domain and index["complete"]
    for entry in index["problems"]:
        assert entry["seed"] == derive_seed(7, entry["candidate"], domain)
        assert (tmp_path / "a" / entry["file"]).read_text() == fam.to_pddl(fam.draw(entry["seed"]))


# ------------------------------------------------------------------ proportions and invariants

def test_soko_proportions_and_invariants():
    walls = boxes = cells = 0
    ngoals = Counter()
    for seed in range(300):
        g = sk.random_soko(15, seed)
        n = 225
        wall, box = set(g.walls), set(g.boxes)
        assert len(box) == len(g.boxes) and not wall & box and g.robot not in wall | box
        assert 13 <= len(g.boxes) <= 45  # int(0.06 n) .. int(0.2 n), like dev_15x15
        goal_boxes = [k for k, _ in g.goals]
        goal_cells = [p for _, p in g.goals]
        assert len(set(goal_boxes)) == len(goal_boxes) and len(set(goal_cells)) == len(goal_cells)
        assert all(p not in wall | box and p != g.robot for p in goal_cells)
        walls, boxes, cells = walls + len(wall), boxes + len(box), cells + n
        ngoals[len(g.goals)] += 1
    assert abs(walls / cells - 0.19) < 0.01
    assert abs(boxes / cells - 0.13) < 0.01
    assert abs(ngoals[1] / 300 - 0.6) < 0.08 and set(ngoals) == {1, 2}


def test_soko_cheap_filter_finds_walled_off_goals_and_stuck_boxes(tmp_path):
    # 5x5; box b0 at p12 (centre), robot p6, goal cell p14
    open_grid = sk.SokoGrid(5, (), (12,), 6, ((0, 14),))
    assert sk.unsolvable_reason(open_grid) == ""
    walled = sk.SokoGrid(5, (9, 13, 19), (12,), 6, ((0, 14),))  # p14 cut off by walls
    assert sk.unsolvable_reason(walled) == "goal walled off"
    stuck = sk.SokoGrid(5, (), (0,), 6, ((0, 14),))  # b0 in the corner p0
    assert sk.unsolvable_reason(stuck) == "goal box stuck"
    res = generate_family(SokomindPlusFamily(6, walls=0.6, boxes=(0.06, 0.1), goal_weights=(1,)),
                             tmp_path, 1,
                             max_attempts=10, planner=FakePlanner(), validate=no_check)
    cheap = sum(res.rejected[r] for r in ("goal walled off", "goal box stuck", "too few free cells"))
    assert cheap >= 1
    assert res.attempts - cheap == len(res.kept) + sum(v for r, v in res.rejected.items() if r.startswith("fd "))


def test_logistics_invariants_and_proportions():
    locks = cities = bottoms = goals_n = cross = 0
    for seed in range(200):
        p = dl.random_logistics(dl.LogisticsParams(), seed)
        nc = len(p.locations)
        assert nc == 5 and all(8 <= n <= 12 for n in p.locations) and all(6 <= n <= 10 for n in p.packages)
        assert len(p.keys) == 2 and len(set(p.keys)) == 2 and p.planes == 2
        locked = {lk for lk, _ in p.locks}
        roads = set(p.roads)
        assert all((b, a) in roads for a, b in roads) and len(roads) == len(p.roads)
        assert len({lk.split("_")[0] for lk in locked}) == len(locked)  # at most one per city
        for lk, panel in p.locks:
            assert (panel, lk) in roads and sum(1 for a, _ in roads if a == lk) >= 2
        assert not locked & set(p.trucks) and set(p.plane_at) <= set(p.airports)
        home = {x: loc for loc, s in p.stacks for x in s}
        assert sorted(home) == sorted(p.package_names())
        assert all(1 <= len(s) <= 3 and all(x.split("_")[0][3:] == loc.split("_")[0][1:] for x in s)
                   for loc, s in p.stacks)
        assert 3 <= len(p.goals) <= 5 and len({x for x, _ in p.goals}) == len(p.goals)
        for x, loc in p.goals:
            assert loc not in locked and loc != home[x]
            cross += x.split("_")[0][3:] != loc.split("_")[0][1:]
            bottoms += any(s[0] == x for _, s in p.stacks)
        goals_n += len(p.goals)
        locks, cities = locks + len(p.locks), cities + nc
    assert abs(locks / cities - 0.5) < 0.08
    assert abs(cross / goals_n - 0.34) < 0.06 and abs(bottoms / goals_n - 0.66) < 0.06


def test_bad_parameters_name_the_parameter(tmp_path):
    cases = [
        (lambda: SokomindPlusFamily(8, walls=1.0), "walls"),
        (lambda: SokomindPlusFamily(8, boxes=(0.3, 0.1)), "boxes"),
        (lambda: SokomindPlusFamily(4, boxes=(0.0, 0.05)), "boxes MAX"),
        (lambda: SokomindPlusFamily(10, walls=0.95), "walls 0.95 leaves about 5"),
        (lambda: SokomindPlusFamily(8, goal_weights=(0, 0)), "goal_weights"),
        (lambda: DifficultLogisticsFamily(cities=0), "cities"),
        (lambda: DifficultLogisticsFamily(locations=(5, 3)), "locations"),
        (lambda: DifficultLogisticsFamily(cities=1, packages=(2, 2), goals=(1, 3)), "goals MAX 3"),
        (lambda: DifficultLogisticsFamily(cities=1, packages=(1, 1), goals=(1, 1), keys=2), "keys"),
        (lambda: DifficultLogisticsFamily(lock_prob=1.5), "lock_prob"),
    ]
    for make, word in cases:
        with pytest.raises(ProblemGenerationError, match=word):
            make()
    with pytest.raises(ProblemGenerationError, match="thresholds"):
        generate_family(SokomindPlusFamily(8), tmp_path, 1, thresholds=(3, 2, 1), planner=FakePlanner())


# ------------------------------------------------------------------ difficulty

def test_default_thresholds_scale_with_size():
    assert sk.default_thresholds(10) == (1.0, 3.0, 10.0) < sk.default_thresholds(15)
    assert sk.default_thresholds(5) == (0.5, 1.5, 5.0)
    assert dl.default_thresholds(2) == (1.0, 3.0, 10.0) < dl.default_thresholds(5) == (6.25, 18.75, 62.5)


@pytest.mark.parametrize("domain", sorted(FAMILIES))
@pytest.mark.parametrize("seconds,label", [(0.5, "easy"), (2.0, "medium"), (5.0, "hard"), (20.0, "expert")])
def test_injected_timings_label_the_problems(tmp_path, domain, seconds, label):
    res = generate_family(FAMILIES[domain](), tmp_path, 2, seed=1, thresholds=(1, 3, 10),
                             planner=FakePlanner(seconds=seconds), validate=no_check)
    assert [p["difficulty"] for p in res.kept] == [label, label]
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["solved_by_difficulty"][label] == 2 and index["parameters"]["thresholds"] == [1, 3, 10]


def test_difficulty_filter_and_rejections(tmp_path):
    fam = FAMILIES["difficultlogistics"]()
    res = generate_family(fam, tmp_path / "a", 2, difficulty="hard", max_attempts=5,
                             planner=FakePlanner(seconds=0.1), validate=no_check)
    assert res.bound_hit and res.rejected["difficulty easy"] == 5 and "kept 0 of 2 hard" in res.message
    res = generate_family(fam, tmp_path / "b", 1, max_attempts=2, planner=FakePlanner(length=3),
                             validate=no_check)
    assert res.rejected["plan too short"] == 2
    res = generate_family(fam, tmp_path / "c", 1, max_attempts=1, planner=FakePlanner(length=12))
    assert res.rejected["invalid plan"] == 1  # the real check_plan refuses the dummy steps


# ------------------------------------------------------------------ real Fast Downward

@pytest.mark.parametrize("domain,family,dom", [
    ("sokomindplus", lambda: SokomindPlusFamily(6), SOKO_DOMAIN),
    ("difficultlogistics", lambda: DifficultLogisticsFamily(**{**DL_TRAIN, "locations": (3, 4),
                                                                  "packages": (2, 3)}), DL_DOMAIN),
])
def test_small_generation_with_fd_keeps_valid_plans(tmp_path, domain, family, dom):
    from up_llmflax.planners.fast_downward import FastDownward

    res = generate_family(family(), tmp_path, 1, seed=0, min_plan_length=5, fd_time_limit=20,
                             max_attempts=10)
    assert not res.bound_hit, res.message
    [entry] = res.kept
    path = tmp_path / entry["file"]
    out = FastDownward().plan(dom.read_text(), path.read_text(), 20)
    assert out.status == "solved" and len(out.plan) >= 5
    assert check_plan(task_from_pddl(dom, path), out.plan).valid
    assert entry["difficulty"] in DIFFICULTIES and entry["plan_length"] >= 5


def test_cli_sokomindplus_writes_problems_and_index(tmp_path):
    out = tmp_path / "gen"
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "gen_problems"), "--family", "sokomindplus",
                           "--size", "6", "--count", "1", "-o", str(out), "--fd-time-limit", "20",
                           "--min-plan-length", "5"], check=False, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    index = json.loads((out / "index.json").read_text())
    assert index["domain"] == "sokomindplus" and index["parameters"]["walls"] == 0.19
    [p] = index["problems"]
    assert (out / "problem_0.pddl").read_text() == sk.soko_to_pddl(sk.random_soko(6, p["seed"]))


@pytest.mark.parametrize("args,message", [
    (["--family", "sokomindplus", "--size", "8", "--heavy", "0.1"], "--heavy does not apply"),
    (["--family", "difficultlogistics", "--size", "8"], "--size does not apply"),
    (["--family", "sokomindplus"], "needs --size"),
    (["--family", "nosuchfamily"], "--family must be one of"),
    (["--family", "difficultlogistics", "--goals", "9,4"], "goals must satisfy"),
])
def test_cli_bad_input_exits_1(tmp_path, args, message):
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "gen_problems"), "-o", str(tmp_path), *args],
                          check=False, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and message in proc.stderr, proc.stderr

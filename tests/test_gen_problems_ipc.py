"""Object-rich IPC variants (blocks, logistics, miconic): form, determinism, validation, FD, CLI."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from collections import Counter
from types import SimpleNamespace

import pytest
from conftest import REPO, shared_path

from up_llmflax.errors import ProblemGenerationError
from up_llmflax.generators import GENERATORS
from up_llmflax.generators import blocks as bw
from up_llmflax.generators import logistics as lg
from up_llmflax.generators import miconic as mc
from up_llmflax.generators.common import DIFFICULTIES, derive_seed
from up_llmflax.generators.generate import generate_family
from up_llmflax.task.from_pddl import task_from_pddl
from up_llmflax.task.validate import check_plan

DOMAINS = {name: REPO / "domains" / name / "domain.pddl" for name in ("blocks", "logistics", "miconic")}
#: small parameters: FD solves these in well under a second
SMALL = {"blocks": {"blocks": 12, "max_height": 4, "goals": (2, 3)},
         "logistics": {"cities": 3, "locations": (1, 2), "planes": 1, "packages": 12, "goals": (2, 3)},
         "miconic": {"floors": 8, "passengers": 15, "goals": (2, 3)}}


def family(name: str, **params):
    return GENERATORS.get(name)(**params)


class FakePlanner:
    """Stands in for FastDownward: a fixed time and a plan of ``length`` dummy steps."""

    def __init__(self, seconds=0.1, length=12):
        self.seconds, self.length = seconds, length

    def plan(self, domain_text, problem_text, time_limit):
        return SimpleNamespace(status="solved", plan=tuple(("noop",) for _ in range(self.length)),
                               seconds=self.seconds)


def no_check(domain_file, text, plan):
    return ""


def parsed(name: str, text: str, tmp_path):
    path = tmp_path / f"{name}.pddl"
    path.write_text(text)
    return task_from_pddl(DOMAINS[name], path)


# ------------------------------------------------------------------ the shipped domains

def test_shipped_domains_are_the_ipc_ones():
    for name, path in DOMAINS.items():
        assert family(name).domain_file() == path
        assert path.read_text() == shared_path("benchmarks", "ipc", name, "domain.pddl").read_text()
        assert (path.parent / "README.md").is_file()
    pyproject = (REPO / "pyproject.toml").read_text()
    for name in DOMAINS:
        assert f'"domains.{name}" = ["*.pddl", "*.md"]' in pyproject


# ------------------------------------------------------------------ determinism

@pytest.mark.parametrize("name", sorted(DOMAINS))
def test_same_seed_same_text_and_problem_n_independent_of_count(tmp_path, name):
    fam = family(name)
    text = fam.to_pddl(fam.draw(42))
    assert text == family(name).to_pddl(family(name).draw(42))
    assert text != fam.to_pddl(fam.draw(43))
    small = family(name, **SMALL[name])
    generate_family(small, tmp_path / "a", 2, seed=7, planner=FakePlanner(), validate=no_check)
    generate_family(small, tmp_path / "b", 3, seed=7, planner=FakePlanner(), validate=no_check)
    for n in range(2):
        assert (tmp_path / "a" / f"problem_{n}.pddl").read_bytes() == (tmp_path / "b" / f"problem_{n}.pddl").read_bytes()
    index = json.loads((tmp_path / "a" / "index.json").read_text())
    assert index["domain"] == name and index["complete"] and index["parameters"]["min_plan_length"] == 4
    for entry in index["problems"]:
        assert entry["seed"] == derive_seed(7, entry["candidate"], name)
        assert (tmp_path / "a" / entry["file"]).read_text() == small.to_pddl(small.draw(entry["seed"]))
        assert entry["objects"]["goals"] == len(entry["goals"])


# ------------------------------------------------------------------ parameters

@pytest.mark.parametrize("make,word", [
    (lambda: family("blocks", blocks=1), "blocks must satisfy 2 <= MIN"),
    (lambda: family("blocks", blocks=(30, 20)), "blocks must satisfy"),
    (lambda: family("blocks", max_height=0), "max_height must be an integer of at least 1, got 0"),
    (lambda: family("blocks", blocks=4, goals=(2, 4)), "goals MAX 4"),
    (lambda: family("blocks", ontable=1.5), "ontable"),
    (lambda: family("blocks", buried=-0.1), "buried"),
    (lambda: family("logistics", cities=0), "cities must be an integer of at least 1, got 0"),
    (lambda: family("logistics", locations=(3, 2)), "locations must satisfy"),
    (lambda: family("logistics", planes=0), "planes must be an integer of at least 1, got 0"),
    (lambda: family("logistics", packages=3, goals=(2, 5)), "goals MAX 5 exceeds packages MIN 3"),
    (lambda: family("logistics", cross_city=2), "cross_city"),
    (lambda: family("logistics", cities=1, locations=(0, 2)), "locations MIN"),
    (lambda: family("miconic", floors=1), "floors must be an integer of at least 2, got 1"),
    (lambda: family("miconic", passengers=(0, 3)), "passengers must satisfy"),
    (lambda: family("miconic", passengers=2, goals=3), "goals MAX 3 exceeds passengers MIN 2"),
    (lambda: family("miconic", floors="ten"), "floors"),
])
def test_bad_parameters_name_the_parameter_and_value(make, word):
    with pytest.raises(ProblemGenerationError, match=re.escape(word)):
        make()


def test_a_single_count_stands_for_a_range():
    assert bw.BlocksParams(blocks=20).checked().blocks == (20, 20)
    assert lg.LogisticsParams(packages=(10, 12)).checked().packages == (10, 12)
    assert mc.MiconicParams(passengers=5, goals=2).checked().goals == (2, 2)


def test_default_thresholds_scale_with_size():
    assert bw.default_thresholds((150, 150)) == bw.BASE_THRESHOLDS < bw.default_thresholds((300, 300))
    assert lg.default_thresholds(lg.LogisticsParams()) == lg.BASE_THRESHOLDS
    assert lg.default_thresholds(lg.LogisticsParams(cities=40)) > lg.BASE_THRESHOLDS
    assert mc.default_thresholds(mc.MiconicParams()) == mc.BASE_THRESHOLDS
    assert mc.default_thresholds(mc.MiconicParams(floors=2, passengers=1, goals=1)) == \
        tuple(round(t * 0.1, 2) for t in mc.BASE_THRESHOLDS)


# ------------------------------------------------------------------ form of the PDDL

def _goal_facts(task):
    assert all(lit.positive for lit in task.goal)
    return [lit.fact for lit in task.goal]


def test_blocks_parse_with_the_intended_counts_and_a_consistent_goal(tmp_path):
    above_goal = 0
    for seed in range(40):
        params = {} if seed < 5 else SMALL["blocks"]
        fam = family("blocks", **params)
        p = fam.draw(derive_seed(0, seed, "blocks"))
        task = parsed("blocks", fam.to_pddl(p), tmp_path)
        n = 150 if seed < 5 else 12
        assert Counter(task.objects.values()) == {"block": n}
        by = Counter(f[0] for f in task.init)
        assert by["handempty"] == 1 and by["ontable"] == by["clear"] == len(p.towers)
        assert by["on"] == n - len(p.towers) and max(len(t) for t in p.towers) <= (10 if seed < 5 else 4)
        supported = {f[1] for f in task.init if f[0] in ("on", "ontable")}
        assert len(supported) == n  # every block on exactly one thing
        goal = _goal_facts(task)
        assert 2 <= len(goal) <= (5 if seed < 5 else 3) and not set(goal) & task.init
        placed = [f[1] for f in goal]
        under = [f[2] for f in goal if f[0] == "on"]
        assert len(set(placed)) == len(placed) and len(set(under)) == len(under)
        on = {f[1]: f[2] for f in goal if f[0] == "on"}
        for x in on:  # no cycle
            seen, z = {x}, on[x]
            while z in on:
                assert z not in seen
                seen.add(z)
                z = on[z]
        above_goal += p.counts()["blocks_above_goal_blocks"] > 0
    assert above_goal >= 30  # goal blocks mostly lie under others


def test_logistics_parse_with_the_intended_counts_and_places(tmp_path):
    fam = family("logistics")
    cross = goals = 0
    for seed in range(20):
        p = fam.draw(derive_seed(0, seed, "logistics"))
        task = parsed("logistics", fam.to_pddl(p), tmp_path)
        kinds = Counter(task.objects.values())
        assert kinds["city"] == kinds["airport"] == kinds["truck"] == 20
        assert kinds["airplane"] == 3 and kinds["package"] == 150 and 40 <= kinds["location"] <= 80
        city_of = {f[1]: f[2] for f in task.init if f[0] == "in-city"}
        places = [o for o, t in task.objects.items() if t in ("airport", "location")]
        assert sorted(city_of) == sorted(places)  # every place in exactly one city
        assert Counter(city_of[a] for a, t in task.objects.items() if t == "airport") == {f"cit{c}": 1 for c in range(1, 21)}
        at = {f[1]: f[2] for f in task.init if f[0] == "at"}
        assert sorted(at) == sorted(o for o, t in task.objects.items() if t in ("truck", "airplane", "package"))
        for o, t in task.objects.items():
            if t == "truck":
                assert city_of[at[o]] == "cit" + o[3:]
            elif t == "airplane":
                assert task.objects[at[o]] == "airport"
            elif t == "package":
                assert city_of[at[o]] == "cit" + o[3:].split("_")[0]
        goal = _goal_facts(task)
        assert 2 <= len(goal) <= 5 and not set(goal) & task.init and len({f[1] for f in goal}) == len(goal)
        cross += sum(city_of[at[x]] != city_of[y] for _, x, y in goal)
        goals += len(goal)
    assert 0.3 < cross / goals < 0.7


def test_miconic_parse_with_the_complete_order_and_one_trip_per_passenger(tmp_path):
    fam = family("miconic")
    for seed in range(3):
        p = fam.draw(derive_seed(0, seed, "miconic"))
        task = parsed("miconic", fam.to_pddl(p), tmp_path)
        assert Counter(task.objects.values()) == {"floor": 150, "passenger": 600}
        by = Counter(f[0] for f in task.init)
        assert by == {"above": 150 * 149 // 2, "origin": 600, "destin": 600, "lift-at": 1}
        assert ("above", "f3", "f7") in task.init and ("above", "f7", "f3") not in task.init
        origin = {f[1]: f[2] for f in task.init if f[0] == "origin"}
        destin = {f[1]: f[2] for f in task.init if f[0] == "destin"}
        assert all(origin[x] != destin[x] for x in origin)
        goal = _goal_facts(task)
        assert 2 <= len(goal) <= 5 and {f[0] for f in goal} == {"served"} and len(set(goal)) == len(goal)


def test_miconic_writer_keeps_the_ipc_layout():
    ipc = shared_path("benchmarks", "ipc", "miconic", "task05.pddl").read_text()
    origin = re.findall(r"\(origin p\d+ f(\d+)\)", ipc)
    destin = re.findall(r"\(destin p\d+ f(\d+)\)", ipc)
    elevator = mc.Elevator(10, tuple((int(a), int(b)) for a, b in zip(origin, destin)), tuple(range(5)))
    ours = mc.miconic_to_pddl(elevator).replace("mixed-f10-p5", "mixed-f10-p5-u0-v0-g0-a0-n0-A0-B0-N0-F0-r0")
    assert ours.strip() == ipc.strip()
    assert "not-boarded" not in ours and "not-served" not in ours


# ------------------------------------------------------------------ real Fast Downward

@pytest.mark.parametrize("name", sorted(DOMAINS))
def test_small_generation_with_fd_keeps_valid_plans(tmp_path, name):
    res = generate_family(family(name, **SMALL[name]), tmp_path, 2, seed=3, fd_time_limit=20, max_attempts=6)
    assert not res.bound_hit, res.message
    assert res.rejected["invalid plan"] == 0  # kept problems' plans validated on the full task
    for entry in res.kept:
        assert entry["difficulty"] in DIFFICULTIES and entry["plan_length"] >= 4
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["domain"] == name and index["complete"] and len(index["problems"]) == 2


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(DOMAINS))
def test_default_parameters_fd_solves_and_the_plan_validates(tmp_path, name):
    from up_llmflax.planners.fast_downward import FastDownward

    fam = family(name)
    text = fam.to_pddl(fam.draw(derive_seed(0, 0, name)))
    out = FastDownward().plan(DOMAINS[name].read_text(), text, 120)
    assert out.status == "solved" and len(out.plan) >= fam.min_plan_length
    assert check_plan(parsed(name, text, tmp_path), out.plan).valid


# ------------------------------------------------------------------ command line

def _cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "up_llmflax.cli", "gen-problems", *args],
                          check=False, capture_output=True, text=True, timeout=timeout)


def test_cli_blocks_writes_problems_and_index(tmp_path):
    out = tmp_path / "gen"
    proc = _cli("--family", "blocks", "--blocks", "10,14", "--max-height", "4", "--goals", "2,3",
                "--count", "1", "--seed", "5", "-o", str(out), "--fd-time-limit", "20")
    assert proc.returncode == 0, proc.stderr
    index = json.loads((out / "index.json").read_text())
    assert index["domain"] == "blocks" and index["seed"] == 5
    assert index["parameters"]["blocks"] == [10, 14] and index["parameters"]["min_plan_length"] == 4
    [p] = index["problems"]
    fam = family("blocks", blocks=(10, 14), max_height=4, goals=(2, 3))
    assert (out / "problem_0.pddl").read_text() == fam.to_pddl(fam.draw(p["seed"]))
    assert 10 <= p["objects"]["blocks"] <= 14


@pytest.mark.parametrize("args,code,message", [
    (["--family", "blocks", "--floors", "5"], 1, "--floors does not apply to --family blocks (only to miconic)"),
    (["--family", "miconic", "--keys", "2"], 1, "--keys does not apply"),
    (["--family", "blocks", "--blocks", "1"], 1, "blocks must satisfy"),
    (["--family", "logistics", "--planes", "0"], 1, "planes must be an integer of at least 1, got 0"),
    (["--family", "miconic", "--passengers", "x"], 64, "MIN,MAX"),
    (["--family", "blocks", "--max-seconds", "0"], 1, "max_seconds must be a positive number of seconds, got 0"),
    (["--family", "blocks", "--loop-hard", "-3"], 1, "loop_hard must be a positive timeout in seconds, got -3.0"),
    (["--family", "blocks", "--loop-hard", "soon"], 64, "--loop-hard: invalid float value"),
])
def test_cli_bad_input_exits_with_a_message(tmp_path, args, code, message):
    proc = _cli("-o", str(tmp_path), *args, timeout=60)
    assert proc.returncode == code and message in proc.stderr, proc.stderr

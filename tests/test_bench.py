"""The benchmark harness: aggregation maths, tables, resumption, the per-run hard limit, Dask."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import BENCH, DATA, MAZE_DOMAIN, REPO, shared_path

from up_llmflax.errors import BenchError
from up_llmflax.results import Status
from up_llmflax.bench.aggregate import (
    common_table,
    wins_table,
    baselines_table,
    delta,
    main_table,
    report,
    summarize,
)
from up_llmflax.bench.configs import (
    ConfigOptions,
    ConfigSpec,
    load_config_file,
    resolve,
)
from up_llmflax.bench.runner import (
    HARD_LIMIT,
    Job,
    Results,
    job_seed,
    make_jobs,
    phase_deadline,
    run_all,
    run_job,
)
from up_llmflax.bench.suites import PRESETS, Suite, directory_suite, preset_suites
from up_llmflax.bench.worker import enter_phase

DOORS = DATA / "doors"


def row(suite, config, solved, seconds=1.0, length=10, status=None, **kw):
    r = {"suite": suite, "suite_label": suite.replace("_", " "), "config": config, "config_label": config,
         "problem": kw.pop("problem", "p"), "timeout": kw.pop("timeout", 10.0), "fingerprint": "f",
         "solved": solved, "seconds": seconds, "plan_length": length if solved else "",
         "status": status or ("solved" if solved else "timeout")}
    r.update(kw)
    return r


# ------------------------------------------------------------------------------ aggregation
def test_success_rate_and_means_count_only_valid_plans_within_time():
    rows = [row("a", "m", True, 1.0, 10, problem="0"), row("a", "m", True, 3.0, 20, problem="1"),
            row("a", "m", False, 9.9, problem="2"),
            row("a", "m", False, 2.0, status="invalid-plan", problem="3", plan_valid=False),
            row("a", "m", False, 12.0, status="over-time", problem="4")]
    (s,) = summarize(rows)
    assert (s.n, s.solved, s.sr) == (5, 2, 0.4)
    assert s.mean_seconds == pytest.approx(2.0) and s.median_seconds == pytest.approx(2.0)
    assert s.mean_length == pytest.approx(15.0)
    assert s.statuses == {"solved": 2, "timeout": 1, "invalid-plan": 1, "over-time": 1}


def test_nothing_solved_has_no_mean_time():
    (s,) = summarize([row("a", "m", False), row("a", "m", False, problem="1")])
    assert s.sr == 0.0 and s.mean_seconds is None and s.mean_length is None


def test_stage_objects_are_the_mean_share_kept_by_the_last_attempt_of_each_stage():
    rows = [row("a", "m", True, step1_objects=40, step3_objects=20, total_objects=100),
            row("a", "m", True, problem="1", step1_objects=60, total_objects=200)]
    (s,) = summarize(rows)
    # each problem against its own total: (40/100 + 60/200) / 2; step3 only where it ran
    assert s.stages == {"step1": pytest.approx(0.35), "step3": pytest.approx(0.2)} and s.total_objects == 150.0


def test_delta_sr_formatting():
    assert delta(0.733, 0.0) == "+0.733" and delta(0.9, 1.0) == "-0.100" and delta(0.5, 0.5) == "±0.000"


def test_main_table_pairs_manual_and_llm_with_delta_bold_and_dagger():
    rows = ([row("t1", "flax-manual", True, 2.0, 20, problem=str(i)) for i in range(2)]
            + [row("t1", "llm-flax", True, 1.0, 18, problem="0"), row("t1", "llm-flax", False, problem="1")]
            + [row("t2", "flax-manual", False, problem=str(i)) for i in range(2)]
            + [row("t2", "llm-flax", True, 4.0, 30, problem=str(i)) for i in range(2)])
    text = main_table(summarize(rows))
    lines = text.splitlines()
    assert lines[2] == "| t1 | flax-manual | **1.000** | -0.500 | 2.000 | 20.0 |"
    assert lines[3] == "| | llm-flax | 0.500 | | **1.000** | 18.0 |"
    assert lines[4] == "| t2 | flax-manual | 0.000 | +1.000 | — | — |"
    assert lines[5] == "| | llm-flax | **1.000** | | **4.000** | 30.0 |"
    # averages: SR over both tasks; manual's time and length skip t2 (nothing solved) and say so
    assert lines[6] == "| Average (2 tasks) | flax-manual | 0.500 | +0.250 | 2.000† | 20.0† |"
    assert lines[7] == "|  | llm-flax | **0.750** |  | 2.500 | 24.0 |"
    assert "exclude t2" in text


def test_main_table_needs_both_configurations():
    assert main_table(summarize([row("t", "flax-manual", True)])) == ""


def test_baselines_table_bolds_best_sr_and_best_time():
    rows = [row("t", "pure-fd", True, 5.0), row("t", "ploi", False), row("t", "flax-manual", True, 2.0)]
    text = baselines_table(summarize(rows))
    assert "| t | pure-fd | **1.000** | 5.000 | 10.0 |" in text
    assert "|  | ploi | 0.000 | — | — |" in text
    assert "|  | flax-manual | **1.000** | **2.000** | 10.0 |" in text


def test_report_orders_configurations_as_asked():
    rows = [row("t", "b", True), row("t", "a", True)]
    text = report(rows, order=["a", "b"])
    assert text.index("| a |") < text.index("| b |")
    assert "Table main" not in text


# ------------------------------------------------------------------------------ configurations, suites
def test_named_configurations_resolve_and_fingerprint_what_runs():
    manual = resolve("flax-manual")
    assert manual.params == {"config": "flax", "scorer": "gnn", "rules": "manual"} and manual.label == "Manual"
    assert resolve("pure-fd").params == {"config": "pure", "fd_grounder": "translator", "fd_alias": "lama-first"}
    a = resolve("llm-flax", ConfigOptions(llm_rules="paper-gemma3-12b"))
    b = resolve("llm-flax", ConfigOptions(llm_rules="paper-qwen2.5-14b"))
    assert a.fingerprint() != b.fingerprint()
    assert ConfigSpec.from_json(a.to_json()) == a


def test_llm_configurations_need_a_rule_artifact():
    with pytest.raises(BenchError, match="--llm-rules"):
        resolve("llm-flax")
    with pytest.raises(BenchError, match="no such rule file"):
        resolve("llm-flax", ConfigOptions(llm_rules="/nonexistent/rules.json"))


def test_unknown_configuration_and_up_engine_are_named():
    with pytest.raises(BenchError, match="unknown configuration 'fast'"):
        resolve("fast")
    with pytest.raises(BenchError, match="no unified-planning OneshotPlanner named 'nope'.*fast-downward"):
        resolve("up:nope")
    assert resolve("up:fast-downward").up_name == "fast-downward"


def test_config_file_is_checked(tmp_path):
    f = tmp_path / "c.json"
    f.write_text(json.dumps({"mine": {"engine": "llmflax", "params": {"config": "pure"}, "colour": 1}}))
    with pytest.raises(BenchError, match=r"'mine' has unknown field\(s\) \['colour'\]"):
        load_config_file(f)
    f.write_text("{nope")
    with pytest.raises(BenchError, match="c.json: not JSON"):
        load_config_file(f)
    f.write_text(json.dumps({"mine": {"engine": "llmflax", "label": "Mine", "params": {"config": "pure"}}}))
    spec = resolve("mine", ConfigOptions(extra=load_config_file(f)))
    assert spec.label == "Mine" and spec.params == {"config": "pure"}


def test_mazenamo_paper_preset_has_the_papers_suites_and_timeouts():
    suites = preset_suites("mazenamo-paper", BENCH.parent)
    assert [s.name for s in suites] == ["10x10_easy", "10x10_medium", "10x10_hard", "12x12_medium", "12x12_hard",
                                        "12x12_expert", "15x15_medium", "15x15_hard"]
    assert {s.group: s.timeout for s in suites} == {"10x10": 10.0, "12x12": 30.0, "15x15": 40.0}
    assert all(len(s.problems) == 10 for s in suites)
    assert [p.name for p in suites[0].problems[:3]] == ["problem_0.pddl", "problem_1.pddl", "problem_2.pddl"]
    assert suites[2].label == "10x10 Hard" and PRESETS["mazenamo-paper"].llm_rules == "paper-gemma3-12b"
    two = preset_suites("mazenamo-paper", BENCH.parent, ["15x15_hard"], limit=2)
    assert len(two) == 1 and len(two[0].problems) == 2
    with pytest.raises(BenchError, match=r"no suite\(s\) \['20x20'\]"):
        preset_suites("mazenamo-paper", BENCH.parent, ["20x20"])


@pytest.mark.parametrize("name", ["difficultlogistics", "sokomindplus"])
def test_other_domain_presets_exist(name):
    suites = preset_suites(name, BENCH.parent)
    assert suites and all(s.timeout == 40.0 and s.problems and s.domain.is_file() for s in suites)


def test_directory_suite_errors_name_the_path(tmp_path):
    with pytest.raises(BenchError, match="no .pddl problem files"):
        directory_suite(DOORS / "domain.pddl", tmp_path, 10)
    with pytest.raises(BenchError, match="no such file"):
        directory_suite(tmp_path / "d.pddl", tmp_path, 10)


def test_job_seeds_do_not_depend_on_order_or_count():
    assert job_seed(0, "ploi", "s", "p1") == job_seed(0, "ploi", "s", "p1")
    assert job_seed(0, "ploi", "s", "p1") != job_seed(0, "ploi", "s", "p2") != job_seed(1, "ploi", "s", "p2")
    suite = Suite("s", "s", DOORS / "domain.pddl", (DOORS / "problem.pddl",), 5.0)
    jobs_a = make_jobs([resolve("pure-fd"), resolve("ploi")], [suite], "doors")
    jobs_b = make_jobs([resolve("ploi")], [suite], "doors")
    assert jobs_a[1].seed == jobs_b[0].seed


# ------------------------------------------------------------------------------ running (real processes)
def two_problem_suites(tmp_path) -> list[Suite]:
    """Two tiny problems with known plans: the doors fixture and a 3x3 MazeNamo grid."""
    return [Suite("doors", "Doors", DOORS / "domain.pddl", (DOORS / "problem.pddl",), 20.0),
            Suite("maze3", "Maze 3x3", MAZE_DOMAIN, (DATA / "maze3" / "problem.pddl",), 20.0)]


def leftover_processes(tmp: Path) -> list[int]:
    """Live processes whose TMPDIR lies in this test's temp folder (job workers and their FD calls)."""
    import psutil

    out = []
    for p in psutil.process_iter(["pid"]):
        try:
            if str(tmp) in p.environ().get("TMPDIR", ""):
                out.append(p.pid)
        except (psutil.AccessDenied, psutil.NoSuchProcess, psutil.ZombieProcess):
            continue
    return out


def describe_processes(pids: list[int]) -> list[str]:
    """What each process is (for a failure message)."""
    import psutil

    out = []
    for pid in pids:
        try:
            out.append(f"{pid}: {' '.join(psutil.Process(pid).cmdline())[:200]}")
        except psutil.Error:
            out.append(f"{pid}: gone")
    return out


def test_run_job_solves_and_checks_the_plan_with_up(tmp_path, private_tempdir):
    job = Job(resolve("pure-fd"), "doors", two_problem_suites(tmp_path)[0], DOORS / "problem.pddl", 7)
    r = run_job(job.to_json())
    assert r["status"] == "solved" and r["solved"] is True and r["plan_valid"] is True
    assert r["plan_length"] == 4 and 0 < r["seconds"] <= r["wall_seconds"]
    assert r["config_label"] == "Pure FD" and r["total_objects"] == 8 and r["max_rss_mb"] > 10
    assert "cpu" not in r  # not pinned
    assert list(private_tempdir.iterdir()) == []


def test_a_pinned_run_records_its_core(tmp_path):
    import os

    core = sorted(os.sched_getaffinity(0))[-1]
    job = Job(resolve("pure-fd"), "doors", two_problem_suites(tmp_path)[0], DOORS / "problem.pddl", 7)
    r = run_job(job.to_json(), cpu=core)
    assert r["status"] == "solved" and r["cpu"] == core


def test_a_worker_error_becomes_a_row_with_its_message(tmp_path):
    bad = Suite("x", "x", DOORS / "domain.pddl", (tmp_path / "missing.pddl",), 5.0)
    r = run_job(Job(resolve("pure-fd"), "doors", bad, tmp_path / "missing.pddl", 0).to_json())
    assert r["status"] == "error" and r["solved"] is False and "missing.pddl" in r["error"]


def test_overrunning_run_is_killed_recorded_and_the_run_goes_on(tmp_path, private_tempdir):
    """12x12 hard with plain FD runs far past 8 s; the hard limit (timeout 25 s + grace -17 s, so
    8 s of wall time) kills the worker and the FD it started; the next job still runs."""
    hard = shared_path("benchmarks", "mazenamo", "dev_12x12_hard", "problem_0.pddl")
    suites = [Suite("h", "h", MAZE_DOMAIN, (hard,), 25.0), two_problem_suites(tmp_path)[1]]
    suites[1] = Suite("maze3", "maze3", MAZE_DOMAIN, suites[1].problems, 30.0)
    with Results(tmp_path / "out") as results:
        rows = run_all(make_jobs([resolve("pure-fd")], suites, "mazenamo"), results, grace=-17.0, progress=False)
    assert [r["status"] for r in rows] == [HARD_LIMIT, "solved"]
    assert rows[0]["solved"] is False and "solve call ran past the hard limit of 8s" in rows[0]["error"]
    assert 7.9 < rows[0]["wall_seconds"] < 8 + 15  # the limit counts from the solve call, not the parse
    assert leftover_processes(private_tempdir) == []
    assert list(private_tempdir.iterdir()) == []  # the killed job's temporary folder went too


def test_the_hard_limit_counts_from_the_solve_call_and_reading_has_its_own(tmp_path):
    """Reading a big problem with UP's reader must not eat the solve call's limit (it took 30-45 s
    on 750-object miconic problems under load and got plain FD killed before it had started)."""
    phase = tmp_path / "phase.txt"
    assert phase_deadline(str(phase), 100.0, 50.0, setup=600.0) == ("setup", 700.0)
    enter_phase(str(phase), "solve")
    name, until = phase_deadline(str(phase), 100.0, 50.0, setup=600.0)
    assert name == "solve" and abs(until - (time.monotonic() + 50.0)) < 1.0
    enter_phase(str(phase), "check")
    name, until = phase_deadline(str(phase), 100.0, 50.0, setup=600.0)
    assert name == "check" and abs(until - (time.monotonic() + 600.0)) < 1.0
    phase.write_text("garbage")
    assert phase_deadline(str(phase), 100.0, 50.0, setup=600.0) == ("setup", 700.0)
    enter_phase(None, "solve")  # no phase file: nothing to tell


def test_resumption_skips_finished_runs_and_reruns_changed_or_cut_ones(tmp_path):
    suites = two_problem_suites(tmp_path)
    jobs = make_jobs([resolve("pure-fd")], suites, "mix")
    with Results(tmp_path / "out") as results:
        first = run_all(jobs, results, progress=False)
        # one writer per folder: a second run on it is refused while the first holds it
        with pytest.raises(BenchError, match="another llmflax bench run is writing"):
            Results(tmp_path / "out")
    assert [r["status"] for r in first] == ["solved", "solved"]
    with Results(tmp_path / "out") as results:
        again = run_all(jobs, results, progress=False)
    assert again == first  # nothing ran: the same rows come back
    assert len((tmp_path / "out" / "rows.jsonl").read_text().splitlines()) == 2
    # a line cut by a crash is set aside and its job runs again
    path = tmp_path / "out" / "rows.jsonl"
    lines = path.read_text().splitlines()
    path.write_text(lines[0] + "\n" + lines[1][:40] + "\n")
    with Results(tmp_path / "out") as res:
        assert len(res.rows) == 1
        assert (tmp_path / "out" / "rows.jsonl.unreadable").read_text().startswith(lines[1][:40])
        rows = run_all(jobs, res, progress=False)
        assert [r["problem"] for r in rows] == ["problem", "problem"] and len(res.rows) == 2
        # --rerun: jobs whose last row has a given status run again; the new row supersedes the old
        res.append(dict(rows[0], status="error", solved=False))
        assert jobs[0].key() not in res.done(["error"]) and jobs[0].key() in res.done()
        rows = run_all(jobs, res, progress=False, rerun=["error"])
        assert [r["status"] for r in rows] == ["solved", "solved"] and len(res.rows) == 4
    # a different configuration behind the same name (another fingerprint) is not taken for done
    other = ConfigSpec("pure-fd", "llmflax", "Pure FD", {"config": "pure", "planner": "lama-first"})
    assert all(j.key() not in res.done() for j in make_jobs([other], suites, "mix"))


def test_two_local_workers(tmp_path):
    with Results(tmp_path / "o") as results:
        rows = run_all(make_jobs([resolve("pure-fd")], two_problem_suites(tmp_path), "mix"), results, workers=2,
                       progress=False)
    assert [r["suite"] for r in rows] == ["doors", "maze3"] and all(r["solved"] for r in rows)


@pytest.mark.slow
def test_dask_local_cluster_runs_two_tiny_problems(tmp_path):
    import distributed  # the test extra brings Dask (and matplotlib, pymimir): nothing here is skipped

    with (distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl,
          Results(tmp_path / "o") as results):
        rows = run_all(make_jobs([resolve("pure-fd")], two_problem_suites(tmp_path), "mix"), results,
                       scheduler=cl.scheduler_address, progress=False)
    assert [(r["suite"], r["status"], r["plan_valid"]) for r in rows] == [("doors", "solved", True),
                                                                        ("maze3", "solved", True)]


def test_mimir_peer_plans_are_checked_by_up(tmp_path):
    suite = two_problem_suites(tmp_path)[1]
    r = run_job(Job(resolve("mimir"), "mazenamo", suite, suite.problems[0], 0).to_json())
    assert r["status"] == "solved" and r["plan_valid"] is True and r["engine"] == "mimir"


# ------------------------------------------------------------------------------ the command line
def bench(*args, cwd=REPO):
    return subprocess.run([sys.executable, str(REPO / "tools" / "bench"), "--no-progress", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=600, check=False)


def test_mimir_gets_the_requirements_its_parser_insists_on(tmp_path):
    """IPC miconic uses types without declaring :typing: FD and UP read it, Mimir refuses it. The
    bench declares what Mimir names, in a copy, and Mimir's plan still passes UP's validator."""
    domain = tmp_path / "domain.pddl"
    domain.write_text((DOORS / "domain.pddl").read_text().replace(":typing", ""))
    problem = tmp_path / "problem.pddl"
    problem.write_text((DOORS / "problem.pddl").read_text())
    suite = Suite("doors", "doors", domain, (problem,), 20.0)
    r = run_job(Job(resolve("mimir"), "doors", suite, problem, 0).to_json())
    assert r["status"] == "solved" and r["plan_valid"] is True, r.get("error")
    domain.write_text(domain.read_text().replace("(:requirements", "(:requirements :no-such-thing", 1))
    r = run_job(Job(resolve("mimir"), "doors", suite, problem, 0).to_json())
    assert r["status"] == "error" and "no-such-thing" in r["error"]


def test_cli_writes_tables_csv_json_and_resumes(tmp_path):
    probs = tmp_path / "problems"
    probs.mkdir()
    for i in range(2):
        (probs / f"problem_{i}.pddl").write_text((DOORS / "problem.pddl").read_text())
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"flax-norules": {"label": "Flax (no rules)",
                                                "params": {"config": "flax", "scorer": "uniform"}}}))
    args = ["--domain", DOORS / "domain.pddl", "--problems", probs, "--configs", "pure-fd,flax-norules",
            "--config-file", cfg, "--timeout", "10", "--out", tmp_path / "out"]
    out = bench(*args)
    assert out.returncode == 0, out.stderr
    assert "| problems | Pure FD | **1.000** |" in out.stdout and "Flax (no rules)" in out.stdout
    folder = tmp_path / "out"
    assert {p.name for p in folder.iterdir()} >= {"rows.jsonl", "rows.csv", "results.json", "tables.md"}
    data = json.loads((folder / "results.json").read_text())
    assert len(data["rows"]) == 4 and {s["sr"] for s in data["summaries"]} == {1.0}
    assert (folder / "rows.csv").read_text().splitlines()[0].startswith("benchmark,suite,")
    # per-stage costs: a dict per row in rows.jsonl, JSON in rows.csv, a table in tables.md
    first = json.loads((folder / "rows.jsonl").read_text().splitlines()[0])
    assert first["stage_costs"]["pure"]["calls"] == 1 and first["stage_costs"]["pure"]["ground_operators"] > 0
    with open(folder / "rows.csv", newline="") as f:
        from_csv = [r["stage_costs"] for r in csv.DictReader(f)]
    assert [json.loads(c) if c else {} for c in from_csv] == [r.get("stage_costs", {}) for r in data["rows"]]
    assert "## Cost per stage (means per run)" in (folder / "tables.md").read_text()
    again = bench(*args, "-v")
    assert again.returncode == 0 and "resuming: 4 of 4 runs" in again.stderr
    assert len((folder / "rows.jsonl").read_text().splitlines()) == 4


def test_cli_bad_input_exits_1_with_the_reason(tmp_path):
    out = bench("--preset", "mazenamo-paper", "--configs", "pure-fd,warp", "--out", tmp_path)
    assert out.returncode == 1 and "unknown configuration 'warp'" in out.stderr
    out = bench("--out", tmp_path)
    assert out.returncode == 1 and "nothing to run" in out.stderr
    out = bench("--preset", "mazenamo-paper", "--report-only", "--out", tmp_path / "empty")
    assert out.returncode == 1 and "no rows" in out.stderr


# ------------------------------------------------------------------------------ plots
def assert_real_png(path):
    """A PNG of a real figure: the magic bytes, a figure-sized canvas, and not one flat colour."""
    import matplotlib.image

    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path
    pixels = matplotlib.image.imread(str(path))
    height, width = pixels.shape[:2]
    assert width >= 300 and height >= 200, (path, pixels.shape)
    colours = pixels.reshape(-1, pixels.shape[-1])
    assert (colours.max(axis=0) - colours.min(axis=0)).max() > 0.2, f"{path} is blank"
    # more than a frame: a good share of the canvas differs from its most common colour (the background)
    background = colours[0]
    assert (abs(colours - background).max(axis=1) > 0.05).mean() > 0.01, f"{path} holds almost nothing"


def test_result_plots_are_pngs(tmp_path):
    from up_llmflax.bench.plots import result_plots

    rows = [row(f"{g}_{lvl}", c, ok, 1.0 + i, group=g, level=lvl, problem=str(i))
            for g in ("10x10", "12x12") for lvl in ("easy", "hard") for c in ("a", "b")
            for i, ok in enumerate((True, False))]
    paths = result_plots(rows, tmp_path)
    assert [p.name for p in paths] == ["sr_heatmap.png", "sr_vs_difficulty.png", "time_distributions.png"]
    for p in paths:
        assert_real_png(p)


def test_a_blank_figure_is_not_taken_for_a_real_one(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6, 4))
    fig.savefig(tmp_path / "blank.png")
    plt.close(fig)
    with pytest.raises(AssertionError, match="blank"):
        assert_real_png(tmp_path / "blank.png")


def test_maze_of_reads_the_grid_of_a_generated_problem():
    from up_llmflax.bench.plots import maze_of
    from up_llmflax.task.from_pddl import task_from_pddl

    task = task_from_pddl(str(MAZE_DOMAIN), str(DATA / "maze3" / "problem.pddl"))
    maze = maze_of(task)
    assert maze.size == 3 and maze.robot == 6 and maze.kind == {"o1": "light", "o2": "heavy"}
    assert maze.obstacle_at == {"o1": 3, "o2": 4}


def test_pipeline_trace_figure(tmp_path):
    from up_llmflax.bench.plots import pipeline_trace

    problem = REPO / "domains" / "mazenamo" / "problems" / "10x10_easy_problem_0.pddl"
    out = pipeline_trace(MAZE_DOMAIN, problem, {"config": "flax", "scorer": "gnn", "rules": "manual"}, 20.0,
                         tmp_path / "trace.png")
    assert_real_png(out)


def test_plot_cli(tmp_path):
    tool = [sys.executable, str(REPO / "tools" / "plot")]
    out = subprocess.run([*tool, "results", tmp_path], capture_output=True, text=True, check=False)
    assert out.returncode == 1 and "no rows.jsonl" in out.stderr
    out = subprocess.run([*tool, "trace", MAZE_DOMAIN, tmp_path / "nope.pddl"], capture_output=True, text=True,
                         check=False)
    assert out.returncode == 1 and "nope.pddl: no such file" in out.stderr
    out = subprocess.run([*tool, "trace", MAZE_DOMAIN, DATA / "maze3" / "problem.pddl", "--config", "mimir"],
                         capture_output=True, text=True, check=False)
    assert out.returncode == 1 and "runs mimir" in out.stderr
    with Results(tmp_path) as results:
        results.append(row("10x10_easy", "a", True, group="10x10", level="easy"))
    out = subprocess.run([*tool, "results", tmp_path], capture_output=True, text=True, check=False)
    assert out.returncode == 0 and (tmp_path / "sr_heatmap.png").is_file()


def test_sigterm_stops_the_run_kills_its_jobs_and_keeps_finished_rows(tmp_path, private_tempdir):
    """A run stopped with SIGTERM (as a batch system does) exits 130, leaves no process or
    temporary folder behind, and the next start runs what was left."""
    import os
    import signal
    import time

    probs = tmp_path / "problems"
    probs.mkdir()
    (probs / "problem_0.pddl").write_text((DATA / "maze3" / "problem.pddl").read_text())
    hard = shared_path("benchmarks", "mazenamo", "dev_12x12_hard", "problem_0.pddl")
    (probs / "problem_1.pddl").write_text(hard.read_text())  # plain FD needs far more than the test waits
    out = tmp_path / "out"
    cmd = [sys.executable, str(REPO / "tools" / "bench"), "--no-progress", "--domain", MAZE_DOMAIN, "--problems",
           probs, "--configs", "pure-fd", "--timeout", "60", "--out", out]
    proc = subprocess.Popen([str(c) for c in cmd], env={**os.environ, "TMPDIR": str(private_tempdir)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # wait for the first row, then a little into the second job
        if (out / "rows.jsonl").is_file() and (out / "rows.jsonl").read_text().strip():
            break
        time.sleep(0.2)
    time.sleep(4)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    rows = [json.loads(line) for line in (out / "rows.jsonl").read_text().splitlines()]
    assert [(r["problem"], r["status"]) for r in rows] == [("problem_0", "solved")]
    # the runner's watchdog (planners/reaper.py, a session of its own) sees its end a moment later
    # and exits after its last sweep: wait for it as for any process that ends by itself
    end = time.monotonic() + 10
    while leftover_processes(private_tempdir) and time.monotonic() < end:
        time.sleep(0.1)
    assert leftover_processes(private_tempdir) == [], describe_processes(leftover_processes(private_tempdir))
    assert list(private_tempdir.iterdir()) == []


def test_rows_record_what_they_measured_by_content(tmp_path):
    from up_llmflax.bench.provenance import file_digest, source_digest

    suite = two_problem_suites(tmp_path)[0]
    with Results(tmp_path / "o") as results:
        (r,) = run_all(make_jobs([resolve("pure-fd")], [suite], "doors"), results, progress=False)
    assert r["code_version"] == source_digest() and r["code_version"].startswith("src-")
    assert r["content"]["domain"] == file_digest(suite.domain)
    assert r["content"]["problem"] == file_digest(suite.problems[0])
    assert r["content"]["rules"] == "none" and r["commit"]


def _copy_suite(folder: Path, domain_text: str, problem_text: str) -> Suite:
    """A suite named "probs" in ``folder`` (same name, whatever the folder)."""
    d = folder / "probs"
    d.mkdir(parents=True, exist_ok=True)
    (folder / "domain.pddl").write_text(domain_text)
    (d / "problem.pddl").write_text(problem_text)
    return directory_suite(folder / "domain.pddl", d, 20.0)


def test_rows_of_another_domain_problem_or_artifact_with_the_same_names_are_not_reused(tmp_path):
    doors_d, doors_p = (DOORS / "domain.pddl").read_text(), (DOORS / "problem.pddl").read_text()
    a = _copy_suite(tmp_path / "a", doors_d, doors_p)
    with Results(tmp_path / "out") as results:
        (first,) = run_all(make_jobs([resolve("pure-fd")], [a], "x"), results, progress=False)
        # another folder, same suite and problem names, other problem content: a new job
        b = _copy_suite(tmp_path / "b", doors_d, doors_p.replace("(:goal", " ; another problem\n (:goal"))
        jobs_b = make_jobs([resolve("pure-fd")], [b], "x")
        assert jobs_b[0].base_key() == make_jobs([resolve("pure-fd")], [a], "x")[0].base_key()
        assert jobs_b[0].key() not in results.done()
        # the same files again: done
        assert make_jobs([resolve("pure-fd")], [a], "x")[0].key() in results.done()
    # a rule artifact behind the same tag whose content changed: a new job
    rules = tmp_path / "rules.json"
    rules.write_text((REPO / "domains" / "mazenamo" / "rules" / "manual.json").read_text())
    maze = Suite("m", "M", MAZE_DOMAIN, (DATA / "maze3" / "problem.pddl",), 20.0)
    spec = ConfigSpec("mine", "llmflax", "Mine", {"config": "flax", "rules": str(rules), "scorer": "uniform"})
    before = make_jobs([spec], [maze], "x")[0]
    data = json.loads(rules.read_text())
    data["provenance"]["notes"] = "edited"
    rules.write_text(json.dumps(data))
    after = make_jobs([spec], [maze], "x")[0]
    assert before.base_key() == after.base_key() and before.key() != after.key()
    assert before.to_json()["content"]["rules"] != after.to_json()["content"]["rules"]


def test_a_missing_artifact_fails_before_anything_runs(tmp_path):
    spec = ConfigSpec("mine", "llmflax", "Mine", {"config": "flax", "rules": "no-such-tag"})
    with pytest.raises(BenchError, match="configuration 'mine' on .*no shipped artifact tagged 'no-such-tag'"):
        make_jobs([spec], [Suite("m", "M", MAZE_DOMAIN, (DATA / "maze3" / "problem.pddl",), 20.0)], "x")


def test_rerun_is_only_for_harness_failures_and_is_counted(tmp_path):
    suite = two_problem_suites(tmp_path)[0]
    jobs = make_jobs([resolve("pure-fd")], [suite], "doors")
    with Results(tmp_path / "o") as results:
        with pytest.raises(BenchError, match="only error, hard-limit may run again, not timeout"):
            run_all(jobs, results, progress=False, rerun=["timeout"])
        (r,) = run_all(jobs, results, progress=False)
        results.append(dict(r, status="hard-limit", solved=False))
        run_all(jobs, results, progress=False, rerun=["hard-limit"])
        assert results.reruns([jobs[0].key()]) == 2  # the first row and the hard-limit row were superseded


def test_report_flags_rows_of_mixed_code_and_lists_provenance():
    rows = [row("s", "pure-fd", True, problem="p0", code_version="src-aaa", content={"rules": "none"}),
            row("s", "pure-fd", True, problem="p1", code_version="src-bbb", content={"rules": "none"})]
    text = report(rows)
    assert "**Mixed rows:** pure-fd on s has rows of 2 different code versions" in text
    assert "## Provenance" in text and "src-aaa, src-bbb" in text
    clean = report([row("s", "pure-fd", True, problem="p0", code_version="src-aaa")])
    assert "Mixed rows" not in clean


def test_common_solved_ratios_and_wins_compare_problem_by_problem():
    rows = [row("s", "pure-fd", True, 10.0, problem="p0"), row("s", "flax", True, 1.0, problem="p0"),
            row("s", "pure-fd", True, 4.0, problem="p1"), row("s", "flax", True, 4.2, problem="p1"),
            row("s", "pure-fd", False, problem="p2"), row("s", "flax", True, 2.0, problem="p2"),
            row("s", "pure-fd", True, 1.0, problem="p3"), row("s", "flax", False, problem="p3")]
    common = common_table(rows, ["pure-fd", "flax"])
    # common solved: p0 and p1; medians 7.0 and 2.6; per-problem ratios 0.1 and 1.05
    assert "| s | 2 | pure-fd | 7.000 | 1.00 | 1.00 |" in common
    assert "|  |  | flax | 2.600 | 0.37 | 0.32 |" in common
    wins = wins_table(rows, ["pure-fd", "flax"])
    # flax vs pure-fd: wins p0 (faster) and p2 (only it solved), ties p1 (within 10 %), loses p3
    assert "|  | flax | 2–1–1 |  |" in wins and "| s | pure-fd |  | 1–1–2 |" in wins


def test_a_valid_plan_past_the_timeout_is_over_time_and_an_invalid_one_never_counts():
    from up_llmflax.bench.worker import TIME_TOLERANCE, judge

    assert judge(Status.SOLVED, 10.0 + TIME_TOLERANCE / 2, True, 10.0) == Status.SOLVED
    assert judge(Status.SOLVED, 10.0 + TIME_TOLERANCE * 2, True, 10.0) == Status.OVER_TIME
    assert judge(Status.SOLVED, 1.0, False, 10.0) == Status.INVALID_PLAN
    assert judge(Status.TIMEOUT, 12.0, None, 10.0) == Status.TIMEOUT


def test_the_worker_loads_rules_and_model_before_its_clock(monkeypatch):
    """What the bench's ``seconds`` leaves out: after ``prepare``, a solve reads no rule file and
    loads no model."""
    from unified_planning.io import PDDLReader
    from unified_planning.shortcuts import OneshotPlanner

    import scorers.gnn
    import up_llmflax.planner as planner_module

    problem = PDDLReader().parse_problem(str(MAZE_DOMAIN), str(DATA / "maze3" / "problem.pddl"))
    with OneshotPlanner(name="llmflax", params={"rules": "manual", "scorer": "gnn"}) as engine:
        engine.prepare(problem)
        calls = []
        monkeypatch.setattr(planner_module, "load_rules", lambda *a, **k: calls.append(a) or None)
        real = scorers.gnn.GNNScorer.__init__
        monkeypatch.setattr(scorers.gnn.GNNScorer, "__init__", lambda *a, **k: calls.append(a) or real(*a, **k))
        result = engine.solve(problem, timeout=20)
    assert result.plan is not None and calls == []


def test_the_engine_steps_benchmark_measures_every_step_of_a_tree(tmp_path):
    """``benchmarks/engine_steps.py`` (the Python around Fast Downward, trees side by side) on a
    small fixture: every step gets a time from the tree's own process, and the table shows them."""
    out = subprocess.run([sys.executable, REPO / "benchmarks" / "engine_steps.py", "--domain", DOORS / "domain.pddl",
                          "--problems", DOORS / "problem.pddl", "--trees", f"{REPO},{REPO}", "--repeat", "1",
                          "-o", tmp_path / "steps.json"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    rows = json.loads((tmp_path / "steps.json").read_text())
    (per_problem,) = rows[str(REPO)].values()
    assert set(per_problem) == {"UP kind", "UP -> Task", "relaxed exploration", "ground-action estimate",
                                "object graph", "restrict to 5%"} and all(v >= 0 for v in per_problem.values())
    assert "| relaxed exploration |" in out.stdout and "ratio to the first" in out.stdout
    bad = subprocess.run([sys.executable, REPO / "benchmarks" / "engine_steps.py", "--domain", DOORS / "domain.pddl",
                          "--problems", DOORS / "problem.pddl", "--trees", str(tmp_path)], capture_output=True, text=True)
    assert bad.returncode == 2 and "not a checkout" in bad.stderr


def test_stage_costs_sum_a_runs_calls_per_stage_and_the_table_averages_over_runs():
    from up_llmflax.bench.aggregate import stage_cost_table
    from up_llmflax.results import Attempt, PlanningResult, Status

    attempts = (Attempt("scoring", 9, Status.SCORED, 0.1),  # no planner call: not counted
                Attempt("step1", 5, Status.TIMEOUT, 1.5, ground_operators=100, translate_seconds=0.2,
                        search_seconds=1.3),
                Attempt("step1", 6, Status.SKIPPED, 0.0),
                Attempt("fallback", 7, Status.SOLVED, 0.5, ground_operators=300, translate_seconds=0.3,
                        search_seconds=0.1),
                Attempt("step1", 7, Status.UNSOLVABLE_PROVEN, 0.2, ground_operators=50, translate_seconds=0.1,
                        search_seconds=0.0))
    result = PlanningResult(Status.SOLVED, (), "fallback", attempts, 2.3, 9)
    costs = result.stage_costs()
    assert list(costs) == ["step1", "fallback"]
    assert costs["step1"] == {"calls": 2, "ground_operators": 150, "translate_seconds": pytest.approx(0.3),
                              "search_seconds": pytest.approx(1.3)}
    assert result.planner_costs() == {"ground_operators": 450, "translate_seconds": pytest.approx(0.6),
                                      "search_seconds": pytest.approx(1.4)}
    one = {**row("s", "flax", True, 2.3, problem="p0"), "stage_costs": costs}
    # the second run never reached the fallback, and comes as rows.csv's JSON text
    other = {**row("s", "flax", True, 1.0, problem="p1"),
             "stage_costs": json.dumps({"step1": {"calls": 1, "ground_operators": 50, "translate_seconds": 0.1,
                                                  "search_seconds": 0.1}})}
    table = stage_cost_table([one, other, row("s", "pure-fd", True, 3.0, problem="p0")], ["flax"])
    lines = table.splitlines()
    assert lines[0].startswith("| Task | Config | stage | planner calls |")
    assert lines[2] == "| s | flax | step1 | 1.5 | 100 | 0.20 | 0.70 |"
    assert lines[3] == "|  |  | fallback | 0.5 | 150 | 0.15 | 0.05 |"
    assert len(lines) == 4  # pure-fd's row reports no stage costs
    assert stage_cost_table([row("s", "flax", True, 1.0)]) == ""
    from up_llmflax.errors import BenchError

    with pytest.raises(BenchError, match="stage_costs of the row s/p0/flax is not JSON"):
        stage_cost_table([{**one, "stage_costs": "{'step1': 1}"}])


def test_kill_session_returns_only_when_no_process_of_the_session_is_alive(tmp_path):
    """The worker, a child and a grandchild that ignores SIGTERM: all of them are gone (none alive,
    not even a moment later) when kill_session returns, and the killed leader is left to its parent."""
    import psutil

    from up_llmflax.bench.runner import _session_members, kill_session

    script = ("import os, signal, subprocess, sys, time\n"
              "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
              "if len(sys.argv) < 2:\n"
              "    subprocess.Popen([sys.executable, __file__, 'child'])\n"
              "    subprocess.Popen([sys.executable, __file__, 'child'])\n"
              "open(os.path.join(os.path.dirname(__file__), f'up-{os.getpid()}'), 'w').close()\n"
              "time.sleep(120)\n")
    (tmp_path / "s.py").write_text(script)
    leader = subprocess.Popen([sys.executable, str(tmp_path / "s.py")], start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while len(list(tmp_path.glob("up-*"))) < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
        members = _session_members(leader.pid)
        assert len(members) == 3 and leader.pid in members
        kill_session(leader.pid)
        def alive(pid: int) -> bool:
            try:
                return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
            except psutil.NoSuchProcess:
                return False

        assert [p for p in members if alive(p)] == [] and _session_members(leader.pid) == []
    finally:
        leader.kill()
        leader.wait()

"""GNN scorer: exact graph encoding, training lowers the loss and ranks plan objects first,
numpy inference equals the torch network, save/load round trip, domain mismatch, engine wiring."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import DATA, MAZE_DOMAIN, shared_path, up_problem, up_validate
from up_llmflax.errors import ScorerError
from scorers.gnn import GNNScorer, ModelConfig, numpy_forward
from scorers.graph import GraphSchema, encode
from scorers.training import solve_dataset, train
from up_llmflax.task import Literal, Task


def tiny_task() -> Task:
    return Task(
        "tiny", "t1", {"pos": "object", "cell": "pos", "robot": "object"},
        {"at": ("robot", "pos"), "adj": ("pos", "pos"), "free": ("pos",), "on": ()  , "put": ("robot", "pos", "pos")},
        (), {"r": "robot", "c1": "cell", "c2": "cell"}, frozenset(),
        frozenset({("at", "r", "c1"), ("adj", "c1", "c2"), ("free", "c2"), ("on",), ("put", "r", "c1", "c2")}),
        (Literal(True, ("at", "r", "c2")), Literal(True, ("free", "c1"))),
    )


def test_schema_and_exact_features_of_a_tiny_task():
    t = tiny_task()
    s = GraphSchema.from_task(t)
    assert s.types == ("cell", "pos", "robot") and s.unary == ("free",) and s.nullary == ("on",)
    assert s.channels[:2] == (("adj", 0, 1), ("adj", 1, 0)) and ("put", 0, 2) in s.channels
    assert s.node_dim == 3 + 2 * 1 + 2 + 2 * 1 and s.edge_dim == 2 * (2 + 2 + 6)
    g = encode(t, s)
    assert g.objects == ("c1", "c2", "r")
    #            cell pos robot | free free@goal | goal-obj const | on on@goal
    assert g.nodes.tolist() == [
        [1, 1, 0, 0, 1, 1, 0, 1, 0],   # c1: a cell (hence a pos), free in the goal, goal object
        [1, 1, 0, 1, 0, 1, 0, 1, 0],   # c2: free now, goal object
        [0, 0, 1, 0, 0, 1, 0, 1, 0],   # r: the robot, goal object
    ]
    edges = {(g.objects[a], g.objects[b], s.channels[int(np.argmax(f)) % len(s.channels)], int(np.argmax(f)) >= len(s.channels))
             for a, b, f in zip(g.senders, g.receivers, g.edges)}
    assert ("c1", "c2", ("adj", 0, 1), False) in edges and ("c2", "c1", ("adj", 1, 0), False) in edges
    assert ("r", "c2", ("at", 0, 1), True) in edges and ("c2", "r", ("at", 1, 0), True) in edges  # goal edge
    assert ("r", "c2", ("put", 0, 2), False) in edges and ("c2", "c1", ("put", 2, 1), False) in edges
    assert len(edges) == 2 + 2 + 6 + 2
    assert all(f.sum() == 1 for f in g.edges)


def test_encoding_works_on_all_three_domains():
    for dom, prob in [("mazenamo", "train_8x8/problem_0.pddl"), ("difficultlogistics", "dev/problem_0.pddl"),
                      ("sokomindplus", "dev_15x15/problem_0.pddl")]:
        from up_llmflax.task.from_pddl import task_from_pddl

        t = task_from_pddl(shared_path("benchmarks", dom, "domain.pddl"), shared_path("benchmarks", dom, prob))
        g = encode(t, GraphSchema.from_task(t))
        assert g.nodes.shape == (len(t.objects), GraphSchema.from_task(t).node_dim) and len(g.senders) > 0


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    files = [shared_path("benchmarks", "mazenamo", "train_8x8", f"problem_{i}.pddl") for i in range(8)]
    cache = tmp_path_factory.mktemp("gnn") / "plans.json"
    solved, _ = solve_dataset(MAZE_DOMAIN, files, time_limit=30, workers=2, cache=cache, progress=False)
    scorer, report = train(MAZE_DOMAIN, solved, epochs=25, seed=0, config=ModelConfig(hidden=32, steps=3), batch_size=1,
                           progress=False, val_fraction=0.25)
    return scorer, report, solved, cache


def test_training_lowers_the_loss_and_ranks_plan_objects_first(trained):
    scorer, report, solved, _ = trained
    assert report.epochs[-1]["train_loss"] < 0.8 * report.epochs[0]["train_loss"]
    from up_llmflax.task.from_pddl import task_from_pddl

    path, plan = solved[0]
    task = task_from_pddl(MAZE_DOMAIN, path)
    scores = scorer.score(task).values
    used = {a for step in plan for a in step[1:]}
    pos = np.mean([scores[o] for o in used])
    neg = np.mean([scores[o] for o in task.objects if o not in used])
    assert pos > neg + 0.2, (pos, neg)
    assert set(report.validation) and all(0 <= r["recall"] <= 1 for r in report.validation.values())


def test_plan_cache_makes_retraining_skip_solving(trained):
    _, _, solved, cache = trained
    store = json.loads(cache.read_text())
    assert len(store) == len(solved)
    again, seconds = solve_dataset(MAZE_DOMAIN, [p for p, _ in solved], cache=cache, progress=False)
    assert [p for _, p in again] == [p for _, p in solved] and seconds < 5


def test_numpy_inference_matches_torch_and_save_load_round_trips(trained, tmp_path):
    import torch

    from scorers.gnn import build_network, graph_tensors
    from up_llmflax.task.from_pddl import task_from_pddl

    scorer, _, solved, _ = trained
    net = build_network(scorer.schema, ModelConfig(**scorer.meta["model"]))
    net.load_state_dict({k: torch.from_numpy(v) for k, v in scorer.weights.items()})
    task = task_from_pddl(MAZE_DOMAIN, solved[1][0])
    g = encode(task, scorer.schema)
    with torch.no_grad():
        ref = torch.sigmoid(net(*graph_tensors(g))).numpy()
    assert np.allclose(numpy_forward(scorer.weights, scorer.steps, g), ref, atol=1e-5)
    scorer.save(tmp_path / "m.npz")
    back = GNNScorer.load(tmp_path / "m.npz", task.predicates_fingerprint())
    assert back.score(task).values == scorer.score(task).values
    meta = json.loads((tmp_path / "m.meta.json").read_text())
    assert meta["model_file"] == "m.npz" and meta["training"]["seed"] == 0 and meta["domain_fingerprint"]


def test_domain_mismatch_and_bad_files_are_errors(trained, tmp_path):
    scorer, *_ = trained
    scorer.save(tmp_path / "m.npz")
    with pytest.raises(ScorerError, match="trained for domain 'mazenamo'"):
        GNNScorer.load(tmp_path / "m.npz", "sha256:" + "1" * 32)
    from up_llmflax.task.from_pddl import task_from_pddl

    other = task_from_pddl(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")
    with pytest.raises(ScorerError, match="not for this problem's"):
        scorer.score(other)
    (tmp_path / "junk.npz").write_bytes(b"not a model")
    with pytest.raises(ScorerError, match="junk.npz"):
        GNNScorer.load(tmp_path / "junk.npz")
    with pytest.raises(ScorerError, match="no such GNN model file"):
        GNNScorer.load(tmp_path / "missing.npz")


def test_flax_with_gnn_solves_an_8x8_problem_through_the_engine(trained, tmp_path):
    from unified_planning.engines import PlanGenerationResultStatus as Status
    from unified_planning.shortcuts import OneshotPlanner

    scorer, *_ = trained
    scorer.save(tmp_path / "m.npz")
    p = up_problem(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "train_8x8", "problem_9.pddl"))
    with OneshotPlanner(name="llmflax", params={"config": "flax", "rules": "manual", "full_first_seconds": 0,
                                                "scorer_model": str(tmp_path / "m.npz")}) as planner:
        res = planner.solve(p, timeout=30)
    assert res.status == Status.SOLVED_SATISFICING and up_validate(p, res.plan)
    assert int(res.metrics["step1_objects"].split(",")[0]) < int(res.metrics["total_objects"])


def test_gnn_without_a_model_for_the_domain_is_a_clear_error():
    from up_llmflax.errors import ConfigError
    from up_llmflax.task.from_pddl import task_from_pddl
    from up_llmflax.planner import LLMFlaxPlanner

    t = task_from_pddl(DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl")
    with pytest.raises(ConfigError, match="no model ships for domain 'doors'"):
        LLMFlaxPlanner(scorer="gnn").scorer_for(t)
    assert LLMFlaxPlanner().scorer_for(t).name == "relaxed"  # auto: the training-free scorer, not uniform


def test_relaxed_node_features_are_the_relaxed_scorers_and_an_unknown_feature_is_an_error():
    from scorers.structural import RelaxedScorer
    from up_llmflax.task.from_pddl import task_from_pddl

    t = task_from_pddl(MAZE_DOMAIN, shared_path("benchmarks", "mazenamo", "train_8x8", "problem_0.pddl"))
    plain, rich = GraphSchema.from_task(t), GraphSchema.from_task(t, ("relaxed",))
    assert rich.node_dim == plain.node_dim + 2 and rich.base_dim == plain.node_dim
    assert "features" not in plain.to_json()  # the files of models without extra features are unchanged
    assert GraphSchema.from_json(rich.to_json()) == rich and rich.fingerprint() != plain.fingerprint()
    g0, g1 = encode(t, plain), encode(t, rich)
    assert np.array_equal(g1.nodes[:, :plain.node_dim], g0.nodes) and np.array_equal(g1.edges, g0.edges)
    relaxed = RelaxedScorer().score(t).values
    assert np.allclose(g1.nodes[:, plain.node_dim], [relaxed[o] for o in g1.objects])
    level = g1.nodes[:, plain.node_dim + 1]
    assert ((0 <= level) & (level <= 1)).all()
    order = np.argsort([relaxed[o] for o in g1.objects])
    assert (np.diff(level[order]) <= 1e-6).all()  # the level falls as the score rises
    with pytest.raises(ScorerError, match="node feature 'nope' is unknown"):
        GraphSchema.from_task(t, ("nope",))
    with pytest.raises(ScorerError, match="node feature 'nope' is unknown"):
        GraphSchema.from_json({**plain.to_json(), "features": ["nope"]})


def test_a_model_trained_with_relaxed_features_keeps_them_through_save_and_load(trained, tmp_path):
    from up_llmflax.task.from_pddl import task_from_pddl

    _, _, solved, _ = trained
    scorer, report = train(MAZE_DOMAIN, solved, epochs=3, seed=0, config=ModelConfig(hidden=16, steps=2),
                           progress=False, val_fraction=0.25, features=("relaxed",))
    assert scorer.schema.features == ("relaxed",) and scorer.meta["schema"]["features"] == ["relaxed"]
    scorer.save(tmp_path / "r.npz")
    task = task_from_pddl(MAZE_DOMAIN, solved[0][0])
    back = GNNScorer.load(tmp_path / "r.npz", task.predicates_fingerprint())
    assert back.schema == scorer.schema
    answer = back.score(task)
    assert answer.values == scorer.score(task).values and answer.info == {"features": "relaxed"}
    assert all(0.0 <= v <= 1.0 for v in answer.values.values())


def test_train_gnn_command_writes_a_model_with_features_and_names_an_unknown_feature(tmp_path, capsys):
    from up_llmflax.cli import main

    files = [shared_path("benchmarks", "mazenamo", "train_8x8", f"problem_{i}.pddl") for i in range(3)]
    out = tmp_path / "m.npz"
    assert main(["train-gnn", str(MAZE_DOMAIN), *map(str, files), "-o", str(out), "--epochs", "2", "--hidden", "8",
                 "--features", "relaxed", "-q"]) == 0
    meta = json.loads((tmp_path / "m.meta.json").read_text())
    assert meta["schema"]["features"] == ["relaxed"] and (tmp_path / "m.report.json").exists()
    assert "solved 3/3 problems" in capsys.readouterr().out
    assert main(["train-gnn", str(MAZE_DOMAIN), str(files[0]), "-o", str(tmp_path / "x.npz"), "--features", "bogus",
                 "-q"]) == 1
    assert "node feature 'bogus' is unknown" in capsys.readouterr().err and not (tmp_path / "x.plans.json").exists()


def test_auto_picks_a_shipped_model_with_relaxed_features_and_gnn_the_plain_one(tmp_path, monkeypatch):
    from up_llmflax import shipped
    from up_llmflax.planner import LLMFlaxPlanner, model_choice
    from up_llmflax.task.from_pddl import task_from_pddl

    domain, problem = DATA / "doors" / "domain.pddl", DATA / "doors" / "problem.pddl"
    t = task_from_pddl(domain, problem)
    solved, _ = solve_dataset(domain, [problem], time_limit=30, workers=1, cache=tmp_path / "p.json", progress=False)
    models = tmp_path / "shipped" / "doors" / "models"
    models.mkdir(parents=True)
    small = dict(epochs=1, config=ModelConfig(hidden=8, steps=1), progress=False, val_fraction=0.0)
    train(domain, solved, **small)[0].save(models / "a-plain.npz")
    monkeypatch.setenv("LLMFLAX_DOMAINS_PATH", str(tmp_path / "shipped"))
    assert model_choice({}, t) is None and LLMFlaxPlanner().scorer_for(t).name == "relaxed"  # no refined model
    assert model_choice({"scorer": "gnn"}, t) == models / "a-plain.npz"
    train(domain, solved, features=("relaxed",), **small)[0].save(models / "b-relaxed.npz")
    shipped._scan_models.cache_clear()  # the listing is read once per process; a model appeared
    assert model_choice({}, t) == models / "b-relaxed.npz"
    scorer = LLMFlaxPlanner().scorer_for(t)
    assert scorer.name == "gnn" and scorer.schema.features == ("relaxed",)
    assert model_choice({"scorer": "gnn"}, t) == models / "a-plain.npz"  # the paper's kind first
    assert model_choice({"scorer": "combined"}, t) == models / "a-plain.npz"
    assert model_choice({"scorer": "relaxed"}, t) is None and model_choice({"config": "pure"}, t) is None

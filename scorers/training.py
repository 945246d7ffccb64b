"""Train the GNN scorer from solved problems.

1. :func:`solve_dataset` solves each training problem with Fast Downward (a per-problem limit,
   several problems at once), caching the plans in a JSON file keyed by the content hash of the
   domain and problem, so retraining never solves again.  Failures are skipped and counted.
2. :func:`train` labels every object 1 if it appears in the plan (goal objects included), else
   0, holds out a validation share, and minimises BCE with a positive weight (Flax used 10) with
   Adam.  It reports the loss curve and, on the validation problems, the recall of plan objects
   and the share of objects kept at each threshold Step 1 uses (0.81 · 0.9^k).
"""

from __future__ import annotations

import hashlib
import json
import logging
import random
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
from tqdm import tqdm

from up_llmflax.errors import ScorerError
from up_llmflax.planners.fast_downward import FastDownward
from up_llmflax.results import Status
from up_llmflax.rules.artifact import now_iso
from up_llmflax.task.from_pddl import task_from_pddl

from .gnn import FORMAT_VERSION, GNNScorer, ModelConfig, _torch, build_network, graph_tensors
from .graph import Graph, GraphSchema, encode

log = logging.getLogger(__name__)

THRESHOLDS = tuple(round(0.81 * 0.9 ** k, 4) for k in range(8))


@dataclass
class Example:
    path: str
    graph: Graph
    labels: np.ndarray  # (N,) float32


@dataclass
class TrainReport:
    solved: int = 0
    skipped: int = 0
    solve_seconds: float = 0.0
    train_seconds: float = 0.0
    epochs: list[dict] = field(default_factory=list)
    validation: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        return {"solved": self.solved, "skipped": self.skipped, "solve_seconds": round(self.solve_seconds, 1),
                "train_seconds": round(self.train_seconds, 1), "epochs": self.epochs, "validation": self.validation}


def _key(domain_text: str, problem_text: str) -> str:
    return hashlib.sha256((domain_text + "\0" + problem_text).encode()).hexdigest()


def solve_dataset(domain: Path, problems: Sequence[Path], *, time_limit: float = 60.0, workers: int = 2,
                  cache: Path | None = None, progress: bool = True) -> tuple[list[tuple[Path, list | None]], float]:
    """``[(problem, plan or None)]`` and the seconds spent solving (cached plans cost nothing)."""
    store: dict = {}
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
    if cache is not None and cache.exists():
        try:
            store = json.loads(cache.read_text())
        except ValueError as exc:
            raise ScorerError(f"{cache}: plan cache is not valid JSON ({exc}); delete it to rebuild") from exc
    dtext = Path(domain).read_text()
    # a fork copies only the thread that forks: with several solving threads, a translator forked
    # from one while another holds a lock (logging's, the import lock) hung until the time limit,
    # so the translator then runs as a process of its own
    planner = FastDownward(fork_translator=workers <= 1)
    t0 = time.monotonic()

    def one(p: Path):
        key = _key(dtext, Path(p).read_text())
        if key in store:
            return p, store[key]["plan"], False
        task = task_from_pddl(domain, p)
        out = planner.solve(task, time_limit)
        plan = [list(s) for s in out.plan] if out.status == Status.SOLVED else None
        store[key] = {"problem": str(p), "plan": plan, "status": str(out.status), "seconds": round(out.seconds, 2)}
        return p, plan, True

    results = []
    bar = _bar(len(problems), "solving", progress)
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        for p, plan, fresh in pool.map(one, problems):
            results.append((p, plan))
            bar.update(1)
            if fresh and cache is not None and len(results) % 10 == 0:
                cache.write_text(json.dumps(store))
    bar.close()
    if cache is not None:
        cache.write_text(json.dumps(store))
    return results, time.monotonic() - t0


def _bar(total: int, desc: str, enabled: bool):
    return tqdm(total=total, desc=desc, disable=not enabled, leave=False)


def make_examples(domain: Path, solved: Sequence[tuple[Path, list | None]], schema: GraphSchema | None = None,
                  features: tuple[str, ...] = ()):
    examples, tasks = [], []
    for path, plan in solved:
        if plan is None:
            continue
        task = task_from_pddl(domain, path)
        schema = schema or GraphSchema.from_task(task, features)
        g = encode(task, schema)
        used = {a for step in plan for a in step[1:]} | task.goal_objects
        labels = np.asarray([1.0 if o in used else 0.0 for o in g.objects], dtype=np.float32)
        examples.append(Example(str(path), g, labels))
        tasks.append(task)
    if not examples:
        raise ScorerError(f"no training problem was solved: nothing to learn from ({len(solved)} tried)")
    return examples, tasks, schema


def _batch(examples: Sequence[Example]):
    torch = _torch()
    nodes, snd, rcv, edges, labels = [], [], [], [], []
    offset = 0
    for ex in examples:
        g = ex.graph
        nodes.append(g.nodes)
        snd.append(g.senders + offset)
        rcv.append(g.receivers + offset)
        edges.append(g.edges)
        labels.append(ex.labels)
        offset += len(g.objects)
    cat = np.concatenate
    return (torch.from_numpy(cat(nodes)), torch.from_numpy(cat(snd)), torch.from_numpy(cat(rcv)),
            torch.from_numpy(cat(edges)), torch.from_numpy(cat(labels)))


def threshold_row(values: np.ndarray, positive: np.ndarray) -> dict[str, tuple[float, bool, float]]:
    """One problem, per Step-1 threshold: (recall of the plan objects ``positive``, whether all of them
    are kept, the share of objects kept), for the objects' scores ``values``."""
    row = {}
    for q in THRESHOLDS:
        keep = values >= q
        row[str(q)] = (float((keep & positive).sum() / max(positive.sum(), 1)), bool(np.all(keep[positive])),
                       float(keep.mean()))
    return row


def recall_table(scorer_fn, examples: Sequence[Example]) -> dict:
    """Per Step-1 threshold: mean recall of plan objects, share of problems fully covered, share kept."""
    rows = [threshold_row(scorer_fn(ex.graph), ex.labels > 0.5) for ex in examples]
    table = {}
    for q in map(str, THRESHOLDS):
        rec, cover, kept = zip(*(r[q] for r in rows))
        table[q] = {"recall": round(float(np.mean(rec)), 4), "covered": round(float(np.mean(cover)), 4),
                    "kept": round(float(np.mean(kept)), 4)}
    return table


def train(domain: Path, solved: Sequence[tuple[Path, list | None]], *, epochs: int = 40, batch_size: int = 8,
          lr: float = 1e-3, pos_weight: float = 10.0, val_fraction: float = 0.1, seed: int = 0,
          config: ModelConfig = ModelConfig(), progress: bool = True, report: TrainReport | None = None,
          data_description: str = "", features: Sequence[str] = ()) -> tuple[GNNScorer, TrainReport]:
    """Label, split, fit and describe: the scorer and its report (see the module docstring).
    ``features`` names extra node features (:mod:`scorers.features`) the model is trained with."""
    torch = _torch()
    report = report or TrainReport()
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    examples, tasks, schema = make_examples(domain, solved, features=tuple(features))
    order = list(range(len(examples)))
    random.Random(seed).shuffle(order)
    n_val = max(1, int(round(val_fraction * len(examples)))) if len(examples) > 1 else 0
    val = [examples[i] for i in order[:n_val]]
    tr = [examples[i] for i in order[n_val:]] or val
    net = build_network(schema, config)
    _fit(net, tr, val, epochs=epochs, batch_size=batch_size, lr=lr, pos_weight=pos_weight, seed=seed,
         progress=progress, report=report)

    def predict(g: Graph):
        with torch.no_grad():
            return torch.sigmoid(net(*graph_tensors(g))).numpy()

    report.validation = recall_table(predict, val) if val else {}
    task = tasks[0]
    meta = {
        "domain_name": task.domain_name, "domain_fingerprint": task.predicates_fingerprint(),
        "schema": schema.to_json(), "model": config.to_json(), "format_version": FORMAT_VERSION,
        "training": {"data": data_description, "problems_solved": report.solved or len(examples),
                     "problems_skipped": report.skipped, "train_problems": len(tr), "val_problems": len(val),
                     "val_problem_files": [Path(e.path).name for e in val], "seed": seed, "epochs": epochs,
                     "batch_size": batch_size, "lr": lr, "pos_weight": pos_weight,
                     "final_train_loss": report.epochs[-1]["train_loss"],
                     "final_val_loss": report.epochs[-1]["val_loss"], "validation": report.validation,
                     "train_seconds": round(report.train_seconds, 1), "created": now_iso()},
    }
    net.eval()
    return GNNScorer.from_network(net, schema, meta), report


def _fit(net, tr: list[Example], val: list[Example], *, epochs: int, batch_size: int, lr: float, pos_weight: float,
         seed: int, progress: bool, report: TrainReport) -> None:
    """Adam on BCE with a positive weight; the loss curve goes into ``report``."""
    torch = _torch()
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    loss_fn = torch.nn.BCEWithLogitsLoss(pos_weight=torch.tensor(pos_weight))
    t0 = time.monotonic()
    bar = _bar(epochs, "training", progress)
    rng = random.Random(seed + 1)
    for epoch in range(epochs):
        net.train()
        rng.shuffle(tr)
        losses = []
        for b in range(0, len(tr), batch_size):
            nodes, snd, rcv, edges, labels = _batch(tr[b:b + batch_size])
            opt.zero_grad()
            loss = loss_fn(net(nodes, snd, rcv, edges), labels)
            loss.backward()
            opt.step()
            losses.append(loss.item())
        net.eval()
        with torch.no_grad():
            vl = float(loss_fn(net(*_batch(val)[:4]), _batch(val)[4])) if val else float("nan")
        report.epochs.append({"epoch": epoch + 1, "train_loss": round(float(np.mean(losses)), 5),
                              "val_loss": round(vl, 5)})
        bar.update(1)
    bar.close()
    report.train_seconds = time.monotonic() - t0


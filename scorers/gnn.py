"""GNN object scorer: an encode-process-decode message-passing network (torch, lazy import).

The network, written from the PLOI / Flax description:

* encode: node MLP (node features -> H), edge MLP (edge features -> H);
* process: K rounds; each edge computes a message MLP([h_sender, h_receiver, e]); a node sums
  its incoming messages and updates h <- h + MLP([h, sum]); edges update e <- e + message;
* decode: node MLP (H -> 1), sigmoid: the probability that the object appears in a plan.

Training uses torch; inference runs the same network in numpy (:func:`numpy_forward`), so
planning never imports torch (0.9 s and ~200 MB).  A model file is an ``.npz`` of the weights
plus a JSON header with the graph schema and the domain's predicate fingerprint; loading it for
another domain is a :class:`ScorerError`.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from up_llmflax.errors import ScorerError

from .base import Scorer, Scores
from .graph import Graph, GraphSchema, encode

log = logging.getLogger(__name__)

FORMAT = "llmflax-gnn"
FORMAT_VERSION = 1


def _torch():
    try:
        import torch
    except ImportError as exc:
        raise ScorerError("training a GNN needs torch (planning does not): pip install torch==2.13.0 (the CPU "
                          "build), then pip install 'up-llmflax[train]'") from exc
    return torch


@dataclass(frozen=True)
class ModelConfig:
    hidden: int = 64
    steps: int = 3

    def to_json(self) -> dict:
        return {"hidden": self.hidden, "steps": self.steps}


def build_network(schema: GraphSchema, config: ModelConfig):
    torch = _torch()
    nn = torch.nn

    def mlp(i, o, last_act=True):
        layers = [nn.Linear(i, o), nn.ReLU(), nn.Linear(o, o)]
        if last_act:
            layers.append(nn.ReLU())
        return nn.Sequential(*layers)

    class EncodeProcessDecode(nn.Module):
        def __init__(self):
            super().__init__()
            h = config.hidden
            self.node_enc = mlp(schema.node_dim, h)
            self.edge_enc = mlp(max(schema.edge_dim, 1), h)
            self.message = nn.ModuleList([mlp(3 * h, h) for _ in range(config.steps)])
            self.update = nn.ModuleList([mlp(2 * h, h) for _ in range(config.steps)])
            self.decode = nn.Sequential(nn.Linear(h, h), nn.ReLU(), nn.Linear(h, 1))

        def forward(self, nodes, senders, receivers, edges):
            h = self.node_enc(nodes)
            if edges.shape[1] == 0:
                edges = torch.zeros((edges.shape[0], 1), dtype=nodes.dtype)
            e = self.edge_enc(edges)
            for msg_fn, upd_fn in zip(self.message, self.update):
                m = msg_fn(torch.cat([h[senders], h[receivers], e], dim=1))
                agg = torch.zeros_like(h).index_add_(0, receivers, m)
                h = h + upd_fn(torch.cat([h, agg], dim=1))
                e = e + m
            return self.decode(h).squeeze(-1)  # logits

    return EncodeProcessDecode()


def graph_tensors(g: Graph):
    torch = _torch()
    return (torch.from_numpy(g.nodes), torch.from_numpy(g.senders), torch.from_numpy(g.receivers),
            torch.from_numpy(g.edges))


def _mlp(w: Mapping[str, np.ndarray], prefix: str, x: np.ndarray, last_act: bool = True) -> np.ndarray:
    x = np.maximum(x @ w[f"{prefix}.0.weight"].T + w[f"{prefix}.0.bias"], 0.0)
    x = x @ w[f"{prefix}.2.weight"].T + w[f"{prefix}.2.bias"]
    return np.maximum(x, 0.0) if last_act else x


def numpy_forward(w: Mapping[str, np.ndarray], steps: int, g: Graph) -> np.ndarray:
    """The network's forward pass in numpy (inference needs no torch): object probabilities."""
    h = _mlp(w, "node_enc", g.nodes)
    edges = g.edges if g.edges.shape[1] else np.zeros((len(g.senders), 1), dtype=np.float32)
    e = _mlp(w, "edge_enc", edges)
    for k in range(steps):
        m = _mlp(w, f"message.{k}", np.concatenate([h[g.senders], h[g.receivers], e], axis=1))
        agg = np.zeros_like(h)
        np.add.at(agg, g.receivers, m)
        h = h + _mlp(w, f"update.{k}", np.concatenate([h, agg], axis=1))
        e = e + m
    logits = _mlp(w, "decode", h, last_act=False)[:, 0]
    return 1.0 / (1.0 + np.exp(-logits))


class GNNScorer(Scorer):
    """Scores objects with a trained model (numpy inference)."""

    name = "gnn"

    def __init__(self, weights: Mapping[str, np.ndarray], schema: GraphSchema, meta: Mapping[str, Any],
                 path: Path | None = None, cache_size: int = 32):
        super().__init__(cache_size)
        self.weights = {k: np.asarray(v, dtype=np.float32) for k, v in weights.items()}
        self.schema, self.meta, self.path = schema, dict(meta), path
        self.steps = int(self.meta["model"]["steps"])

    @classmethod
    def from_network(cls, network, schema: GraphSchema, meta: Mapping[str, Any]) -> "GNNScorer":
        return cls({k: v.detach().cpu().numpy() for k, v in network.state_dict().items()}, schema, meta)

    # -------------------------------------------------------------- persistence
    @classmethod
    def load(cls, path: str | Path, fingerprint: str | None = None, cache_size: int = 32) -> "GNNScorer":
        """Read a model file (``.npz``: weights plus a JSON header); check the domain fingerprint."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except FileNotFoundError:
            raise ScorerError(f"{path}: no such GNN model file") from None
        except (OSError, ValueError, EOFError) as exc:
            # numpy's own message suggests loading with allow_pickle, which a model file never needs
            raise ScorerError(f"{path}: not a GNN model file: not a numpy .npz archive of weights (a file "
                              "written by 'llmflax train-gnn' is)") from exc
        try:
            header = json.loads(bytes(arrays.pop("__header__")).decode())
        except (KeyError, ValueError) as exc:
            raise ScorerError(f"{path}: not an llmflax GNN model (no header)") from exc
        if header.get("format") != FORMAT:
            raise ScorerError(f"{path}: not an llmflax GNN model (field 'format' is {header.get('format')!r})")
        if header.get("format_version") != FORMAT_VERSION:
            raise ScorerError(f"{path}: format_version {header.get('format_version')} is not supported "
                              f"(expected {FORMAT_VERSION})")
        meta = header["meta"]
        if fingerprint is not None and meta["domain_fingerprint"] != fingerprint:
            raise ScorerError(f"{path}: the model was trained for domain '{meta.get('domain_name')}' with predicates "
                              f"{meta['domain_fingerprint']}, but this problem's domain gives {fingerprint}")
        return cls(arrays, GraphSchema.from_json(meta["schema"]), meta, path, cache_size)

    def save(self, path: str | Path) -> None:
        """Write the model and, beside it, ``<name>.meta.json`` (how shipped models are found)."""
        path = Path(path)
        header = json.dumps({"format": FORMAT, "format_version": FORMAT_VERSION, "meta": self.meta})
        with open(path, "wb") as f:  # a file object keeps numpy from appending ".npz"
            np.savez(f, __header__=np.frombuffer(header.encode(), dtype=np.uint8), **self.weights)
        meta_path = path.with_name(path.stem + ".meta.json")
        meta_path.write_text(json.dumps({**self.meta, "model_file": path.name}, indent=1) + "\n")

    # -------------------------------------------------------------- scoring
    def _score(self, task, time_limit: float | None) -> Scores:
        fp = task.predicates_fingerprint()
        if self.meta.get("domain_fingerprint") != fp:
            raise ScorerError(f"{self.path or 'model'}: trained for domain '{self.meta.get('domain_name')}' "
                              f"({self.meta.get('domain_fingerprint')}), not for this problem's ({fp})")
        g = encode(task, self.schema, time_limit)
        probs = numpy_forward(self.weights, self.steps, g)
        info = {"features": "+".join(self.schema.features)} if self.schema.features else {}
        return Scores({o: float(p) for o, p in zip(g.objects, probs)}, info)


def load_scorer(model: str | Path | None = None, fingerprint: str | None = None, cache_size: int = 32) -> GNNScorer:
    """The ``gnn`` entry of the scorer registry: a model file, checked against the domain's fingerprint."""
    if model is None:
        raise ScorerError("the gnn scorer needs a model file: scorer_model=PATH (or a model shipped for the domain)")
    return GNNScorer.load(model, fingerprint, cache_size)

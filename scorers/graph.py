"""Domain-generic graph encoding of a task for the GNN scorer (no torch needed here).

One node per object.  Node features, in this order:

* the object's type and all its ancestors (multi-hot over the domain's types, root excluded);
* the unary facts it is in, in the initial state (multi-hot over the unary predicates);
* the unary goal literals it is in (same width);
* two flags: it is named by the goal, it is a domain constant;
* the extra features the schema names (:mod:`scorers.features`, e.g. ``relaxed``), if any.

Edges, for every fact of arity n ≥ 2 and every ordered pair of argument positions (i, j), i ≠ j,
from argument i to argument j, with a one-hot feature for the channel (predicate, i, j); binary
facts thus give an edge in each direction.  Goal literals of arity ≥ 2 use a second, parallel
set of channels.  Ternary and wider facts become a clique of such directed edges, each channel
remembering which positions it links.  Nullary facts become graph-level features appended to
every node (one for "true initially", one for "in the goal").

The layout (:class:`GraphSchema`) depends only on the domain (types and predicates, sorted by
name), so a model trained on one problem applies to every problem of the domain.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from itertools import permutations

import numpy as np

from up_llmflax.task import ROOT_TYPE as ROOT
from up_llmflax.task import type_ancestors

from .features import feature_width, node_features


@dataclass(frozen=True)
class GraphSchema:
    types: tuple[str, ...]
    unary: tuple[str, ...]
    nullary: tuple[str, ...]
    channels: tuple[tuple[str, int, int], ...]  # (predicate, i, j)
    features: tuple[str, ...] = ()  # extra node features (scorers.features), appended in this order

    @classmethod
    def from_task(cls, task, features: tuple[str, ...] = ()) -> "GraphSchema":
        preds = sorted(task.predicates.items())
        feature_width(features)  # an unknown name is an error here, not at the first encoding
        return cls(
            types=tuple(sorted(t for t in task.types if t != ROOT)),
            unary=tuple(p for p, a in preds if len(a) == 1),
            nullary=tuple(p for p, a in preds if len(a) == 0),
            channels=tuple((p, i, j) for p, a in preds if len(a) >= 2
                           for i, j in permutations(range(len(a)), 2)),
            features=tuple(features),
        )

    @property
    def base_dim(self) -> int:
        return len(self.types) + 2 * len(self.unary) + 2 + 2 * len(self.nullary)

    @property
    def node_dim(self) -> int:
        return self.base_dim + feature_width(self.features)

    @property
    def edge_dim(self) -> int:
        return 2 * len(self.channels)

    def to_json(self) -> dict:
        d = {"types": list(self.types), "unary": list(self.unary), "nullary": list(self.nullary),
             "channels": [list(c) for c in self.channels]}
        if self.features:  # absent for models without extra features (their files predate them)
            d["features"] = list(self.features)
        return d

    @classmethod
    def from_json(cls, d: dict) -> "GraphSchema":
        features = tuple(d.get("features", ()))
        feature_width(features)
        return cls(tuple(d["types"]), tuple(d["unary"]), tuple(d["nullary"]),
                   tuple(tuple(c) for c in d["channels"]), features)

    def fingerprint(self) -> str:
        return "sha256:" + hashlib.sha256(json.dumps(self.to_json(), sort_keys=True).encode()).hexdigest()[:32]


@dataclass(frozen=True)
class Graph:
    objects: tuple[str, ...]
    nodes: np.ndarray        # (N, node_dim) float32
    senders: np.ndarray      # (E,) int64
    receivers: np.ndarray    # (E,) int64
    edges: np.ndarray        # (E, edge_dim) float32


def encode(task, schema: GraphSchema, time_limit: float | None = None) -> Graph:
    """The graph of ``task`` under ``schema`` (facts of predicates unknown to it are ignored);
    ``time_limit`` bounds the extra features' computation (the relaxed scorer's exploration)."""
    objects = tuple(sorted(task.objects))
    index = {o: i for i, o in enumerate(objects)}
    t_idx = {t: i for i, t in enumerate(schema.types)}
    u_idx = {p: i for i, p in enumerate(schema.unary)}
    z_idx = {p: i for i, p in enumerate(schema.nullary)}
    c_idx = {c: i for i, c in enumerate(schema.channels)}
    nt, nu, nz, nc = len(schema.types), len(schema.unary), len(schema.nullary), len(schema.channels)

    nodes = np.zeros((len(objects), schema.node_dim), dtype=np.float32)
    for o, i in index.items():
        for t in type_ancestors(task.objects[o], task.types):
            if t in t_idx:
                nodes[i, t_idx[t]] = 1.0
    glob = np.zeros(2 * nz, dtype=np.float32)
    senders, receivers, edge_ch = [], [], []

    def add_fact(fact, goal: bool):
        pred, args = fact[0], fact[1:]
        if len(args) == 0:
            if pred in z_idx:
                glob[z_idx[pred] + (nz if goal else 0)] = 1.0
        elif len(args) == 1:
            if pred in u_idx and args[0] in index:
                nodes[index[args[0]], nt + u_idx[pred] + (nu if goal else 0)] = 1.0
        else:
            for i, j in permutations(range(len(args)), 2):
                ch = c_idx.get((pred, i, j))
                if ch is not None and args[i] in index and args[j] in index:
                    senders.append(index[args[i]])
                    receivers.append(index[args[j]])
                    edge_ch.append(ch + (nc if goal else 0))

    for fact in task.sorted_init():
        add_fact(fact, False)
    for lit in task.goal:
        if lit.positive:
            add_fact(lit.fact, True)
    flag = nt + 2 * nu
    for o in task.goal_objects:
        if o in index:
            nodes[index[o], flag] = 1.0
    for o in task.constants:
        if o in index:
            nodes[index[o], flag + 1] = 1.0
    nodes[:, flag + 2:schema.base_dim] = glob
    if schema.features:
        nodes[:, schema.base_dim:] = node_features(task, objects, schema.features, time_limit)
    edges = np.zeros((len(edge_ch), schema.edge_dim), dtype=np.float32)
    if edge_ch:
        edges[np.arange(len(edge_ch)), np.asarray(edge_ch)] = 1.0
    return Graph(objects, nodes, np.asarray(senders, dtype=np.int64), np.asarray(receivers, dtype=np.int64), edges)

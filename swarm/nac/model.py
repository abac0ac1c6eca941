"""The NAC network in torch + PyG, for training, and its export to numpy (paper section III.C).

Two branches read the same `NacGraph` and share two heterogeneous GATv2 middle layers:

- HGAN-K: vertices enter as their type one-hot (robots with their regret and degree,
  `swarm.nac.graph.ROBOT_K`), edges carry the marginal vectors; the robots' embeddings
  give each robot's k (a real number, cut into 1..3 at the model's thresholds by the
  caller).
- HGAN-Init: vertices enter as their stacked marginals, edges carry zeros; each edge's
  score comes from its two end embeddings and its marginal vector, each robot's idle score
  from its own embedding.

A middle layer is ``h = h + elu(conv(h))``, the residual keeping the encoding of a vertex
that has no edge (PyG aggregates nothing into it). Only training code imports this module:
agents run the exported parameters with `swarm.nac.infer`, which is numpy only.

Exported parameter names (`export_npz`; all float32, Linear weights as (out, in)):

- ``{enc}.weight``, ``{enc}.bias`` for the encoders ``k_robot``, ``k_task``,
  ``init_robot``, ``init_task`` and the idle head ``idle``;
- ``{head}.hidden.weight|bias``, ``{head}.out.weight|bias`` for the heads ``k_head`` and
  ``edge_head``;
- ``layer{l}.{rel}.lin_l.weight|bias`` (source vertices), ``.lin_r.weight|bias``
  (destination vertices), ``.lin_edge.weight`` (no bias), ``.att`` (heads, H / heads) and
  ``.bias`` (H), for layer l = 0, 1 and relation rel = ``can`` (robot -> task) or
  ``rev_can`` (task -> robot);
- ``meta_json``: a JSON string ``{"format": FORMAT, "architecture": {...}, "meta": {...}}``.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor
from torch_geometric.data import HeteroData
from torch_geometric.nn import GATv2Conv, HeteroConv

from swarm.nac.graph import EDGE_DIM, INIT_DIM, ROBOT_K, ROBOT_TYPES, TASK_KINDS, NacGraph
from swarm.nac.infer import FORMAT

LAYERS = 2
CAN = ("robot", "can", "task")
REV_CAN = ("task", "rev_can", "robot")
RELATIONS = {"can": CAN, "rev_can": REV_CAN}


def to_heterodata(graph: NacGraph) -> HeteroData:
    """The graph as PyG data: ``x_k`` / ``x_init`` on both vertex types, both edge
    directions with the same ``edge_attr`` (in `graph`'s edge order)."""
    data = HeteroData()
    data["robot"].num_nodes = graph.n_robots
    data["robot"].x_k = torch.from_numpy(graph.robot_k_input())
    data["robot"].x_init = torch.as_tensor(graph.robot_init, dtype=torch.float32)
    data["task"].num_nodes = graph.n_tasks
    data["task"].x_k = torch.from_numpy(graph.task_onehot())
    data["task"].x_init = torch.as_tensor(graph.task_init, dtype=torch.float32)
    edges = torch.stack([torch.as_tensor(graph.edge_robot, dtype=torch.long),
                         torch.as_tensor(graph.edge_task, dtype=torch.long)])
    attr = torch.as_tensor(graph.edge_attr, dtype=torch.float32).reshape(-1, EDGE_DIM)
    data[CAN].edge_index = edges
    data[CAN].edge_attr = attr
    data[REV_CAN].edge_index = edges.flip(0)
    data[REV_CAN].edge_attr = attr
    return data


class NacNet(torch.nn.Module):
    """HGAN-K and HGAN-Init over two shared HeteroConv(GATv2) layers of width `hidden`."""

    def __init__(self, hidden: int = 32, heads: int = 2, edge_dim: int = EDGE_DIM,
                 seed: int = 0) -> None:
        super().__init__()
        if hidden % heads:
            raise ValueError(f"hidden ({hidden}) must be a multiple of heads ({heads})")
        self.hidden, self.heads, self.edge_dim = hidden, heads, edge_dim
        lin = torch.nn.Linear
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.k_robot = lin(len(ROBOT_TYPES) + len(ROBOT_K), hidden)
            self.k_task = lin(len(TASK_KINDS), hidden)
            self.init_robot = lin(INIT_DIM, hidden)
            self.init_task = lin(INIT_DIM, hidden)
            self.layers = torch.nn.ModuleList(
                HeteroConv({rel: GATv2Conv((hidden, hidden), hidden // heads, heads=heads,
                                           edge_dim=edge_dim, add_self_loops=False)
                            for rel in (CAN, REV_CAN)}, aggr="sum")
                for _ in range(LAYERS))
            self.k_head = torch.nn.Sequential(lin(hidden, hidden), torch.nn.ReLU(),
                                              lin(hidden, 1))
            self.edge_head = torch.nn.Sequential(lin(2 * hidden + edge_dim, hidden),
                                                 torch.nn.ReLU(), lin(hidden, 1))
            self.idle = lin(hidden, 1)

    def forward(self, batch: HeteroData) -> tuple[Tensor, Tensor, Tensor]:
        """(k (R,), edge_score (E,), idle_score (R,)) over the batch's robots and edges."""
        robot, task, can = batch["robot"], batch["task"], batch[CAN]
        edges = {CAN: can.edge_index, REV_CAN: batch[REV_CAN].edge_index}
        attr = {CAN: can.edge_attr, REV_CAN: batch[REV_CAN].edge_attr}
        h_k = self._middle({"robot": self.k_robot(robot.x_k), "task": self.k_task(task.x_k)},
                           edges, attr)
        zeros = {rel: torch.zeros_like(a) for rel, a in attr.items()}
        h_init = self._middle({"robot": self.init_robot(robot.x_init),
                               "task": self.init_task(task.x_init)}, edges, zeros)
        er, et = can.edge_index
        pair = torch.cat([h_init["robot"][er], h_init["task"][et], can.edge_attr], dim=-1)
        return (self.k_head(h_k["robot"]).squeeze(-1), self.edge_head(pair).squeeze(-1),
                self.idle(h_init["robot"]).squeeze(-1))

    def _middle(self, h: dict[str, Tensor], edges: dict[tuple[str, str, str], Tensor],
                attr: dict[tuple[str, str, str], Tensor]) -> dict[str, Tensor]:
        for layer in self.layers:
            out = layer(h, edges, edge_attr_dict=attr)
            h = {t: x + torch.nn.functional.elu(out[t]) for t, x in h.items()}
        return h


def exported_parameters(net: NacNet) -> dict[str, Tensor]:
    """Every parameter of `net` under its exported name (module docstring)."""
    named: dict[str, Tensor] = {}
    for enc in ("k_robot", "k_task", "init_robot", "init_task", "idle"):
        _linear(named, enc, getattr(net, enc))
    for head in ("k_head", "edge_head"):
        hidden, _, out = getattr(net, head)
        _linear(named, f"{head}.hidden", hidden)
        _linear(named, f"{head}.out", out)
    for i, layer in enumerate(net.layers):
        convs: Any = layer.convs
        for rel, key in RELATIONS.items():
            conv, name = convs[key], f"layer{i}.{rel}"
            _linear(named, f"{name}.lin_l", conv.lin_l)
            _linear(named, f"{name}.lin_r", conv.lin_r)
            named[f"{name}.lin_edge.weight"] = conv.lin_edge.weight
            named[f"{name}.att"] = conv.att.reshape(net.heads, -1)
            named[f"{name}.bias"] = conv.bias
    if len(named) != len(list(net.parameters())):
        raise RuntimeError("NacNet has a parameter the export does not name")
    return named


def to_numpy(net: NacNet) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    """(parameters as float32 arrays under their exported names, architecture): what
    `export_npz` writes and `swarm.nac.infer.NacModel` runs."""
    arrays = {k: v.detach().cpu().numpy().astype(np.float32)
              for k, v in exported_parameters(net).items()}
    architecture = {"hidden": net.hidden, "heads": net.heads, "edge_dim": net.edge_dim,
                    "layers": len(net.layers)}
    return arrays, architecture


def export_npz(net: NacNet, path: str | Path, meta: dict[str, Any]) -> None:
    """Write `net`'s parameters (float32) and `meta` (JSON-able) to a compressed .npz."""
    params, architecture = to_numpy(net)
    arrays: dict[str, Any] = dict(params)
    doc = {"format": FORMAT, "architecture": architecture, "meta": meta}
    np.savez_compressed(path, meta_json=np.array(json.dumps(doc)), **arrays)


def _linear(named: dict[str, Tensor], name: str, lin: torch.nn.Linear) -> None:
    named[f"{name}.weight"] = lin.weight
    named[f"{name}.bias"] = lin.bias


__all__ = ["LAYERS", "NacNet", "export_npz", "exported_parameters", "to_heterodata",
           "to_numpy"]

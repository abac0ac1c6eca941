"""NAC inference in numpy: the exported network run on one `NacGraph`, by the agents.

Agents must not pay for torch (docs/conventions.md, rules 2 and 7), so this module reproduces
`swarm.nac.model.NacNet.forward` from the arrays `swarm.nac.model.export_npz` writes (their
names are listed in that module's docstring), with PyG's GATv2Conv semantics: per head,
``score = att . leaky_relu(lin_l(x_src) + lin_r(x_dst) + lin_edge(e), 0.2)``, softmax over
the edges into each destination vertex, sum of ``alpha * lin_l(x_src)``, heads
concatenated, bias added; a vertex with no incoming edge aggregates zero. Edge-level work
is vectorised: the edges are sorted once by destination (`Segments`), and the softmax and
the sums over each vertex's incoming edges are ``reduceat`` over those runs.
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from swarm import numerics as nm
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.nac.graph import NacGraph, team_graph

FORMAT = "nac-npz/1"
K_MIN, K_MAX = 1, 3  # the k a robot may be given
NEGATIVE_SLOPE = 0.2  # GATv2Conv's leaky_relu
SOFTMAX_EPS = 1e-16  # torch_geometric.utils.softmax adds it to the denominator


class NacModel:
    """The exported NAC network: `forward` gives the raw outputs, `predict` the decisions."""

    def __init__(self, params: dict[str, np.ndarray], architecture: dict[str, int],
                 meta: dict[str, Any]) -> None:
        # float64 with swarm.numerics' fixed-order products: the same bits on every processor
        self.params = {k: np.asarray(v, dtype=np.float64) for k, v in params.items()}
        self.heads = int(architecture["heads"])
        self.layers = int(architecture["layers"])
        self.architecture = architecture
        self.meta = meta

    @classmethod
    def load(cls, path: str | Path) -> NacModel:
        """Read a .npz written by `swarm.nac.model.export_npz`; ValueError (one line) for a
        file that is not one (OSError if it cannot be read)."""
        try:
            with np.load(path, allow_pickle=False) as f:
                arrays = {k: f[k] for k in f.files}
            doc = json.loads(str(arrays.pop("meta_json")))
            if not isinstance(doc, dict) or doc.get("format") != FORMAT:
                raise ValueError(f"format {doc.get('format') if isinstance(doc, dict) else doc!r}")
            model = cls(arrays, doc["architecture"], doc["meta"])
        except FileNotFoundError:
            raise
        except (ValueError, KeyError, TypeError, zipfile.BadZipFile, EOFError) as e:
            raise ValueError(f"{path} is not a {FORMAT} model file ({type(e).__name__}: "
                             f"{e})") from None
        missing = [n for n in _required(model.layers) if n not in model.params]
        if missing:
            raise ValueError(f"{path} is not a {FORMAT} model file (no {missing[0]})")
        return model

    def forward(self, graph: NacGraph, into: tuple[Segments, Segments] | None = None,
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(k (R,), edge_score (E,), idle_score (R,)), float64 (the torch network's within
        float32 rounding): both branches. `into`: the graph's edges grouped by robot, then
        by task (`segments`), if the caller has them."""
        into = segments(graph) if into is None else into
        return (self.k_output(graph, into), *self.init_outputs(graph, into))

    def k_output(self, graph: NacGraph, into: tuple[Segments, Segments]) -> np.ndarray:
        """HGAN-K alone: each robot's real k (R,), before the thresholds cut it."""
        p = self.params
        er, et, attr = _edges(graph)
        # a model trained before HGAN-K's robot features (`ROBOT_K`) reads the one-hot alone
        x_k = graph.robot_k_input()[:, :p["k_robot.weight"].shape[1]]
        k_robot, _ = self._middle(_linear(p, "k_robot", x_k),
                                  _linear(p, "k_task", graph.task_onehot()), er, et, attr, into)
        return _mlp(p, "k_head", k_robot)[:, 0]

    def init_outputs(self, graph: NacGraph, into: tuple[Segments, Segments],
                     ) -> tuple[np.ndarray, np.ndarray]:
        """HGAN-Init alone: (edge_score (E,), idle_score (R,)), what nu_0 is chosen from."""
        p = self.params
        er, et, attr = _edges(graph)
        init_robot, init_task = self._middle(_linear(p, "init_robot", graph.robot_init),
                                             _linear(p, "init_task", graph.task_init),
                                             er, et, None, into)
        # the edge head's first layer on [robot, task, attributes] of each edge: the robot
        # columns' sums are made once per robot, then each edge goes on from its robot's
        # (the same bits as over the concatenation, for a third of the products)
        w = p["edge_head.hidden.weight"].T
        width = init_robot.shape[1]
        hidden = nm.matmul(np.concatenate([init_task[et], attr], axis=1), w[width:],
                           nm.matmul(init_robot, w[:width])[er])
        hidden = np.maximum(hidden + p["edge_head.hidden.bias"], 0.0)
        return _linear(p, "edge_head.out", hidden)[:, 0], _linear(p, "idle", init_robot)[:, 0]

    @property
    def k_thresholds(self) -> tuple[float, float] | None:
        """(t2, t3): k is 2 from t2 on and 3 from t3 on; chosen at training on the cost
        of the solves they lead to (docs/nac.md). None (models without them): rounding."""
        t = self.meta.get("k_thresholds") if isinstance(self.meta, dict) else None
        return (float(t[0]), float(t[1])) if t is not None else None

    def k_levels(self, k: np.ndarray,
                 thresholds: tuple[float, float] | None = None) -> np.ndarray:
        """The head's real k -> each robot's k in K_MIN..K_MAX, at `thresholds` (default
        the model's own)."""
        t = self.k_thresholds if thresholds is None else thresholds
        if t is None:
            return np.clip(np.rint(k), K_MIN, K_MAX).astype(np.int64)
        return (K_MIN + (k >= t[0]) + (k >= t[1])).astype(np.int64)

    def predict(self, graph: NacGraph,
                outputs: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                ) -> tuple[np.ndarray, np.ndarray]:
        """(k (R,) in {1, 2, 3}, choice (R,)): each robot's k and `choose`'s task vertex.
        `outputs`: `forward(graph)` if the caller has it already."""
        into = segments(graph)
        k, score, idle = self.forward(graph, into) if outputs is None else outputs
        return self.k_levels(k), choose(graph, score, idle, into)

    def _middle(self, h_robot: np.ndarray, h_task: np.ndarray, er: np.ndarray,
                et: np.ndarray, attr: np.ndarray | None, into: tuple[Segments, Segments],
                ) -> tuple[np.ndarray, np.ndarray]:
        """The shared layers: ``h = h + elu(conv(h))`` on both vertex types; `into`: the
        edges grouped by robot, then by task; `attr` None for zero edge attributes."""
        for i in range(self.layers):
            to_task = _gatv2(self.params, f"layer{i}.can", self.heads, h_robot, h_task,
                             er, et, attr, into[1])
            to_robot = _gatv2(self.params, f"layer{i}.rev_can", self.heads, h_task, h_robot,
                              et, er, attr, into[0])
            act = _elu(np.concatenate([to_robot, to_task]))  # elementwise: one call for both
            h_robot, h_task = h_robot + act[:len(h_robot)], h_task + act[len(h_robot):]
        return h_robot, h_task


class Segments:
    """The edges grouped by destination vertex: `order` sorts them (stably) so that each
    vertex's incoming edges form one run, `starts` are the runs' first positions and
    `present` their vertices (those with an incoming edge)."""

    def __init__(self, dst: np.ndarray, n: int) -> None:
        self.n = n
        self.order = np.argsort(dst, kind="stable")
        ranked = dst[self.order]
        self.starts = np.flatnonzero(np.r_[True, ranked[1:] != ranked[:-1]]) if len(dst) \
            else np.zeros(0, dtype=np.intp)
        self.present = ranked[self.starts]
        self.dst = dst

    def reduce(self, ufunc: np.ufunc, x: np.ndarray, empty: float) -> np.ndarray:
        """(n, ...) `ufunc` over each vertex's incoming edges of `x` (E, ...); `empty` for a
        vertex with none."""
        out = np.full((self.n,) + x.shape[1:], empty, dtype=x.dtype)
        if len(self.starts):
            out[self.present] = ufunc.reduceat(x[self.order], self.starts, axis=0)
        return out


def segments(graph: NacGraph) -> tuple[Segments, Segments]:
    """The graph's edges grouped by robot vertex, then by task vertex."""
    return (Segments(graph.edge_robot.astype(np.intp, copy=False), graph.n_robots),
            Segments(graph.edge_task.astype(np.intp, copy=False), graph.n_tasks))


def choose(graph: NacGraph, score: np.ndarray, idle: np.ndarray,
           into: tuple[Segments, Segments]) -> np.ndarray:
    """(R,) the task vertex of each robot's best-scored edge (ties to the lowest task
    vertex), or -1 where its idle score is strictly higher than every edge's (or it has no
    edge)."""
    er = graph.edge_robot.astype(np.intp, copy=False)
    et = graph.edge_task.astype(np.int64, copy=False)
    by_robot = into[0]
    best = by_robot.reduce(np.maximum, score, -np.inf)
    first = by_robot.reduce(np.minimum, np.where(score == best[er], et, graph.n_tasks),
                            graph.n_tasks)
    return np.where((first < graph.n_tasks) & (best >= idle), first, -1)


def _edges(graph: NacGraph) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(robot vertex, task vertex, attributes (E, EDGE_DIM) float64) of every edge."""
    return (graph.edge_robot.astype(np.intp, copy=False),
            graph.edge_task.astype(np.intp, copy=False),
            np.asarray(graph.edge_attr, dtype=np.float64))


def _gatv2(p: dict[str, np.ndarray], name: str, heads: int, x_src: np.ndarray,
           x_dst: np.ndarray, src: np.ndarray, dst: np.ndarray,
           attr: np.ndarray | None, into: Segments) -> np.ndarray:
    """GATv2Conv(add_self_loops=False, concat=True) from the `src` to the `dst` vertices;
    `into` groups the edges by `dst`; `attr` None for zero edge attributes (lin_edge has no
    bias, so they add nothing)."""
    n_dst = len(x_dst)
    x_l = _linear(p, f"{name}.lin_l", x_src).reshape(len(x_src), heads, -1)
    x_r = _linear(p, f"{name}.lin_r", x_dst).reshape(n_dst, heads, -1)
    msg = x_l[src]
    z = msg + x_r[dst]
    if attr is not None:
        z += nm.matmul(attr, p[f"{name}.lin_edge.weight"].T).reshape(msg.shape)
    z = np.where(z > 0, z, NEGATIVE_SLOPE * z)
    alpha = _segment_softmax((z * p[f"{name}.att"]).sum(axis=-1), into)
    out = into.reduce(np.add, msg * alpha[..., None], 0.0)
    return out.reshape(n_dst, -1) + p[f"{name}.bias"]


def _required(layers: int) -> list[str]:
    """The parameter names `forward` reads (model.py's docstring lists them)."""
    names = [f"{enc}.{w}" for enc in ("k_robot", "k_task", "init_robot", "init_task", "idle")
             for w in ("weight", "bias")]
    names += [f"{head}.{part}.{w}" for head in ("k_head", "edge_head")
              for part in ("hidden", "out") for w in ("weight", "bias")]
    for i in range(layers):
        for rel in ("can", "rev_can"):
            base = f"layer{i}.{rel}"
            names += [f"{base}.lin_l.weight", f"{base}.lin_l.bias", f"{base}.lin_r.weight",
                      f"{base}.lin_r.bias", f"{base}.lin_edge.weight", f"{base}.att",
                      f"{base}.bias"]
    return names


def _segment_softmax(score: np.ndarray, into: Segments) -> np.ndarray:
    """Softmax of `score` (E, heads) over the edges sharing a destination."""
    ex = nm.exp(score - into.reduce(np.maximum, score, -np.inf)[into.dst])
    return ex / (into.reduce(np.add, ex, 0.0)[into.dst] + SOFTMAX_EPS)


def _linear(p: dict[str, np.ndarray], name: str, x: np.ndarray) -> np.ndarray:
    return nm.matmul(x, p[f"{name}.weight"].T) + p[f"{name}.bias"]


def _mlp(p: dict[str, np.ndarray], name: str, x: np.ndarray) -> np.ndarray:
    return _linear(p, f"{name}.out", np.maximum(_linear(p, f"{name}.hidden", x), 0.0))


def _elu(x: np.ndarray) -> np.ndarray:
    return np.where(x > 0, x, nm.expm1(np.minimum(x, 0.0)))


__all__ = ["FORMAT", "NacModel", "Segments", "choose", "segments"]


# ------------------------------------------------------------------ what a solve asks of NAC

SHIPPED = Path(__file__).resolve().parent / "nac.npz"  # the trained model in the package
_LOADED: dict[Path, NacModel] = {}


def load_model(path: str | Path | None = None) -> NacModel:
    """The model at `path` (default: the shipped one), loaded once per process."""
    p = Path(path) if path is not None else SHIPPED
    p = p.resolve()
    model = _LOADED.get(p)
    if model is None:
        if not p.is_file():
            raise FileNotFoundError(
                f"no NAC model at {p}" + (" (none is shipped in this checkout: train one with "
                                         "swarm nac data and swarm nac train, then pass "
                                         "--model)" if path is None else ""))
        model = _LOADED[p] = NacModel.load(p)
    return model


def plan(problem: CoalitionProblem, model: NacModel,
         team: TeamUtility | None = None) -> np.ndarray:
    """nu_0 for every robot of `problem`: HGAN-Init run on the team graph built on the
    problem's initial assignment (the team's previous executed tasks). Every robot that
    holds the problem computes the same nu_0, so they all start KS-COAL from it. The K
    head is not run: NAC does not use it (docs/nac.md)."""
    graph = team_graph(problem, problem.initial, team)
    into = segments(graph)
    return _nu0(problem, graph, choose(graph, *model.init_outputs(graph, into), into))


def plan_with_outputs(problem: CoalitionProblem, model: NacModel,
                      team: TeamUtility | None = None,
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(k_i from the K head at the model's thresholds, nu_0, the head's real output per
    robot): both branches, for NACK and the thresholds' tuning."""
    graph = team_graph(problem, problem.initial, team)
    into = segments(graph)
    k, score, idle = model.forward(graph, into)
    return model.k_levels(k), _nu0(problem, graph, choose(graph, score, idle, into)), k


def _nu0(problem: CoalitionProblem, graph: NacGraph, choice: np.ndarray) -> np.ndarray:
    if graph.n_tasks == 0:
        return np.full(problem.n_robots, IDLE, dtype=np.int64)
    return np.where(choice >= 0, graph.tasks[np.maximum(choice, 0)], IDLE).astype(np.int64)

"""The NAC network: the numpy forward (`swarm.nac.infer`) equals the torch one
(`swarm.nac.model`) on random graphs, batching changes nothing, agents' inference imports
no torch, and `predict`'s decision rule."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm.nac.graph import EDGE_DIM, INIT_DIM, ROBOT_K, ROBOT_TYPES, TASK_KINDS, NacGraph
from swarm.nac.infer import NacModel

ROOT = Path(__file__).resolve().parents[3]


def random_graph(seed: int, n_robots: int, n_tasks: int, p_edge: float,
                 isolated: bool = False) -> NacGraph:
    """A graph of random features; with `isolated`, robot 0 and the last task have no edge."""
    rng = np.random.default_rng(seed)
    cap = rng.random((n_robots, n_tasks)) < p_edge
    if isolated:
        cap[0, :] = False
        cap[:, -1] = False
    er, et = np.nonzero(cap)  # row-major: sorted by (robot, task)
    f32 = np.float32
    return NacGraph(
        robots=np.arange(n_robots), tasks=np.arange(n_tasks),
        robot_type=rng.permutation(np.arange(n_robots) % len(ROBOT_TYPES)),
        task_kind=rng.permutation(np.arange(n_tasks) % len(TASK_KINDS)),
        edge_robot=er.astype(np.int64), edge_task=et.astype(np.int64),
        edge_attr=rng.normal(size=(len(er), EDGE_DIM)).astype(f32),
        robot_init=rng.normal(size=(n_robots, INIT_DIM)).astype(f32),
        task_init=rng.normal(size=(n_tasks, INIT_DIM)).astype(f32),
        robot_k=rng.normal(size=(n_robots, len(ROBOT_K))).astype(f32))


GRAPHS = [
    random_graph(0, 1, 1, 1.0),
    random_graph(1, 1, 5, 0.6),
    random_graph(2, 6, 1, 0.5),
    random_graph(3, 5, 4, 0.0),  # E = 0
    random_graph(4, 12, 8, 0.3, isolated=True),
    random_graph(5, 30, 10, 0.25, isolated=True),
]
NETS = [(8, 2, 0), (16, 4, 1), (16, 4, 2)]  # hidden, heads, seed


def test_the_graphs_cover_the_edge_cases():
    assert {g.n_edges for g in GRAPHS} >= {0, 1}
    assert {len(np.unique(g.robot_type)) for g in GRAPHS} >= {len(ROBOT_TYPES)}
    assert {len(np.unique(g.task_kind)) for g in GRAPHS} >= {len(TASK_KINDS)}
    big = GRAPHS[-1]
    assert 0 not in big.edge_robot and big.n_tasks - 1 not in big.edge_task


def torch_net(hidden: int, heads: int, seed: int) -> Any:
    """A NacNet whose every parameter is random: the default init zeroes the GATv2 biases,
    which would hide a bias the numpy forward forgets."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("torch_geometric")
    from swarm.nac.model import NacNet

    net = NacNet(hidden=hidden, heads=heads, seed=seed)
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for prm in net.parameters():
            prm.copy_(0.2 * torch.randn(prm.shape, generator=gen))
    return net.eval()


def torch_forward(net: Any, graph: NacGraph) -> list[np.ndarray]:
    import torch

    from swarm.nac.model import to_heterodata

    with torch.no_grad():
        return [t.numpy() for t in net(to_heterodata(graph))]


@pytest.mark.parametrize(("hidden", "heads", "seed"), NETS)
def test_numpy_forward_equals_torch(tmp_path, hidden, heads, seed):
    net = torch_net(hidden, heads, seed)
    from swarm.nac.model import export_npz

    path = tmp_path / "nac.npz"
    export_npz(net, path, {"trained_on": "nothing"})
    model = NacModel.load(path)
    assert model.meta == {"trained_on": "nothing"}
    assert model.architecture == {"hidden": hidden, "heads": heads, "edge_dim": EDGE_DIM,
                                  "layers": 2}
    for graph in GRAPHS:
        want = torch_forward(net, graph)
        got = model.forward(graph)
        assert [a.shape for a in got] == [(graph.n_robots,), (graph.n_edges,),
                                          (graph.n_robots,)]
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-5)


def test_export_names_every_parameter_once(tmp_path):
    net = torch_net(8, 2, 0)
    from swarm.nac.model import export_npz

    export_npz(net, tmp_path / "nac.npz", {})
    with np.load(tmp_path / "nac.npz") as f:
        names = set(f.files) - {"meta_json"}
        assert all(f[n].dtype == np.float32 for n in names)
        assert sum(f[n].size for n in names) == sum(p.numel() for p in net.parameters())
    assert {"k_robot.weight", "edge_head.out.bias", "layer1.rev_can.att",
            "layer0.can.lin_edge.weight"} <= names


def test_a_batch_equals_its_graphs():
    net = torch_net(16, 4, 1)
    import torch
    from torch_geometric.data import Batch

    from swarm.nac.model import to_heterodata

    graphs = [GRAPHS[4], GRAPHS[3], GRAPHS[1]]
    with torch.no_grad():
        batched = net(Batch.from_data_list([to_heterodata(g) for g in graphs]))
    alone = [torch_forward(net, g) for g in graphs]
    for i, out in enumerate(batched):
        np.testing.assert_allclose(out.numpy(), np.concatenate([a[i] for a in alone]),
                                   rtol=0, atol=1e-5)


def test_inference_imports_no_torch():
    code = ("import sys, swarm.nac.infer; "
            "assert 'torch' not in sys.modules and 'torch_geometric' not in sys.modules")
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=60, check=False)
    assert run.returncode == 0, run.stderr


def test_predict_gives_a_k_and_an_edge_or_idle(tmp_path):
    net = torch_net(8, 2, 2)
    from swarm.nac.model import export_npz

    export_npz(net, tmp_path / "nac.npz", {})
    model = NacModel.load(tmp_path / "nac.npz")
    for graph in GRAPHS:
        k, choice = model.predict(graph)
        assert set(k.tolist()) <= {1, 2, 3}
        edges = set(zip(graph.edge_robot.tolist(), graph.edge_task.tolist(), strict=True))
        assert all(c == -1 or (i, c) in edges for i, c in enumerate(choice.tolist()))


def test_predict_breaks_ties_to_the_lowest_task_and_idles_only_when_strictly_best(
        monkeypatch):
    # robot 0: edges to tasks 1, 2 tie above idle; robot 1: its edge ties idle;
    # robot 2: idle strictly best; robot 3: no edge
    graph = NacGraph(
        robots=np.arange(4), tasks=np.arange(3), robot_type=np.zeros(4, np.int64),
        task_kind=np.zeros(3, np.int64), edge_robot=np.array([0, 0, 0, 1, 2]),
        edge_task=np.array([0, 1, 2, 0, 1]), edge_attr=np.zeros((5, EDGE_DIM), np.float32),
        robot_init=np.zeros((4, INIT_DIM), np.float32),
        task_init=np.zeros((3, INIT_DIM), np.float32),
        robot_k=np.zeros((4, len(ROBOT_K)), np.float32))
    k = np.array([0.2, 1.5, 2.6, 9.0], np.float32)
    score = np.array([0.1, 0.7, 0.7, 0.3, 0.4], np.float32)
    idle = np.array([0.5, 0.3, 0.5, -5.0], np.float32)
    model = NacModel({}, {"heads": 1, "layers": 0}, {})
    monkeypatch.setattr(model, "forward", lambda g, into=None: (k, score, idle))
    k_int, choice = model.predict(graph)
    assert k_int.tolist() == [1, 2, 3, 3]
    assert choice.tolist() == [1, 0, -1, -1]


def test_k_thresholds_cut_the_heads_real_k_and_a_model_without_them_rounds():
    k = np.array([0.2, 1.3, 1.49, 1.5, 2.2, 2.5, 9.0])
    assert NacModel({}, {"heads": 1, "layers": 0}, {}).k_levels(k).tolist() == \
        [1, 1, 1, 2, 2, 2, 3]
    cut = NacModel({}, {"heads": 1, "layers": 0}, {"k_thresholds": [1.3, 2.2]})
    assert cut.k_levels(k).tolist() == [1, 2, 2, 2, 3, 3, 3]

"""NAC's data, training and use in a solve: the labels, the Init loss, the quick pipeline
end to end, the guarantee kept with the network's k_i and nu_0, and the shipped model."""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from swarm.cli import main
from swarm.coalition.algorithms import names, solve
from swarm.coalition.klabel import quantise_k
from swarm.coalition.kss import is_kss
from swarm.coalition.result import SolveResult
from swarm.errors import SwarmError
from swarm.learn.data import (
    LEVEL,
    best_solve,
    fingerprint,
    init_label,
    load_dir,
    load_samples,
    save_samples,
)
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.nac.algorithms import NAC_K
from swarm.nac.graph import team_graph
from swarm.nac.infer import SHIPPED, NacModel, plan, plan_with_outputs
from tests.unit.coalition.problems import problems

torch = pytest.importorskip("torch")
pytest.importorskip("torch_geometric")

from swarm.learn.train import _init_loss
from swarm.nac.model import NacNet, export_npz, to_heterodata


def test_k_labels_quantise_chain_lengths():
    assert quantise_k(np.array([0, 1, 2, 3, 7])).tolist() == [1, 1, 2, 3, 3]


@pytest.fixture(scope="module")
def random_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained network, exported: its plans are arbitrary, which is what the guarantee
    tests want (KS-COAL must keep the guarantee whatever the plan)."""
    path = tmp_path_factory.mktemp("nac") / "random.npz"
    export_npz(NacNet(hidden=8, heads=2, seed=3), path, {"note": "untrained"})
    return path


def test_init_loss_is_the_mean_cross_entropy_over_each_robots_edges_and_idle(random_model):
    from torch_geometric.data import Batch

    from swarm.config import load_scenario
    from swarm.episode import snapshot_problem

    problem = snapshot_problem(load_scenario("default").scaled(24), 2, 20)
    g = team_graph(problem)
    rng = np.random.default_rng(0)
    labels = np.array([rng.choice(list(problem.robots[i].tasks) + [-1])
                       for i in range(problem.n_robots)])
    d = to_heterodata(g)
    d["robot"].task_label = torch.as_tensor(labels)
    batch = Batch.from_data_list([d, d])  # the offsets of a batch must be handled too
    n_e = 2 * g.n_edges
    edge_score = torch.randn(n_e, dtype=torch.float32)
    idle = torch.randn(2 * g.n_robots, dtype=torch.float32)
    got = float(_init_loss(batch, edge_score, idle))
    want = []
    for copy in range(2):
        for r in range(g.n_robots):
            mine = [e for e in range(g.n_edges) if g.edge_robot[e] == r]
            scores = [float(edge_score[copy * g.n_edges + e]) for e in mine]
            options = [int(g.edge_task[e]) for e in mine]
            logits = np.array(scores + [float(idle[copy * g.n_robots + r])])
            pick = options.index(labels[r]) if labels[r] >= 0 else len(options)
            want.append(np.logaddexp.reduce(logits) - logits[pick])
    assert got == pytest.approx(float(np.mean(want)), rel=1e-5)


def test_quick_pipeline_data_train_eval_solve(tmp_path, capsys):
    data = tmp_path / "data"
    assert main(["nac", "data", "--quick", "--episodes", "3", "--steps", "25", "--jobs", "1",
                 "--out", str(data)]) == 0
    meta, by_seed = load_dir(data)
    assert meta["fingerprint"] == fingerprint() and sorted(by_seed) == [0, 1, 2]
    samples = [s for v in by_seed.values() for s in v]
    assert samples and all(set(np.unique(s.k)) <= {1, 2, 3} for s in samples)
    for s in samples:  # the task label is an edge of that robot, or idle
        pairs = set(zip(s.graph.edge_robot.tolist(), s.graph.edge_task.tolist()))
        assert all(t == -1 or (r, int(t)) in pairs for r, t in enumerate(s.task))
    # both graphs of a trigger learn one assignment: the best known for it
    by_trigger: dict[tuple[int, int], list] = {}
    for s in samples:
        by_trigger.setdefault((s.seed, s.step), []).append(s)
    assert all(sorted(x.start for x in v) == ["idle", "previous"] for v in by_trigger.values())
    assert all(np.array_equal(v[0].task, v[1].task) for v in by_trigger.values())
    # each graph keeps its own start's solve: the "level" label is it where level with the
    # best known, else the best known
    _, level = load_dir(data, init="level")
    own_kept = 0
    for s, lv in zip(samples, (x for v in level.values() for x in v), strict=True):
        own_u, best_u = s.utilities
        assert own_u <= best_u and (s.seed, s.step, s.start) == (lv.seed, lv.step, lv.start)
        want = s.own_task if own_u >= best_u - LEVEL * abs(best_u) else s.task
        assert np.array_equal(lv.task, want)
        own_kept += not np.array_equal(lv.task, s.task)
    assert own_kept > 0  # somewhere a graph's own solve is level and is not the best
    old = tmp_path / "old.npz"  # a file of the time before the own solves were kept
    save_samples(old, [replace(s, own_task=None, utilities=None) for s in samples[:2]])
    assert [x.task.tolist() for x in load_samples(old)] == [s.task.tolist() for s in samples[:2]]
    with pytest.raises(SwarmError, match="run swarm nac data again"):
        load_samples(old, init="level")
    model = tmp_path / "m.npz"
    assert main(["nac", "train", str(data), "-o", str(model), "--epochs", "3", "--hidden", "8",
                 "--threads", "1", "--tune-triggers", "4"]) == 0
    assert model.is_file() and model.with_suffix(".png").is_file()
    loaded = NacModel.load(model)
    # the thresholds were picked among the candidates, "k = 1 for all" the first of them
    tuning = loaded.meta["tuning"]
    assert tuning["triggers"] == 4 and tuning["candidates"][0]["shares"] == [0.0, 0.0]
    assert list(loaded.k_thresholds or ()) == tuning["k_thresholds"] in [
        c["thresholds"] for c in tuning["candidates"]]
    assert loaded.meta["fingerprint"] == fingerprint()
    assert loaded.meta["data"]["val_seeds"] == [2]
    assert len(loaded.meta["curve"]) == 3
    capsys.readouterr()
    assert main(["nac", "eval", str(model), str(data), "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["samples"] == len(samples) and 0.0 <= metrics["init_top1"] <= 1.0
    for start, shares in metrics["labels"].items():  # the labels' shares, per start
        mine = [s for s in samples if s.start == start]
        assert shares["robots"] == sum(s.graph.n_robots for s in mine)
        assert sum(shares["k_shares"].values()) == pytest.approx(1.0)
        assert shares["idle"] == pytest.approx(
            np.mean(np.concatenate([s.task for s in mine]) == -1))
    capsys.readouterr()  # several folders: one JSON list, each entry naming its folder
    assert main(["nac", "eval", str(model), str(data), str(data), "--json"]) == 0
    assert [m["dir"] for m in json.loads(capsys.readouterr().out)] == [str(data)] * 2
    # held out: the episodes the model was validated on, written with where they come from
    report = tmp_path / "eval.json"
    assert main(["nac", "eval", str(model), str(data), "--held-out", "-o", str(report)]) == 0
    doc = json.loads(report.read_text())
    (held,) = doc["folders"]
    assert held["seeds"] == [2] and held["samples"] == len(by_seed[2])
    assert doc["held_out"] and doc["command"].startswith("swarm nac eval") and doc["machine"]
    capsys.readouterr()
    assert main(["nac", "eval", str(model), str(tmp_path), "--held-out"]) != 0
    assert "was not trained on" in capsys.readouterr().err
    problem_file = tmp_path / "p.json"
    assert main(["snapshot", "--scenario", "default", "--robots", "17", "--seed", "1",
                 "--step", "10", "-o", str(problem_file)]) == 0
    capsys.readouterr()
    for algo in names(family="nac"):
        assert main(["solve", str(problem_file), "--algo", algo, "--model", str(model),
                     "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert set(out["assignment"]) == set(out["initial"])
        # every robot's chain budget; HGAN runs no chain and has none
        assert set(out.get("k", out["assignment"] if algo == "hgan" else ())) == \
            set(out["assignment"]) and ("k" in out) == (algo != "hgan")


def test_the_init_label_is_the_solve_with_the_higher_utility_the_real_start_on_a_tie():
    def res(u: float, task: int) -> SolveResult:
        return SolveResult("ks4", np.array([task]), u, 0, 0, 1, True, True, 0.0)
    assert best_solve([res(1.0, 0), res(2.0, 1)]).assignment.tolist() == [1]
    assert best_solve([res(2.0, 0), res(1.0, 1)]).assignment.tolist() == [0]
    assert best_solve([res(2.0, 0), res(2.0, 1)]).assignment.tolist() == [0]


def test_the_level_init_label_is_a_graphs_own_solve_only_where_it_is_level_with_the_best():
    best, own = np.array([3, -1]), np.array([2, 0])
    for own_u, want in ((100.0, own), (99.6, own), (99.4, best)):
        assert np.array_equal(init_label(best, own, own_u, 100.0, "level"), want)
        assert np.array_equal(init_label(best, own, own_u, 100.0, "best"), best)
    assert np.array_equal(init_label(best, own, -10.04, -10.0, "level"), own)  # 0.4% below


def test_training_on_several_folders_holds_out_episodes_of_each(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out, seeds in ((a, "0-1"), (b, "5")):
        assert main(["nac", "data", "--quick", "--seeds", seeds, "--steps", "12", "--jobs", "1",
                     "--out", str(out)]) == 0
    model = tmp_path / "m.npz"
    assert main(["nac", "train", str(a), str(b), "-o", str(model), "--epochs", "1",
                 "--hidden", "8", "--threads", "1", "--tune-triggers", "0"]) == 0
    data = NacModel.load(model).meta["data"]
    assert [(f["train_seeds"], f["val_seeds"]) for f in data["folders"]] == [([0], [1]), ([5], [])]
    _, by_a = load_dir(a)
    _, by_b = load_dir(b)
    assert data["val_graphs_all"] == len(by_a[1])  # a folder of one episode trains only
    assert data["train_graphs_all"] == len(by_a[0]) + len(by_b[5])


def test_the_same_training_twice_gives_the_same_model(tmp_path):
    data = tmp_path / "data"
    assert main(["nac", "data", "--quick", "--episodes", "2", "--steps", "15", "--jobs", "1",
                 "--out", str(data)]) == 0
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    for out in (a, b):
        assert main(["nac", "train", str(data), "-o", str(out), "--epochs", "2", "--hidden",
                     "8", "--threads", "1", "--seed", "5", "--tune-triggers", "0"]) == 0
    pa, pb = NacModel.load(a).params, NacModel.load(b).params
    assert pa.keys() == pb.keys() and all(np.array_equal(pa[k], pb[k]) for k in pa)


SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(problems(max_robots=6, max_tasks=3))
def test_nac_and_nack_end_kss_for_their_k_and_not_below_their_start(random_model, problem):
    _guarantee(problem, random_model)


def _guarantee(problem: CoalitionProblem, model_path: Path) -> None:
    team = TeamUtility(problem)
    model = NacModel.load(model_path)
    nu0 = plan(problem, model, team)
    head_k, head_nu0, _ = plan_with_outputs(problem, model, team)
    assert problem.is_valid(nu0) and np.array_equal(nu0, head_nu0)  # one nu_0, run or not
    assert set(np.unique(head_k)) <= {1, 2, 3}
    prev = problem.initial
    for algo, want_k, want_start in (
            ("nac", np.full(problem.n_robots, NAC_K), prev if team.rho(prev) >= team.rho(nu0)
             else nu0),  # the better of nu_0 and the previous solution, with NAC's fixed k
            ("nack", head_k, prev)):  # the K head's k_i from the previous solution
        res = solve(problem, algo, rounds=2000, model=model_path, team=team)
        assert res.converged and res.consensus
        ks = np.array([res.extra["k"][str(r.id)] for r in problem.robots])
        assert np.array_equal(ks, want_k), algo
        assert is_kss(problem, res.assignment, ks, team), algo
        start = np.array([res.extra["initial"][str(r.id)] for r in problem.robots])
        assert np.array_equal(start, want_start), algo
        assert res.utility >= team.rho(want_start) - 1e-12, algo  # it ends no lower


def test_the_shipped_model_matches_the_feature_code():
    """The shipped model was trained on features of this very code: when graph, utilities
    or tasks change, this fails until the model is trained again (docs/nac.md)."""
    assert SHIPPED.is_file(), f"no shipped NAC model at {SHIPPED}"
    meta = NacModel.load(SHIPPED).meta
    assert meta["fingerprint"] == fingerprint(), (
        "the shipped NAC model is stale: retrain it (docs/nac.md, 'Retraining')")
    assert SHIPPED.stat().st_size <= 1_000_000


def test_threshold_candidates_put_their_shares_of_robots_at_k2_and_k3():
    from swarm.learn.tune import NEVER, SHARES, candidates

    raw = np.linspace(0.0, 3.0, 1001)
    model = NacModel({}, {"heads": 1, "layers": 0}, {})
    for (two, three), t in zip(SHARES, candidates(raw), strict=True):
        k = model.k_levels(raw, t)
        assert np.mean(k >= 2) == pytest.approx(two, abs=2e-3)
        assert np.mean(k == 3) == pytest.approx(three, abs=2e-3)
        assert (t[0] == NEVER) == (two == 0.0)

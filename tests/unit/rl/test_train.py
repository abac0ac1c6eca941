"""`swarm rl train` (torch): the exported numpy actor is the torch one, GAE, and the quick
configuration end to end, reproducible from its seed."""
from __future__ import annotations

import json

import numpy as np
import pytest

from swarm.cli import main
from swarm.coalition.algorithms import solve
from swarm.config import load_scenario
from swarm.episode import snapshot_problem
from swarm.rl.observe import obs_size, valid_actions
from swarm.rl.policy import RlPolicy, fingerprint

torch = pytest.importorskip("torch")
pytest.importorskip("pettingzoo")

from swarm.learn.ppo import QUICK, ActorCritic, RlConfig, gae, masked_logits, train_policy


def test_the_numpy_policy_is_the_torch_actor():
    torch.manual_seed(0)
    net = ActorCritic(obs_size(5), 6, 32)
    with torch.no_grad():  # away from the near-uniform start, so a mismatch would show
        for p in net.actor.parameters():
            p.normal_()
    policy = RlPolicy(net.layers(), {"slots": 5, "side": 100.0})
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(300, obs_size(5))).astype(np.float32)
    obs[:, 4::9] = rng.random((300, 5)) < 0.6  # some slots present, some not
    x = torch.as_tensor(obs)
    valid = valid_actions(obs, 5)
    with torch.no_grad():
        want = net.actor(x).numpy()
        probs = torch.softmax(masked_logits(net, x, torch.as_tensor(valid)), dim=1).numpy()
    assert np.allclose(policy.logits(obs), want, atol=1e-5)
    assert np.allclose(policy.probabilities(obs), probs, atol=1e-6)
    assert np.array_equal(policy.act(obs), np.argmax(np.where(valid, want, -np.inf), axis=1))


def test_gae_by_hand():
    rew = np.array([[1.0], [2.0], [3.0]])
    val = np.array([[0.5], [1.0], [1.5]])
    g, lam = 0.9, 0.8
    d2 = 3.0 - 1.5  # the last step ends the trajectory
    d1 = 2.0 + g * 1.5 - 1.0
    d0 = 1.0 + g * 1.0 - 0.5
    a2, a1 = d2, d1 + g * lam * d2
    a0 = d0 + g * lam * a1
    assert np.allclose(gae(rew, val, g, lam)[:, 0], [a0, a1, a2])
    # lambda 1 and zero values: the discounted return
    assert np.allclose(gae(rew, np.zeros_like(rew), g, 1.0)[:, 0],
                       [1 + g * 2 + g * g * 3, 2 + g * 3, 3])


def test_quick_training_writes_a_policy_solve_uses(tmp_path, capsys):
    out = tmp_path / "p.npz"
    assert main(["rl", "train", "--quick", "--jobs", "1", "-o", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    report = json.loads(out.with_suffix(".json").read_text())
    assert len(report["curve"]) == QUICK["episodes"] and out.with_suffix(".png").is_file()
    assert [c["seed"] for c in report["curve"]] == [1000, 1001, 1002, 1003]
    policy = RlPolicy.load(out)
    assert policy.meta["fingerprint"] == fingerprint()
    assert policy.meta["command"].startswith("swarm rl train --quick")
    problem = snapshot_problem(load_scenario("default").scaled(12), 0, 10)
    res = solve(problem, "rl", policy=out)
    assert problem.is_valid(res.assignment) and res.messages == 0
    # the results page gets a training section from the report and its curve
    from swarm.bench.report import build_report

    results = tmp_path / "results"
    results.mkdir()
    (results / "rl.json").write_text(out.with_suffix(".json").read_text())
    (results / "rl.png").write_bytes(out.with_suffix(".png").read_bytes())
    page = build_report(results, tmp_path / "results.md").read_text()
    assert "## RL training: the shared policy's reward (paper Fig. 7, right)" in page
    assert "4 episodes of the default scene (seeds 1000..1003)" in page
    assert "![rl](results/rl.png)" in page and "swarm rl train --quick" in page


def test_training_is_reproducible_from_its_seed(tmp_path):
    cfg = RlConfig(**{**QUICK, "episodes": 2}, jobs=1, quiet=True)
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    ra, rb = train_policy(cfg, a), train_policy(cfg, b)
    pa, pb = RlPolicy.load(a), RlPolicy.load(b)
    for (wa, ba), (wb, bb) in zip(pa.layers, pb.layers):
        assert np.array_equal(wa, wb) and np.array_equal(ba, bb)
    strip = ("wall_s", "when", "machine")
    assert [{k: v for k, v in c.items() if k not in strip} for c in ra["curve"]] == \
        [{k: v for k, v in c.items() if k not in strip} for c in rb["curve"]]
    other = train_policy(RlConfig(**{**QUICK, "episodes": 2}, jobs=1, quiet=True, seed=1),
                         tmp_path / "c.npz")
    assert not np.array_equal(RlPolicy.load(tmp_path / "c.npz").layers[0][0], pa.layers[0][0])
    assert other["curve"][0]["seed"] == ra["curve"][0]["seed"]  # same episodes, other draws

"""The RL baseline at run time (numpy): the observation the policy sees is the one it was
trained on, the policy's decisions and draws, its file, and the shipped policy in a solve
and an episode."""
from __future__ import annotations

import json
from itertools import pairwise

import numpy as np
import pytest

from swarm.cli import main
from swarm.coalition.algorithms import names, solve
from swarm.config import load_scenario
from swarm.episode import run_episode, snapshot_problem
from swarm.errors import SwarmError
from swarm.model.problem import IDLE, save_problem
from swarm.model.team import TeamUtility
from swarm.rl.observe import OBS_ROBOT, OBS_SLOT, obs_size, observe, valid_actions
from swarm.rl.policy import SHIPPED, RlPolicy, fingerprint, load_policy, plan, to_assignment

SLOTS = 5


def _policy(seed: int = 0, hidden: int = 8, slots: int = SLOTS) -> RlPolicy:
    rng = np.random.default_rng(seed)
    sizes = [obs_size(slots), hidden, hidden, 1 + slots]
    layers = [(rng.normal(size=(a, b)), rng.normal(size=b)) for a, b in pairwise(sizes)]
    return RlPolicy(layers, {"slots": slots, "side": 100.0})


def _snapshot(robots: int = 40):
    return snapshot_problem(load_scenario("default").scaled(robots), 1, 30)


def test_rl_is_an_algorithm_of_solve_sim_and_the_agents():

    assert "rl" in names() and "rl" in names(agents=True)


def test_the_policy_sees_at_run_time_what_the_environment_gave_it():
    """At a trigger, the env's observation of each agent is the row `observe` builds from
    the trigger's problem, so `solve --algo rl` decides exactly what the env's agents would
    with the same policy."""
    pytest.importorskip("pettingzoo")
    from swarm.env import parallel_env

    env = parallel_env(robots=24, steps=30)
    obs, _ = env.reset(seed=3)
    sensed = env._sensed
    problem, team = sensed.problem, sensed.team
    rows = observe(problem, team, env.slots, env.cfg.world.size)
    assert any(len(r.tasks) for r in problem.robots)
    for k, r in enumerate(problem.robots):
        assert np.array_equal(obs[env.possible_agents[r.id]], rows[k])
    policy = _policy(1, slots=env.slots)
    acts = {a: int(policy.act(obs[a])[0]) for a in env.agents}
    want = to_assignment(problem, [acts[env.possible_agents[r.id]] for r in problem.robots])
    policy.side = env.cfg.world.size
    assert np.array_equal(plan(problem, policy, team), want)


def test_observation_layout():
    problem = _snapshot()
    team = TeamUtility(problem)
    rows = observe(problem, team, SLOTS, 100.0)
    assert rows.shape == (problem.n_robots, obs_size(SLOTS)) and rows.dtype == np.float32
    for k, r in enumerate(problem.robots):
        present = rows[k, OBS_ROBOT::OBS_SLOT]
        assert present.tolist() == [1.0] * min(len(r.tasks), SLOTS) + \
            [0.0] * (SLOTS - min(len(r.tasks), SLOTS))
        assert rows[k, 0] == float(r.team == "scout")
        for s, m in enumerate(r.tasks[:SLOTS]):
            base = OBS_ROBOT + s * OBS_SLOT
            assert rows[k, base + 1] == pytest.approx(team.f(m, (k,)), rel=1e-6)
            assert rows[k, base + 4:base + OBS_SLOT].sum() == 1.0  # one kind


def test_greedy_action_is_the_likeliest_valid_one_and_never_an_absent_slot():
    problem = _snapshot()
    policy = _policy(2)
    obs = observe(problem, TeamUtility(problem), SLOTS, 100.0)
    acts = policy.act(obs)
    valid = valid_actions(obs, SLOTS)
    assert valid[np.arange(len(obs)), acts].all()
    p = policy.probabilities(obs)
    assert np.allclose(p.sum(axis=1), 1.0) and (p[~valid] == 0).all()
    assert (p[np.arange(len(p)), acts] >= p.max(axis=1) - 1e-12).all()
    assign = plan(problem, policy)
    assert problem.is_valid(assign)
    for k, (r, a) in enumerate(zip(problem.robots, acts)):
        assert assign[k] == (IDLE if a == 0 else r.tasks[a - 1])


def test_sampling_draws_valid_actions_with_their_probabilities():
    problem = _snapshot()
    policy = _policy(3, hidden=4)
    obs = observe(problem, TeamUtility(problem), SLOTS, 100.0)
    k = int(np.argmax(valid_actions(obs, SLOTS).sum(axis=1)))  # the robot with most options
    x = np.repeat(obs[k:k + 1], 20000, axis=0)
    acts, logp = policy.sample(x, np.random.default_rng(0))
    p = policy.probabilities(obs[k:k + 1])[0]
    assert np.allclose(np.exp(logp), p[acts])
    freq = np.bincount(acts, minlength=len(p)) / len(acts)
    assert (freq[p == 0] == 0).all()
    assert np.abs(freq - p).max() < 0.02  # 4 standard errors of 20000 draws at most


def test_policy_file_round_trip_and_bad_files(tmp_path):
    policy = _policy(4)
    path = tmp_path / "p.npz"
    policy.save(path)
    back = RlPolicy.load(path)
    assert back.slots == SLOTS and back.side == 100.0
    obs = np.random.default_rng(0).normal(size=(7, obs_size(SLOTS)))
    assert np.array_equal(back.logits(obs), policy.logits(obs))
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="is not a rl-npz/1 policy file"):
        RlPolicy.load(junk)
    other = tmp_path / "other.npz"
    np.savez(other, meta_json=np.array(json.dumps({"format": "nac-npz/1"})))
    with pytest.raises(ValueError, match="is not a rl-npz/1 policy file"):
        RlPolicy.load(other)
    with pytest.raises(FileNotFoundError):
        load_policy(tmp_path / "none.npz")
    with pytest.raises(SwarmError, match="cannot load the RL policy"):
        solve(_snapshot(12), "rl", policy=junk)


def test_the_shipped_policy_matches_the_observation_code():
    """The shipped policy was trained on observations of this very code: when the
    observation, the utilities or the tasks change, this fails until it is trained again
    (docs/rl.md, 'Retraining')."""
    assert SHIPPED.is_file(), f"no shipped RL policy at {SHIPPED}"
    policy = RlPolicy.load(SHIPPED)
    assert policy.meta["fingerprint"] == fingerprint(), (
        "the shipped RL policy is stale: retrain it (docs/rl.md, 'Retraining')")
    assert SHIPPED.stat().st_size <= 1_000_000
    assert policy.slots == SLOTS and policy.meta["scenario"] == "default"


def test_the_shipped_policy_does_better_than_idle_on_the_default_snapshot():
    problem = snapshot_problem(load_scenario("default"), 0, 60)
    res = solve(problem, "rl")
    assert problem.is_valid(res.assignment)
    assert res.utility == pytest.approx(TeamUtility(problem).rho(res.assignment))
    assert (res.messages, res.packets, res.rounds) == (0, 0, 0)
    assert res.utility > solve(problem, "idle").utility


def test_cli_solve_and_sim_with_the_rl_policy(tmp_path, capsys):
    problem = _snapshot(24)
    path = tmp_path / "p.json"
    save_problem(problem, path)
    assert main(["solve", str(path), "--algo", "rl", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["algo"] == "rl" and out["messages"] == 0 and "inference_s" in out
    assert out["utility"] == pytest.approx(solve(problem, "rl").utility)
    assert main(["sim", "--algo", "rl", "--robots", "24", "--steps", "15", "--seeds", "2",
                 "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    want = run_episode(load_scenario("default").scaled(24), "rl", 2, steps=15)
    assert sim["episodes"][0]["utility"] == pytest.approx(want.utility)
    assert sim["episodes"][0]["messages"] == 0
    assert main(["solve", str(path), "--algo", "rl", "--policy", str(tmp_path / "no.npz")]) == 2
    assert "cannot load the RL policy" in capsys.readouterr().err

"""swarm.env: the world as a PettingZoo ParallelEnv, checked by PettingZoo's own tests and
against the episode it runs."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")
from pettingzoo.test import parallel_api_test, parallel_seed_test

from swarm.env import OBS_ROBOT, OBS_SLOT, parallel_env


def test_pettingzoos_parallel_api_test_passes():
    parallel_api_test(parallel_env(robots=12, steps=25), num_cycles=100)


def test_pettingzoos_parallel_seed_test_passes():
    parallel_seed_test(lambda: parallel_env(robots=12, steps=25))


def _play(env, seed: int, policy) -> tuple[dict[str, float], dict[str, int], int]:
    obs, _ = env.reset(seed=seed)
    total = {a: 0.0 for a in env.possible_agents}
    invalid = {a: 0 for a in env.possible_agents}
    triggers = 0
    while env.agents:
        actions = {a: policy(a, obs[a]) for a in env.agents}
        obs, rewards, _, truncations, infos = env.step(actions)
        triggers += 1
        for a, r in rewards.items():
            total[a] += r
            invalid[a] += infos[a]["invalid"]
    assert all(truncations.values())
    return total, invalid, triggers


def test_an_idle_agents_reward_is_the_team_utility_of_the_episode():
    """The group term: an agent that stays idle earns exactly the team utility rho summed
    over the steps, which is what the episode books; the others' tasks raise it."""
    env = parallel_env(robots=12, steps=30)
    lazy = env.possible_agents[0]

    def policy(agent, o):
        return 0 if agent == lazy else int(o[OBS_ROBOT] > 0)  # first capable task, if any

    total, invalid, triggers = _play(env, 3, policy)
    utility = env._episode.result.utility
    assert utility > 0 and triggers == env._episode.result.triggers
    assert total[lazy] == pytest.approx(utility, rel=1e-12)
    assert all(total[a] >= utility - 1e-12 for a in env.possible_agents)  # own share >= 0
    assert sum(invalid.values()) == 0


def test_the_reward_weights_scale_the_group_and_the_individual_terms():
    """The same episode (the same actions) with the weights (1, 1), (1, 0) and (0, 3):
    rewards add up as group * rho + individual * own share, agent by agent."""
    def policy(agent, o):
        return int(o[OBS_ROBOT] > 0)

    both, _, _ = _play(parallel_env(robots=12, steps=30), 3, policy)
    env = parallel_env(robots=12, steps=30, individual=0.0)
    group, _, _ = _play(env, 3, policy)
    own, _, _ = _play(parallel_env(robots=12, steps=30, group=0.0, individual=3.0), 3, policy)
    utility = env._episode.result.utility
    assert all(v == pytest.approx(utility, rel=1e-12) for v in group.values())
    assert any(v > 0 for v in own.values())
    for a in both:
        assert both[a] == pytest.approx(group[a] + own[a] / 3.0, rel=1e-9, abs=1e-12)


def test_everyone_idle_earns_nothing_and_an_empty_slot_counts_as_invalid_idle():
    env = parallel_env(robots=12, steps=15)
    slots = env.action_space(env.possible_agents[0]).n - 1
    _, invalid, _ = _play(env, 0, lambda a, o: slots)  # the last slot: mostly empty
    empty = [a for a in env.possible_agents if invalid[a] > 0]
    assert empty  # somebody named a slot it does not have
    idle_total, _, _ = _play(env, 0, lambda a, o: 0)
    assert all(v == 0.0 for v in idle_total.values())


def test_observations_describe_the_capable_tasks():
    env = parallel_env(robots=40, steps=20)
    obs, _ = env.reset(seed=1)
    problem = env._sensed.problem
    for k, r in enumerate(problem.robots):
        o = obs[env.possible_agents[r.id]]
        present = [o[OBS_ROBOT + s * OBS_SLOT] for s in range(env.slots)]
        assert sum(present) == min(len(r.tasks), env.slots)
        assert o[0] == float(r.team == "scout")
        assert np.all(np.isfinite(o))
        assert env.observation_space(env.possible_agents[r.id]).contains(o)

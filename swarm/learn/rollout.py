"""One training episode of the RL baseline, sampled with the numpy policy (what agents run):
what a rollout process of `swarm rl train` runs. It needs no torch."""
from __future__ import annotations

from typing import Any

import numpy as np

from swarm.env import SwarmParallelEnv
from swarm.rl.policy import RlPolicy

_ENVS: dict[tuple[str, int | None, int | None, float], SwarmParallelEnv] = {}


def rollout(scenario: str, robots: int | None, steps: int | None, individual: float,
            seed: int, layers: list[tuple[np.ndarray, np.ndarray]], meta: dict[str, Any],
            sample_seed: int) -> dict[str, Any]:
    """Episode `seed` of the environment with every agent's action drawn from the policy:
    per env step t and agent n (`possible_agents` order) the observation, the action, its
    log-probability and the reward (`individual`: the weight of the individual term), plus
    the episode's totals."""
    key = (scenario, robots, steps, individual)
    env = _ENVS.get(key)
    if env is None:
        env = _ENVS[key] = SwarmParallelEnv(scenario, robots=robots, steps=steps,
                                            individual=individual)
    policy = RlPolicy(layers, meta)
    rng = np.random.default_rng(sample_seed)
    agents = env.possible_agents
    obs, _ = env.reset(seed=seed)
    o_, a_, lp_, r_ = [], [], [], []
    invalid = 0
    while env.agents:
        x = np.stack([obs[a] for a in agents])
        act, logp = policy.sample(x, rng)
        obs, rew, _, _, infos = env.step({a: int(act[n]) for n, a in enumerate(agents)})
        invalid += sum(int(i.get("invalid", 0)) for i in infos.values())
        o_.append(x)
        a_.append(act)
        lp_.append(logp)
        r_.append([rew.get(a, 0.0) for a in agents])
    ep = env._episode
    assert ep is not None
    sc = ep.world.score()
    return {"seed": seed, "obs": np.asarray(o_, dtype=np.float32),
            "act": np.asarray(a_, dtype=np.int64), "logp": np.asarray(lp_, dtype=np.float32),
            "rew": np.asarray(r_, dtype=np.float64), "utility": float(ep.result.utility),
            "score": int(sc.score), "captures": int(sc.captures), "invalid": invalid}

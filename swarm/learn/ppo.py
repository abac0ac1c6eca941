"""`swarm rl train`: the paper's RL baseline (de Souza et al., RA-L 2021: one policy shared
by all robots, trained on the experience of all of them, on a reward mixing individual and
group terms), trained on the PettingZoo environment (swarm.env).

The algorithm is PPO with parameter sharing (independent PPO: every defender is a sample
of the one shared actor-critic, each on its own observation):

- why PPO: de Souza et al.'s robots output continuous velocities, for which they use an
  off-policy actor-critic; here the action is a discrete choice among a robot's capable
  tasks (swarm.env), and PPO with a masked categorical policy is the standard on-policy
  method for discrete multi-agent choices with a shared policy;
- actor and critic are separate MLPs on the robot's observation (tanh, `hidden` wide, two
  hidden layers); the actor's logits are masked to idle and the robot's capable tasks;
- rollouts: each iteration runs `jobs` episodes in parallel processes, each sampled with
  the numpy policy (swarm.rl.policy, what agents run), episode seeds `first_seed`, +1, ...
  (the benches use 0-9, so no bench episode is seen in training);
- advantages by GAE(gamma, lambda) per agent over its env steps (an env step is one
  coordination trigger); the episode's last step ends the trajectory (fixed horizon, the
  observation has no clock); returns scaled by the first iteration's standard deviation;
- clipped surrogate, value loss, entropy bonus, Adam, gradient norm clipped to 0.5.

Reproducible from `seed` on one machine (torch, the sampling and the minibatch order).
The exported actor (`RlPolicy`) carries the observation fingerprint, the configuration,
the reward curve and the command; its PNG is the paper's Fig. 7 (right).
"""
from __future__ import annotations

import dataclasses
import json
import multiprocessing
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from swarm.bench.harness import machine, progress, pyplot
from swarm.config import load_scenario
from swarm.errors import SwarmError
from swarm.learn.rollout import rollout
from swarm.rl.observe import obs_size, valid_actions
from swarm.rl.policy import RlPolicy, fingerprint, slots_of

FIRST_SEED = 1000  # training episodes' seeds start here; the benches use 0..9


@dataclass(frozen=True)
class RlConfig:
    scenario: str = "default"
    robots: int | None = None  # the scenario's mix scaled to this many robots
    steps: int | None = None  # world steps per episode (default the scenario's)
    episodes: int = 400
    jobs: int = 2  # episodes per iteration, one rollout process each
    hidden: int = 64
    lr: float = 3e-4
    epochs: int = 4  # passes over each iteration's batch
    minibatch: int = 4096  # transitions
    gamma: float = 0.95
    lam: float = 0.95
    clip: float = 0.2
    entropy: float = 0.01
    value_coef: float = 0.5
    # the individual term's weight in the reward (the group term's is 1); None: the number
    # of defenders, so that a robot's contribution counts as much as the team's mean
    individual: float | None = None
    seed: int = 0
    first_seed: int = FIRST_SEED
    quiet: bool = False  # no progress lines on a non-terminal


# what --quick runs (the tests): a small team for a few short episodes
QUICK = {"robots": 12, "steps": 24, "episodes": 4, "hidden": 16, "minibatch": 128}


class ActorCritic(nn.Module):
    def __init__(self, n_obs: int, n_act: int, hidden: int) -> None:
        super().__init__()
        self.actor = nn.Sequential(nn.Linear(n_obs, hidden), nn.Tanh(),
                                   nn.Linear(hidden, hidden), nn.Tanh(),
                                   nn.Linear(hidden, n_act))
        self.critic = nn.Sequential(nn.Linear(n_obs, hidden), nn.Tanh(),
                                    nn.Linear(hidden, hidden), nn.Tanh(),
                                    nn.Linear(hidden, 1))
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.orthogonal_(m.weight, gain=float(np.sqrt(2.0)))
                nn.init.zeros_(m.bias)
        last_actor, last_critic = self.actor[-1], self.critic[-1]
        assert isinstance(last_actor, nn.Linear) and isinstance(last_critic, nn.Linear)
        nn.init.orthogonal_(last_actor.weight, gain=0.01)  # a near-uniform first policy
        nn.init.orthogonal_(last_critic.weight, gain=1.0)

    def layers(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The actor as numpy (W (in, out), b) pairs, as RlPolicy takes them."""
        return [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy())
                for m in self.actor if isinstance(m, nn.Linear)]


def masked_logits(net: ActorCritic, obs: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    return net.actor(obs).masked_fill(~valid, -1e9)


def gae(rew: np.ndarray, values: np.ndarray, gamma: float, lam: float) -> np.ndarray:
    """(T, N) advantages of per-agent trajectories of T steps, the last step terminal."""
    adv = np.zeros_like(rew)
    last = np.zeros(rew.shape[1])
    for t in range(len(rew) - 1, -1, -1):
        after = values[t + 1] if t + 1 < len(rew) else 0.0
        delta = rew[t] + gamma * after - values[t]
        last = delta + gamma * lam * last
        adv[t] = last
    return adv


def train_policy(cfg: RlConfig, out: Path, command: str = "",
                 on_episode: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Train (module docstring); write the policy to `out` (.npz), its report (.json) and
    its reward curve (.png) beside it; return the report."""
    scen = load_scenario(cfg.scenario)
    scen = scen.scaled(cfg.robots) if cfg.robots is not None else scen
    slots = slots_of(scen)
    n_obs, n_act = obs_size(slots), 1 + slots
    individual = (float(scen.swat.count + scen.scout.count) if cfg.individual is None
                  else cfg.individual)
    meta_base = {"slots": slots, "side": float(scen.world.size)}
    pool = None
    if cfg.jobs > 1:
        # forked before torch computes anything (its thread pools must not be forked); a
        # fork context starts every worker at the first submit
        pool = ProcessPoolExecutor(cfg.jobs, mp_context=multiprocessing.get_context("fork"))
        pool.submit(int).result()
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    net = ActorCritic(n_obs, n_act, cfg.hidden)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    curve: list[dict[str, Any]] = []
    ret_scale = 0.0
    start = time.perf_counter()
    bar = progress(cfg.episodes, "episodes", lines=False)  # its own lines below
    try:
        done = 0
        while done < cfg.episodes:
            batch = min(cfg.jobs, cfg.episodes - done)
            layers = net.layers()
            args = [(cfg.scenario, cfg.robots, cfg.steps, individual, cfg.first_seed + done + j,
                     layers,
                     meta_base, int(rng.integers(2**62))) for j in range(batch)]
            if pool is None:
                eps = [rollout(*a) for a in args]
            else:
                eps = list(pool.map(rollout, *zip(*args)))
            obs = np.concatenate([e["obs"].reshape(-1, n_obs) for e in eps])
            act = np.concatenate([e["act"].ravel() for e in eps])
            logp = np.concatenate([e["logp"].ravel() for e in eps])
            with torch.no_grad():
                values = [net.critic(torch.as_tensor(e["obs"])).squeeze(-1).numpy()
                          for e in eps]
            if ret_scale == 0.0:  # the first iteration sets the scale of returns
                raw = [gae(e["rew"], np.zeros_like(e["rew"]), cfg.gamma, 1.0) for e in eps]
                ret_scale = max(float(np.concatenate([r.ravel() for r in raw]).std()), 1e-6)
            advs, rets = [], []
            for e, v in zip(eps, values):
                a = gae(e["rew"] / ret_scale, v, cfg.gamma, cfg.lam)
                advs.append(a.ravel())
                rets.append((a + v).ravel())
            adv, ret = np.concatenate(advs), np.concatenate(rets)
            stats = _update(net, opt, cfg, obs, valid_actions(obs, slots), act, logp, adv,
                            ret, rng)
            for e in eps:
                done += 1
                row = {"episode": done, "seed": e["seed"],
                       "reward": float(e["rew"].sum(axis=0).mean()),  # per agent, summed
                       "utility": e["utility"], "score": e["score"],
                       "captures": e["captures"], "invalid": e["invalid"], **stats}
                curve.append(row)
                if on_episode is not None:
                    on_episode(row)
                if bar is not None:
                    bar.set_postfix(reward=f"{row['reward']:.1f}", utility=f"{row['utility']:.1f}")
                    bar.update(1)
            if bar is None and not cfg.quiet:  # not a terminal: one line per iteration
                print(f"rl train: episode {done}/{cfg.episodes}  reward "
                      f"{np.mean([c['reward'] for c in curve[-batch:]]):.1f}  utility "
                      f"{np.mean([c['utility'] for c in curve[-batch:]]):.1f}  "
                      f"{time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
    finally:
        if bar is not None:
            bar.close()
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    wall = time.perf_counter() - start
    report: dict[str, Any] = {
        "scenario": scen.name, "config": dataclasses.asdict(cfg), "individual": individual,
        "return_scale": ret_scale,
        "wall_s": wall, "threads": torch.get_num_threads(), "command": command,
        "fingerprint": fingerprint(), "machine": machine(), "curve": curve,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    policy = RlPolicy(net.layers(), {**meta_base, **report})
    check = torch.as_tensor(obs[:256])
    with torch.no_grad():
        want = net.actor(check).numpy()
    if not np.allclose(policy.logits(obs[:256]), want, atol=1e-5):
        raise SwarmError("the exported policy does not reproduce the trained actor")
    policy.save(out)
    report["curve_png"] = str(plot_curve(curve, out.with_suffix(".png")))
    out.with_suffix(".json").write_text(json.dumps(report, indent=1) + "\n")
    return report


def _update(net: ActorCritic, opt: torch.optim.Optimizer, cfg: RlConfig, obs: np.ndarray,
            valid: np.ndarray, act: np.ndarray, logp: np.ndarray, adv: np.ndarray,
            ret: np.ndarray, rng: np.random.Generator) -> dict[str, float]:
    """PPO epochs over one iteration's transitions; the last minibatch's losses."""
    # a robot with only idle to choose has nothing to learn from (its action is forced)
    keep = valid.sum(axis=1) > 1
    t = {k: torch.as_tensor(v[keep]) for k, v in (("obs", obs), ("valid", valid),
                                                   ("act", act), ("logp", logp),
                                                   ("adv", adv.astype(np.float32)),
                                                   ("ret", ret.astype(np.float32)))}
    n = int(keep.sum())
    out = {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "clipped": 0.0}
    if n == 0:
        return out
    a = t["adv"]
    t["adv"] = (a - a.mean()) / (a.std() + 1e-8) if n > 1 else a * 0
    for _ in range(cfg.epochs):
        order = torch.as_tensor(rng.permutation(n))
        for lo in range(0, n, cfg.minibatch):
            idx = order[lo:lo + cfg.minibatch]
            dist = torch.distributions.Categorical(
                logits=masked_logits(net, t["obs"][idx], t["valid"][idx]))
            new = dist.log_prob(t["act"][idx])
            ratio = torch.exp(new - t["logp"][idx])
            adv_b = t["adv"][idx]
            surrogate = torch.min(ratio * adv_b,
                                  torch.clamp(ratio, 1 - cfg.clip, 1 + cfg.clip) * adv_b)
            policy_loss = -surrogate.mean()
            value_loss = ((net.critic(t["obs"][idx]).squeeze(-1) - t["ret"][idx]) ** 2).mean()
            entropy = dist.entropy().mean()
            loss = policy_loss + cfg.value_coef * value_loss - cfg.entropy * entropy
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(net.parameters(), 0.5)
            opt.step()
            out = {"policy_loss": policy_loss.item(), "value_loss": value_loss.item(),
                   "entropy": entropy.item(),
                   "clipped": ((ratio - 1).abs() > cfg.clip).float().mean().item()}
    return out


def plot_curve(curve: list[dict[str, Any]], path: Path) -> Path:
    """The paper's Fig. 7 (right): the training reward per episode, with its running mean,
    beside the team's episode utility."""
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    ep = np.array([c["episode"] for c in curve])
    for axis, key, title in ((ax[0], "reward", "training reward (per robot, episode sum)"),
                             (ax[1], "utility", "team utility of the episode (sum of rho)")):
        y = np.array([c[key] for c in curve], dtype=float)
        axis.plot(ep, y, alpha=0.35, label="episode")
        w = max(1, min(20, len(y) // 5))
        if len(y) >= w:
            axis.plot(ep[w - 1:], np.convolve(y, np.ones(w) / w, mode="valid"),
                      label=f"running mean of {w}")
        axis.set(title=title, xlabel="training episode", ylabel=key)
        axis.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

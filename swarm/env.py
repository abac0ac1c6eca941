"""The world as a PettingZoo `ParallelEnv`: the defenders choose their tasks, the world runs.

    from swarm.env import parallel_env
    env = parallel_env(scenario="default", robots=40, steps=100)
    obs, infos = env.reset(seed=0)
    while env.agents:
        actions = {a: policy(obs[a]) for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)

The agents are the defenders (`swat_<id>`, `scout_<id>`, world ids). One env step is one
coordination trigger of the episode (`swarm.schedule`: every `coordination.period` steps
and after a capture) and the steps that follow it up to the next trigger: at the trigger
each agent's action chooses its task, and the world then runs as `swarm sim` runs it (the
same step loop, `Episode.sense` / `Episode.advance`; each robot follows its task's motion
strategy and keeps its task until the next trigger). No KS-COAL, no chains.

- Action: `Discrete(1 + slots)`: 0 is idle, k is the k-th task of the robot's capable set
  in the problem's order (`slots` = the most a robot can have: `max_explore` for a SCOUT,
  `max_capture + max_defend` for a SWAT). An action naming an empty slot means idle (and
  is counted in `infos[agent]["invalid"]`).
- Observation (float32, `obs_size(slots)`): the robot's own view of its capable tasks, from
  the trigger's coalition problem; the layout is swarm.rl.observe's (the RL policy sees at
  run time what it saw here).
- Reward: over the steps of the env step, the team utility rho of each step (the group
  term) plus the robot's own marginal contribution to it, (f_m(C_m) - f_m(C_m - i)) / M
  for its task m (0 when idle; the individual term): the two terms of the paper's RL
  baseline, weighted by the options `group` and `individual` (default 1 and 1).
- `state()`: every robot's pose (x, y over the side, heading over pi) in world-id order,
  then captures, taken and resources kept over 100.
- The episode ends (every agent truncated) after `steps` world steps.
"""
from __future__ import annotations

import functools
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from swarm.config import ScenarioCfg, load_scenario
from swarm.episode import Coordination, Episode, InProcess, Sensed
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.rl.observe import KINDS, OBS_ROBOT, OBS_SLOT, obs_size, observe
from swarm.rl.policy import slots_of


class _Chosen(InProcess):
    """The episode's coordinator: at a trigger, the assignment the agents chose."""

    def __init__(self, cfg: ScenarioCfg, seed: int) -> None:
        super().__init__(cfg, "idle", seed)
        self.chosen: np.ndarray | None = None

    def coordinate(self, step: int, trigger: int, problem: CoalitionProblem,
                   team: TeamUtility) -> Coordination:
        assert self.chosen is not None
        return Coordination(self.chosen)


class SwarmParallelEnv(ParallelEnv):  # type: ignore[misc]
    """See the module docstring; make one with `parallel_env`."""

    metadata: ClassVar[dict[str, Any]] = {"name": "swarm_coalition_v0", "render_modes": []}

    def __init__(self, scenario: str = "default", robots: int | None = None,
                 steps: int | None = None, group: float = 1.0,
                 individual: float = 1.0) -> None:
        cfg = load_scenario(scenario)
        self.cfg = cfg.scaled(robots) if robots is not None else cfg
        self.steps = self.cfg.world.steps if steps is None else int(steps)
        self.group, self.individual = float(group), float(individual)
        n_swat, n_scout = self.cfg.swat.count, self.cfg.scout.count
        self.ids = list(range(n_swat + n_scout))
        self.possible_agents = [("swat" if i < n_swat else "scout") + f"_{i}" for i in self.ids]
        self.agent_id = {a: i for a, i in zip(self.possible_agents, self.ids)}
        self.slots = slots_of(self.cfg)
        self.agents: list[str] = []
        self.render_mode = None
        self._episode: Episode | None = None
        self._coordinator = _Chosen(self.cfg, 0)
        self._sensed: Sensed | None = None
        n_robots = n_swat + n_scout + self.cfg.target.count
        self.state_space = spaces.Box(-np.inf, np.inf, shape=(3 * n_robots + 3,),
                                      dtype=np.float32)

    # -------------------------------------------------------------- spaces
    @functools.cache  # noqa: B019 (one space object per agent, as PettingZoo asks)
    def observation_space(self, agent: str) -> spaces.Box:
        return spaces.Box(-np.inf, np.inf, shape=(obs_size(self.slots),),
                          dtype=np.float32)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Discrete:
        return spaces.Discrete(1 + self.slots)

    # -------------------------------------------------------------- the episode
    def reset(self, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray],
                                                              dict[str, dict[str, Any]]]:
        seed = 0 if seed is None else int(seed)
        self._coordinator = _Chosen(self.cfg, seed)
        self._episode = Episode(self.cfg, seed, self._coordinator, algo="env",
                                steps=self.steps)
        self.agents = list(self.possible_agents)
        self._run_until_trigger({})
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict[str, np.ndarray],
                                                     dict[str, float], dict[str, bool],
                                                     dict[str, bool], dict[str, dict[str, Any]]]:
        if self._episode is None or self._sensed is None or not self.agents:
            raise RuntimeError("step() before reset(), or after the episode ended")
        sensed = self._sensed
        problem = sensed.problem
        assign = np.full(problem.n_robots, IDLE, dtype=np.int64)
        invalid: dict[str, int] = {}
        index = {r.id: k for k, r in enumerate(problem.robots)}
        for agent, action in actions.items():
            k = index.get(self.agent_id.get(agent, -1))
            if k is None:
                continue
            a = int(action)
            tasks = problem.robots[k].tasks
            if 1 <= a <= len(tasks):
                assign[k] = tasks[a - 1]
            elif a != 0:
                invalid[agent] = 1
        self._coordinator.chosen = assign
        chosen = self._episode.coordinate(sensed.step, sensed.trigger, problem, sensed.team)
        rewards = {a: 0.0 for a in self.agents}
        self._advance(sensed, chosen, rewards)
        self._run_until_trigger(rewards)
        done = self._sensed is None
        obs = self._observations() if not done else {
            a: np.zeros(self.observation_space(a).shape, dtype=np.float32) for a in self.agents}
        infos = {a: {"invalid": invalid.get(a, 0)} for a in self.agents}
        terminations = {a: False for a in self.agents}
        truncations = {a: done for a in self.agents}
        agents = list(self.agents)
        if done:
            self.agents = []
        return ({a: obs[a] for a in agents}, {a: float(rewards[a]) for a in agents},
                terminations, truncations, infos)

    def state(self) -> np.ndarray:
        assert self._episode is not None, "state() before reset()"
        w, size = self._episode.world, self.cfg.world.size
        pose = w.pose / np.array([size, size, np.pi])
        sc = w.score()
        return np.concatenate([pose.ravel(), [sc.captures / 100, sc.taken / 100,
                                              sc.preserved / 100]]).astype(np.float32)

    def render(self) -> None:
        return None

    def close(self) -> None:
        self._episode, self._sensed = None, None

    # -------------------------------------------------------------- internals
    def _advance(self, sensed: Sensed, assign: np.ndarray, rewards: dict[str, float]) -> None:
        """One world step executing `assign`, its rewards added to `rewards`."""
        assert self._episode is not None
        team, problem = sensed.team, sensed.problem
        rho = team.rho(assign)
        for k, r in enumerate(problem.robots):
            agent = self.possible_agents[r.id]
            if agent in rewards:
                rewards[agent] += self.group * rho + self.individual * _own_share(team, assign, k)
        self._episode.advance(sensed, assign)

    def _run_until_trigger(self, rewards: dict[str, float]) -> None:
        """Step the world (everyone keeping its task) up to the next trigger's problem
        (`_sensed`), or to the end of the episode (`_sensed` None)."""
        ep = self._episode
        assert ep is not None
        self._sensed = None
        while ep.step_count < ep.steps:
            sensed = ep.sense()
            if sensed.trigger >= 0:
                self._sensed = sensed
                return
            self._advance(sensed, sensed.problem.initial, rewards)

    def _observations(self) -> dict[str, np.ndarray]:
        assert self._sensed is not None
        problem = self._sensed.problem
        rows = observe(problem, self._sensed.team, self.slots, self.cfg.world.size)
        out = {a: np.zeros(self.observation_space(a).shape, dtype=np.float32)
               for a in self.agents}
        for k, r in enumerate(problem.robots):
            agent = self.possible_agents[r.id]
            if agent in out:
                out[agent] = rows[k]
        return out


def _own_share(team: TeamUtility, assign: np.ndarray, k: int) -> float:
    """Robot k's marginal contribution to rho: (f_m(C_m) - f_m(C_m - k)) / M."""
    m = int(assign[k])
    if m == IDLE:
        return 0.0
    members = tuple(int(j) for j in np.flatnonzero(assign == m))
    rest = tuple(j for j in members if j != k)
    return (team.f(m, members) - (team.f(m, rest) if rest else 0.0)) / team.divisor


def parallel_env(scenario: str = "default", **options: Any) -> SwarmParallelEnv:
    """The world as a PettingZoo ParallelEnv (module docstring). `options`: `robots` (the
    scenario's team mix scaled to this many robots), `steps` (default the scenario's),
    `group` and `individual` (the reward's weights, default 1 and 1)."""
    return SwarmParallelEnv(scenario, **options)


__all__ = ["KINDS", "OBS_ROBOT", "OBS_SLOT", "SwarmParallelEnv", "parallel_env"]

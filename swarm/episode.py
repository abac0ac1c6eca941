"""One in-process episode: the world steps, the defenders sense, coordinate and move.

Coordination runs every `coordination.period` steps and at the step after a capture,
with `coordination.rounds` communication rounds over the in-memory radio (DESIGN
section 5). Between triggers every robot keeps its task (its task id carried over to the
step's fresh problem) and follows that task's motion strategy.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from swarm.coalition.algorithms import solve
from swarm.config import ScenarioCfg
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.schedule import is_trigger, trigger_seed
from swarm.tasks.build import problem_from_view
from swarm.tasks.motion import motion_goals
from swarm.world.kinematics import goto
from swarm.world.knowledge import Knowledge
from swarm.world.sim import World
from swarm.world.view import DefenderView


@dataclass
class EpisodeResult:
    seed: int
    algo: str
    steps: int
    captures: int = 0
    taken: int = 0
    preserved: int = 0
    score: int = 0
    utility: float = 0.0  # team utility rho accumulated over the steps
    triggers: int = 0
    messages: int = 0
    packets: int = 0
    rounds: int = 0
    converged: int = 0  # triggers whose coordination converged within the round budget
    coord_wall_s: float = 0.0
    wall_s: float = 0.0
    score_trace: list[int] = field(default_factory=list)

    def as_dict(self, trace: bool = False) -> dict[str, object]:
        d = asdict(self)
        if not trace:
            d.pop("score_trace")
        return d


def snapshot_problem(cfg: ScenarioCfg, seed: int, step: int, algo: str = "greedy_ne",
                     k: int | None = None) -> CoalitionProblem:
    """The coalition problem the defenders face at `step` of the episode with `seed`."""
    found: list[CoalitionProblem] = []

    def grab(s: int, problem: CoalitionProblem) -> None:
        if s == step:
            found.append(problem)

    run_episode(cfg, algo, seed, steps=step + 1, k=k, on_problem=grab)
    return found[0]


def run_episode(cfg: ScenarioCfg, algo: str, seed: int, steps: int | None = None,
                k: int | None = None,
                on_problem: Callable[[int, CoalitionProblem], None] | None = None,
                on_step: Callable[[int], None] | None = None,
                on_assign: Callable[[int, dict[int, int]], None] | None = None) -> EpisodeResult:
    """Run one episode; same (cfg, algo, seed, steps, k), same result. `on_assign(step,
    tasks)` sees what every defender executes (robot id -> task id, -1 idle)."""
    steps = cfg.world.steps if steps is None else steps
    world = World(cfg, seed)
    knowledge = Knowledge(cfg)
    res = EpisodeResult(seed=seed, algo=algo, steps=steps)
    tasks_by_id: dict[int, int] = {}
    captured = False
    start = time.perf_counter()
    for step in range(steps):
        knowledge.update(world.observe())
        view = knowledge.view()
        problem = problem_from_view(view, cfg, previous=tasks_by_id)
        if on_problem is not None:
            on_problem(step, problem)
        assign = problem.initial
        team = TeamUtility(problem)
        if is_trigger(step, cfg, captured):
            assign = _coordinate(problem, team, algo, k, seed, step, cfg, res)
        tasks_by_id = problem.assignment_to_ids(assign)
        if on_assign is not None:
            on_assign(step, tasks_by_id)
        res.utility += team.rho(assign)
        events = world.step(_commands(view, problem, assign, cfg))
        captured = events.captures > 0
        res.score_trace.append(world.score().score)
        if on_step is not None:
            on_step(step)
    sc = world.score()
    res.captures, res.taken, res.preserved, res.score = (sc.captures, sc.taken, sc.preserved,
                                                         sc.score)
    res.wall_s = time.perf_counter() - start
    return res


def _coordinate(problem: CoalitionProblem, team: TeamUtility, algo: str, k: int | None,
                seed: int, step: int, cfg: ScenarioCfg, res: EpisodeResult) -> np.ndarray:
    out = solve(problem, algo, k=k, rounds=cfg.coordination.rounds, seed=trigger_seed(seed, step),
                team=team,
                budget=cfg.coordination.chain_budget)
    res.triggers += 1
    res.messages += out.messages
    res.packets += out.packets
    res.rounds += out.rounds
    res.converged += int(out.converged)
    res.coord_wall_s += out.wall_s
    return out.assignment


def _commands(view: DefenderView, problem: CoalitionProblem, assign: np.ndarray,
              cfg: ScenarioCfg) -> np.ndarray:
    goals = motion_goals(view, problem, assign, cfg)
    turn = np.where(view.is_scout, cfg.scout.turn_rate, cfg.swat.turn_rate)
    return goto(view.pose, goals, view.speed, turn, dt=cfg.world.dt)

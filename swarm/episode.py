"""The one step loop of an episode: the world steps, the defenders sense, coordinate, move.

Every runner drives this loop: `swarm sim` and the benches with `InProcess` (the
algorithms over the in-memory network), the world server with its lockstep or realtime
clock over Zenoh (world_server/clocks.py). What differs is a `Coordinator`; the sensing,
the team's knowledge, the coalition problem, the trigger schedule (`swarm.schedule`), the
bookkeeping of the result and the physics are written here once. docs/architecture.md
follows one trigger through it.

Coordination runs every `coordination.period` steps and at the step after a capture, with
`coordination.rounds` communication rounds. Between triggers every robot keeps its task
(its task id carried over to the step's fresh problem) and follows that task's motion
strategy.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Protocol

import numpy as np

from swarm.coalition.algorithms import algorithm, solve
from swarm.config import ScenarioCfg
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.schedule import is_trigger, trigger_seed
from swarm.tasks.build import problem_from_view
from swarm.tasks.motion import motion_goals
from swarm.world.kinematics import goto
from swarm.world.knowledge import Knowledge
from swarm.world.sim import World
from swarm.world.view import DefenderView, keep_defenders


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
    score_trace: list[int] = field(default_factory=list)  # the score after each step
    # rho of the executed assignment at each step, and the captures so far after it
    utility_trace: list[float] = field(default_factory=list)
    capture_trace: list[int] = field(default_factory=list)

    def as_dict(self, trace: bool = False) -> dict[str, object]:
        d = asdict(self)
        if not trace:
            for name in TRACES:
                d.pop(name)
        return d


TRACES = ("score_trace", "utility_trace", "capture_trace")


@dataclass(frozen=True)
class Coordination:
    """What one trigger's coordination decided, and what it cost."""

    assignment: np.ndarray  # the executed task of each robot (problem indices, -1 idle)
    messages: int = 0
    packets: int = 0
    rounds: int = 0
    converged: bool = False
    wall_s: float = 0.0


class Coordinator(Protocol):
    """How the defenders of an `Episode` decide and act; the loop calls, each step:
    `live`, then `begin` with the step's view and problem, `coordinate` at a trigger,
    `act`, and `end` after the world has stepped."""

    def live(self, step: int) -> np.ndarray | None:
        """(D,) bool mask of the defenders taking part this step; None: all of them."""

    def begin(self, step: int, view: DefenderView, problem: CoalitionProblem, trigger: int,
              previous: dict[int, int]) -> None:
        """The step's view and problem are known (`trigger` -1: no coordination)."""

    def coordinate(self, step: int, trigger: int, problem: CoalitionProblem,
                   team: TeamUtility) -> Coordination:
        """The coordination of trigger number `trigger` at `step`."""

    def act(self, step: int, view: DefenderView, problem: CoalitionProblem,
            assign: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((D, 2) unicycle commands (v m/s, omega rad/s) by defender, the assignment the
        defenders execute this step)."""

    def end(self, step: int, episode: Episode) -> None:
        """The world has stepped (`episode.world`, `episode.tasks_by_id`)."""


def commands(view: DefenderView, problem: CoalitionProblem, assign: np.ndarray,
             cfg: ScenarioCfg) -> np.ndarray:
    """(len(view.ids), 2) commands: each defender of the view drives to its task's goal."""
    goals = motion_goals(view, problem, assign, cfg)
    turn = np.where(view.is_scout, cfg.scout.turn_rate, cfg.swat.turn_rate)
    return goto(view.pose, goals, view.speed, turn, dt=cfg.world.dt)


class InProcess:
    """Every defender in this process: `algo` over the in-memory network at a trigger,
    each robot's motion strategy from the executed assignment."""

    def __init__(self, cfg: ScenarioCfg, algo: str, seed: int, k: int | None = None,
                 model: str | None = None) -> None:
        algorithm(algo).check_k(k)  # before the episode, not at its first trigger
        self.cfg, self.algo, self.seed, self.k, self.model = cfg, algo, seed, k, model

    def live(self, step: int) -> np.ndarray | None:
        return None

    def begin(self, step: int, view: DefenderView, problem: CoalitionProblem, trigger: int,
              previous: dict[int, int]) -> None:
        pass

    def coordinate(self, step: int, trigger: int, problem: CoalitionProblem,
                   team: TeamUtility) -> Coordination:
        out = solve(problem, self.algo, k=self.k, rounds=self.cfg.coordination.rounds,
                    seed=trigger_seed(self.seed, step), team=team,
                    budget=self.cfg.coordination.chains_per_round, model=self.model)
        return Coordination(out.assignment, out.messages, out.packets, out.rounds,
                            out.converged, out.wall_s)

    def act(self, step: int, view: DefenderView, problem: CoalitionProblem,
            assign: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return commands(view, problem, assign, self.cfg), assign

    def end(self, step: int, episode: Episode) -> None:
        pass


@dataclass
class Sensed:
    """What the first half of a step (`Episode.sense`) found."""

    step: int
    view: DefenderView
    problem: CoalitionProblem
    trigger: int  # the trigger's index, -1 where the step does not coordinate
    team: TeamUtility  # the step's utility cache
    marks: list[float]  # perf_counter marks of the phases so far (`PHASES`)


PHASES = ("World.observe", "Knowledge.update", "Knowledge.view", "problem_from_view",
          "coordination", "motion commands", "World.step")


class Episode:
    """One episode of `cfg` with `seed`, its defenders driven by `coordinator`; same
    inputs, same result. `step()` runs one step, `run()` the rest of the episode.

    Hooks: `on_problem(step, problem)`, `on_assign(step, tasks)` (robot id -> task id
    executed, -1 idle), `on_step(step)`. With `phases` (a dict) each step appends the wall
    time of each of `PHASES` to it, in seconds (benchmarks/bench_world.py)."""

    def __init__(self, cfg: ScenarioCfg, seed: int, coordinator: Coordinator, *, algo: str,
                 steps: int | None = None,
                 on_problem: Callable[[int, CoalitionProblem], None] | None = None,
                 on_assign: Callable[[int, dict[int, int]], None] | None = None,
                 on_step: Callable[[int], None] | None = None,
                 phases: dict[str, list[float]] | None = None) -> None:
        self.cfg, self.seed, self.coordinator = cfg, seed, coordinator
        self.steps = cfg.world.steps if steps is None else steps
        self.world = World(cfg, seed)
        self.knowledge = Knowledge(cfg)
        self.result = EpisodeResult(seed=seed, algo=algo, steps=self.steps)
        self.tasks_by_id: dict[int, int] = {}  # robot id -> task id executed last step
        self.captured = False  # a capture in the last step: coordinate now
        self.step_count = 0
        self.on_problem, self.on_assign, self.on_step = on_problem, on_assign, on_step
        self.phases = phases
        # the last step's view, problem and executed assignment (inspection, benchmarks)
        self.view: DefenderView | None = None
        self.problem: CoalitionProblem | None = None
        self.assignment: np.ndarray | None = None

    def step(self) -> None:
        """One step: sense, build the problem, coordinate at a trigger, move."""
        sensed = self.sense()
        assign = sensed.problem.initial
        if sensed.trigger >= 0:
            assign = self.coordinate(sensed.step, sensed.trigger, sensed.problem, sensed.team)
        self.advance(sensed, assign)

    def sense(self) -> Sensed:
        """The first half of a step: the defenders sense, the team's knowledge and the
        step's problem are built, the coordinator is told (`begin`). `advance` with the
        assignment the defenders execute finishes the step (`step` does both, coordinating
        at a trigger in between; swarm.env lets a learner choose the assignment)."""
        t0 = time.perf_counter()
        step, cfg, res, c = self.step_count, self.cfg, self.result, self.coordinator
        live = c.live(step)
        obs = self.world.observe()
        t1 = time.perf_counter()
        self.knowledge.update(obs if live is None else obs.subset(live))
        t2 = time.perf_counter()
        view = self.knowledge.view()
        if live is not None:
            view = keep_defenders(view, live)
        t3 = time.perf_counter()
        problem = problem_from_view(view, cfg, previous=self.tasks_by_id)
        t4 = time.perf_counter()
        if self.on_problem is not None:
            self.on_problem(step, problem)
        trigger = res.triggers if is_trigger(step, cfg, self.captured) else -1
        c.begin(step, view, problem, trigger, self.tasks_by_id)
        return Sensed(step, view, problem, trigger, TeamUtility(problem), [t0, t1, t2, t3, t4])

    def advance(self, sensed: Sensed, assign: np.ndarray) -> None:
        """The second half of a step: the defenders execute `assign` (problem indices),
        the world steps, the result is booked."""
        step, res, c = sensed.step, self.result, self.coordinator
        view, problem, team = sensed.view, sensed.problem, sensed.team
        t5 = time.perf_counter()
        cmd, assign = c.act(step, view, problem, assign)
        t6 = time.perf_counter()
        self.tasks_by_id = problem.assignment_to_ids(assign)
        self.view, self.problem, self.assignment = view, problem, assign
        if self.on_assign is not None:
            self.on_assign(step, self.tasks_by_id)
        rho = team.rho(assign)
        res.utility += rho
        events = self.world.step(cmd)
        t7 = time.perf_counter()
        self.captured = events.captures > 0
        sc = self.world.score()
        res.score_trace.append(sc.score)
        res.utility_trace.append(rho)
        res.capture_trace.append(sc.captures)
        self.step_count += 1
        c.end(step, self)
        if self.phases is not None:
            marks = (*sensed.marks, t5, t6, t7)
            for name, a, b in zip(PHASES, marks, marks[1:]):
                self.phases.setdefault(name, []).append(b - a)
        if self.on_step is not None:
            self.on_step(step)

    def coordinate(self, step: int, trigger: int, problem: CoalitionProblem,
                   team: TeamUtility) -> np.ndarray:
        """The coordinator's assignment at a trigger (`sense` found it), booked in the
        result."""
        out = self.coordinator.coordinate(step, trigger, problem, team)
        res = self.result
        res.triggers += 1
        res.messages += out.messages
        res.packets += out.packets
        res.rounds += out.rounds
        res.converged += int(out.converged)
        res.coord_wall_s += out.wall_s
        return out.assignment

    def run(self) -> EpisodeResult:
        """The remaining steps; the result with the final score."""
        start = time.perf_counter()
        while self.step_count < self.steps:
            self.step()
        sc, res = self.world.score(), self.result
        res.captures, res.taken, res.preserved, res.score = (sc.captures, sc.taken,
                                                             sc.preserved, sc.score)
        res.wall_s = time.perf_counter() - start
        return res


def run_episode(cfg: ScenarioCfg, algo: str, seed: int, steps: int | None = None,
                k: int | None = None,
                on_problem: Callable[[int, CoalitionProblem], None] | None = None,
                on_step: Callable[[int], None] | None = None,
                on_assign: Callable[[int, dict[int, int]], None] | None = None,
                model: str | None = None) -> EpisodeResult:
    """Run one in-process episode; same (cfg, algo, seed, steps, k, model), same result.
    `on_assign(step, tasks)` sees what every defender executes (robot id -> task id);
    `model` is the NAC family's network file (default: the shipped one)."""
    return Episode(cfg, seed, InProcess(cfg, algo, seed, k, model), algo=algo, steps=steps,
                   on_problem=on_problem, on_assign=on_assign, on_step=on_step).run()


def snapshot_problem(cfg: ScenarioCfg, seed: int, step: int, algo: str = "greedy_ne",
                     k: int | None = None) -> CoalitionProblem:
    """The coalition problem the defenders face at `step` of the episode with `seed`."""
    found: list[CoalitionProblem] = []

    def grab(s: int, problem: CoalitionProblem) -> None:
        if s == step:
            found.append(problem)

    ep = Episode(cfg, seed, InProcess(cfg, algo, seed, k), algo=algo, steps=step + 1,
                 on_problem=grab)
    while not found:
        ep.step()
    return found[0]

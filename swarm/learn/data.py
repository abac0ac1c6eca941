"""NAC's training data (paper section III.C): the coalition problems of dynamic episodes,
each solved by KS-COAL under random K, as labelled graphs.

`swarm nac data` runs episodes of a scenario with `random_k` (the episode is exactly
`swarm sim --algo random_k`); at every coordination trigger it keeps the problem's graph
(swarm/nac/graph.py) twice, built on the assignment the team executed before the trigger
(what the agents see) and on the all-idle assignment (a team that starts from nothing, as
the static bench does), with the same two labels per robot:

- k*: the number J* of the robot's switches that were part of an improvement of the best
  during that solve, quantised to {1, 2, 3} (0 or 1 -> 1, 2 -> 2, 3 or more -> 3):
  `swarm.coalition.klabel`, which `swarm bench accel`'s oracle reads too;
- the task the solve gave it (nu*), or -1 for idle.

One `.npz` per episode (`episode_SEED.npz`) holds its samples; `data.json` says how they
were made, with the fingerprint of the code that defines the features (`fingerprint`).
"""
from __future__ import annotations

import json
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarm.coalition.klabel import K_LEVELS, LABEL_ALGO, k_label, quantise_k
from swarm.config import ScenarioCfg, load_scenario
from swarm.episode import Coordination, Episode, InProcess
from swarm.errors import SwarmError
from swarm.fingerprint import behaviour_fingerprint
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.nac.graph import NacGraph, team_graph
from swarm.schedule import trigger_seed

ALGO = LABEL_ALGO  # the labelling solver (paper: "a random choice of K")
STARTS = ("previous", "idle")
FIELDS = ("robots", "tasks", "robot_type", "task_kind", "edge_robot", "edge_task", "edge_attr",
          "robot_init", "task_init")


def _features(problem: CoalitionProblem, team: TeamUtility) -> list[np.ndarray]:
    """Every feature array of the problem's graph, from both starts (`STARTS`)."""
    idle = np.full(problem.n_robots, IDLE, dtype=np.int64)
    graphs = (team_graph(problem, problem.initial, team), team_graph(problem, idle, team))
    return [getattr(g, name) for g in graphs for name in FIELDS]


def fingerprint() -> str:
    """12 hex digits: the features of the reference problems (swarm.fingerprint), so what
    a feature means -- the graph, the utilities, the tasks -- and not how it is computed."""
    return behaviour_fingerprint(_features)


@dataclass(frozen=True)
class Sample:
    """One trigger's labelled graph."""

    graph: NacGraph
    k: np.ndarray  # (R,) k* in {1, 2, 3}
    task: np.ndarray  # (R,) task vertex of nu*, -1 idle
    ks: np.ndarray  # (R,) the random K the labelling solve ran with
    seed: int
    step: int
    start: str = "previous"  # the assignment the graph is built on: "previous" or "idle"


class Labelling(InProcess):
    """`InProcess` with `random_k` that keeps each trigger's problem and solution."""

    def __init__(self, cfg: ScenarioCfg, seed: int) -> None:
        super().__init__(cfg, ALGO, seed)
        self.samples: list[Sample] = []

    def coordinate(self, step: int, trigger: int, problem: CoalitionProblem,
                   team: TeamUtility) -> Coordination:
        graph = team_graph(problem, problem.initial, team)
        idle = team_graph(problem, np.full(problem.n_robots, IDLE, dtype=np.int64), team)
        k, out = k_label(problem, team, seed=trigger_seed(self.seed, step),
                         rounds=self.cfg.coordination.rounds,
                         budget=self.cfg.coordination.chains_per_round)
        ks = out.extra["k"]
        ks = np.full(problem.n_robots, ks) if isinstance(ks, int) else np.asarray(ks)
        for g, start in ((graph, "previous"), (idle, "idle")):
            self.samples.append(Sample(g, k, out.assignment.copy(), ks.astype(np.int64),
                                       self.seed, step, start))
        return Coordination(out.assignment, out.messages, out.packets, out.rounds,
                            out.converged, out.wall_s)


def episode_samples(cfg: ScenarioCfg, seed: int, steps: int | None = None) -> list[Sample]:
    """The samples of one `random_k` episode (the same episode as `swarm sim`)."""
    coord = Labelling(cfg, seed)
    Episode(cfg, seed, coord, algo=ALGO, steps=steps).run()
    return coord.samples


def save_samples(path: Path, samples: Sequence[Sample]) -> None:
    arrays: dict[str, np.ndarray] = {"count": np.array(len(samples))}
    for j, s in enumerate(samples):
        for name in FIELDS:
            arrays[f"{j}.{name}"] = getattr(s.graph, name)
        arrays[f"{j}.k"], arrays[f"{j}.task"], arrays[f"{j}.ks"] = s.k, s.task, s.ks
        arrays[f"{j}.where"] = np.array([s.seed, s.step, STARTS.index(s.start)])
    np.savez_compressed(path, **arrays)  # type: ignore[arg-type]


def load_samples(path: Path) -> list[Sample]:
    with np.load(path) as z:
        out = []
        for j in range(int(z["count"])):
            g = NacGraph(*(z[f"{j}.{name}"] for name in FIELDS))
            seed, step, start = (int(x) for x in z[f"{j}.where"])
            out.append(Sample(g, z[f"{j}.k"], z[f"{j}.task"], z[f"{j}.ks"], seed, step,
                              STARTS[start]))
    return out


def load_dir(data_dir: Path) -> tuple[dict[str, Any], dict[int, list[Sample]]]:
    """(data.json, {episode seed: samples}) of a folder `swarm nac data` wrote."""
    meta_path = data_dir / "data.json"
    if not meta_path.is_file():
        raise SwarmError(f"{data_dir} holds no NAC data (no data.json): run swarm nac data")
    meta = json.loads(meta_path.read_text())
    by_seed = {int(s): load_samples(data_dir / f"episode_{int(s):03d}.npz")
               for s in meta["seeds"]}
    return meta, by_seed


def _job(args: tuple[ScenarioCfg, int, int | None, str]) -> tuple[int, int]:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    cfg, seed, steps, out = args
    samples = episode_samples(cfg, seed, steps)
    save_samples(Path(out) / f"episode_{seed:03d}.npz", samples)
    return seed, len(samples)


def make_data(cfg: ScenarioCfg, seeds: Sequence[int], steps: int | None, out: Path,
              jobs: int = 1, command: str = "", bar: Any = None) -> dict[str, Any]:
    """Run the episodes (over `jobs` processes), write their samples and data.json."""
    out.mkdir(parents=True, exist_ok=True)
    work = [(cfg, s, steps, str(out)) for s in seeds]
    counts: dict[int, int] = {}
    if jobs <= 1:
        results: Any = map(_job, work)
        for seed, n in results:
            counts[seed] = n
            if bar is not None:
                bar.update(1)
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for seed, n in pool.map(_job, work):
                counts[seed] = n
                if bar is not None:
                    bar.update(1)
    meta = {"format": "nac-data/1", "scenario": cfg.name, "seeds": list(seeds),
            "steps": steps or cfg.world.steps, "algo": ALGO, "samples": counts,
            "fingerprint": fingerprint(), "command": command}
    (out / "data.json").write_text(json.dumps(meta, indent=1) + "\n")
    return meta


def scenario(name: str, quick: bool) -> ScenarioCfg:
    cfg = load_scenario(name)
    return cfg.scaled(24) if quick else cfg


__all__ = ["ALGO", "FIELDS", "K_LEVELS", "STARTS", "Labelling", "Sample", "episode_samples",
           "fingerprint", "load_dir", "load_samples", "make_data", "quantise_k",
           "save_samples", "scenario"]

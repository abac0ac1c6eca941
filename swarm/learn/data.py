"""NAC's training data (paper section III.C): the coalition problems of dynamic episodes,
labelled per robot with the chain budget it needs and the task of a good assignment.

`swarm nac data` runs episodes of a scenario driven by KS-COAL with k = 4 for every robot
(the episode is exactly `swarm sim --algo ks4`); at every coordination trigger it keeps
the problem's graph (swarm/nac/graph.py) twice, built on the assignment the team executed
before the trigger (what the agents see, the trigger's real start) and on the all-idle
assignment (a team that starts from nothing, as the static bench does). Each graph is
labelled from a solve that starts where the graph is built (`swarm.coalition.klabel`,
which `swarm bench accel`'s oracles read too):

- both K labels of `swarm.coalition.klabel.LABELS` per robot: `chain` (the longest
  improving chain it took part in) and `counterfactual` (those capped where a shorter
  budget loses no utility); training picks one (`--label`);
- the task it has in the best assignment known for the trigger (nu*), or -1 for idle: of
  the two k = 4 solves, the one with the higher team utility (`best_solve`). KS4 is the
  deepest search the family has, and the two starts are where NAC is asked to begin.
  Each graph also keeps its own start's solve and both utilities, for the other Init
  label training may read (`INIT_LABELS`, `init_label`): `level`, the graph's own solve
  wherever the team values it level with the best known (within `LEVEL`), else the best.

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

from swarm.coalition.klabel import CHAIN_K, DEFAULT_LABEL, K_LEVELS, LABELS, k_labels
from swarm.coalition.result import SolveResult
from swarm.config import ScenarioCfg, load_scenario
from swarm.episode import Coordination, Episode, InProcess
from swarm.errors import SwarmError
from swarm.fingerprint import behaviour_fingerprint
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.nac.graph import NacGraph, team_graph

ALGO = f"ks{CHAIN_K}"  # the episodes' driver: the labelling solve from the real start
FORMAT = "nac-data/3"  # 3: both K labels per start, the Init label the best of both solves
STARTS = ("previous", "idle")
# the Init labels training may read: "best", the best known of the trigger's two solves, for
# both of its graphs; "level", the graph's own start's solve where its utility is within
# LEVEL (relative) of the best known, else the best known (`init_label`)
INIT_LABELS = ("best", "level")
DEFAULT_INIT = "best"
LEVEL = 0.005
FIELDS = ("robots", "tasks", "robot_type", "task_kind", "edge_robot", "edge_task", "edge_attr",
          "robot_init", "task_init", "robot_k")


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
    labels: dict[str, np.ndarray]  # K label name -> (R,) k* in {1, 2, 3}
    task: np.ndarray  # (R,) task vertex of nu*, -1 idle
    seed: int
    step: int
    start: str = "previous"  # the assignment the graph is built on: "previous" or "idle"
    label: str = DEFAULT_LABEL  # the K label `k` is
    # the solve from the graph's own start: its assignment and (own, best known) utilities
    own_task: np.ndarray | None = None
    utilities: tuple[float, float] | None = None

    @property
    def k(self) -> np.ndarray:
        """(R,) the K label training reads (`label`)."""
        return self.labels[self.label]


class Labelling(InProcess):
    """`InProcess` with KS4 that labels each trigger's problem from both starts."""

    def __init__(self, cfg: ScenarioCfg, seed: int) -> None:
        super().__init__(cfg, ALGO, seed)
        self.samples: list[Sample] = []

    def coordinate(self, step: int, trigger: int, problem: CoalitionProblem,
                   team: TeamUtility) -> Coordination:
        c = self.cfg.coordination
        idle = np.full(problem.n_robots, IDLE, dtype=np.int64)
        graphs, solves = [], []
        for start, assign in (("previous", problem.initial), ("idle", idle)):
            lab = k_labels(problem, team, assign, rounds=c.rounds, budget=c.chains_per_round)
            # the team graph's task vertices are the problem's tasks, in order
            graphs.append((start, team_graph(problem, assign, team),
                           {"chain": lab.chain, "counterfactual": lab.counterfactual}))
            solves.append(lab.solve)
        top = best_solve(solves)
        best = top.assignment
        for (start, graph, labels), own in zip(graphs, solves, strict=True):
            self.samples.append(Sample(graph, labels, best.copy(), self.seed, step, start,
                                       own_task=own.assignment.copy(),
                                       utilities=(own.utility, top.utility)))
        real = solves[0]  # the episode goes on as `swarm sim --algo ks4` does
        return Coordination(real.assignment, real.messages, real.packets, real.rounds,
                            real.converged, real.wall_s)


def best_solve(solves: Sequence[SolveResult]) -> SolveResult:
    """The KS4 solve of a trigger with the highest team utility among its starts (the
    first on a tie, the real start): its assignment is the trigger's Init label, so both
    graphs of a trigger learn the best assignment known for it, whichever start they are
    built on."""
    return max(solves, key=lambda r: r.utility)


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
        for name, k in s.labels.items():
            arrays[f"{j}.k_{name}"] = k
        arrays[f"{j}.task"] = s.task
        arrays[f"{j}.where"] = np.array([s.seed, s.step, STARTS.index(s.start)])
        if s.own_task is not None and s.utilities is not None:
            arrays[f"{j}.own_task"] = s.own_task
            arrays[f"{j}.utilities"] = np.array(s.utilities, dtype=np.float64)
    np.savez_compressed(path, **arrays)  # type: ignore[arg-type]


def init_label(best: np.ndarray, own: np.ndarray, own_u: float, best_u: float,
               init: str) -> np.ndarray:
    """A graph's Init label (`INIT_LABELS`): the best known, or with "level" its own
    start's solve where the team values it level with the best known (within LEVEL)."""
    if init == "level" and own_u >= best_u - LEVEL * abs(best_u):
        return own
    return best


def load_samples(path: Path, label: str = DEFAULT_LABEL, init: str = DEFAULT_INIT,
                 ) -> list[Sample]:
    """The samples of one episode file, reading K label `label` as their `k` and Init
    label `init` (`INIT_LABELS`) as their `task`."""
    if label not in LABELS:
        raise SwarmError(f"unknown K label {label!r} (one of {', '.join(LABELS)})")
    if init not in INIT_LABELS:
        raise SwarmError(f"unknown Init label {init!r} (one of {', '.join(INIT_LABELS)})")
    with np.load(path) as z:
        out = []
        for j in range(int(z["count"])):
            g = NacGraph(*(z[f"{j}.{name}"] for name in FIELDS))
            seed, step, start = (int(x) for x in z[f"{j}.where"])
            labels = {name: z[f"{j}.k_{name}"] for name in LABELS}
            task = best = z[f"{j}.task"]
            own, utilities = None, None
            if f"{j}.own_task" in z.files:
                own = z[f"{j}.own_task"]
                own_u, best_u = (float(u) for u in z[f"{j}.utilities"])
                utilities = (own_u, best_u)
                task = init_label(best, own, own_u, best_u, init)
            elif init != DEFAULT_INIT:
                raise SwarmError(f"{path} keeps no per-start solves (made before they were "
                                 f"kept): run swarm nac data again for Init label {init!r}")
            out.append(Sample(g, labels, task, seed, step, STARTS[start], label,
                              own_task=own, utilities=utilities))
    return out


def load_dir(data_dir: Path, label: str = DEFAULT_LABEL, init: str = DEFAULT_INIT,
             ) -> tuple[dict[str, Any], dict[int, list[Sample]]]:
    """(data.json, {episode seed: samples}) of a folder `swarm nac data` wrote, each
    sample's `k` its K label `label` and its `task` its Init label `init`."""
    meta = _meta(data_dir)
    if meta.get("format") != FORMAT:
        raise SwarmError(f"{data_dir} holds NAC data of format {meta.get('format')!r}, not "
                         f"{FORMAT}: run swarm nac data again")
    by_seed = {int(s): load_samples(data_dir / f"episode_{int(s):03d}.npz", label, init)
               for s in meta["seeds"]}
    return meta, by_seed


def _job(args: tuple[ScenarioCfg, int, int | None, str]) -> tuple[int, int]:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    cfg, seed, steps, out = args
    samples = episode_samples(cfg, seed, steps)
    save_samples(Path(out) / f"episode_{seed:03d}.npz", samples)
    return seed, len(samples)


def make_data(cfg: ScenarioCfg, seeds: Sequence[int], steps: int | None, out: Path,
              jobs: int = 1, command: str = "", bar: Any = None,
              quick: bool = False) -> dict[str, Any]:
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
    meta = {"format": FORMAT, "scenario": cfg.name, "quick": quick, "seeds": list(seeds),
            "steps": steps or cfg.world.steps, "algo": ALGO, "samples": counts,
            "fingerprint": fingerprint(), "command": command}
    (out / "data.json").write_text(json.dumps(meta, indent=1) + "\n")
    return meta


def scenario(name: str, quick: bool) -> ScenarioCfg:
    cfg = load_scenario(name)
    return cfg.scaled(24) if quick else cfg


def data_scenario(data_dir: Path) -> ScenarioCfg:
    """The scenario a data folder's episodes ran (as `swarm nac data` was told)."""
    meta = _meta(data_dir)
    return scenario(str(meta["scenario"]), bool(meta.get("quick", False)))


def _meta(data_dir: Path) -> dict[str, Any]:
    """The data.json of a folder `swarm nac data` wrote."""
    meta_path = data_dir / "data.json"
    if not meta_path.is_file():
        raise SwarmError(f"{data_dir} holds no NAC data (no data.json): run swarm nac data")
    meta: dict[str, Any] = json.loads(meta_path.read_text())
    return meta


__all__ = [
    "ALGO",
    "DEFAULT_INIT",
    "FIELDS",
    "FORMAT",
    "INIT_LABELS",
    "K_LEVELS",
    "LABELS",
    "LEVEL",
    "STARTS",
    "Labelling",
    "Sample",
    "best_solve",
    "data_scenario",
    "episode_samples",
    "fingerprint",
    "init_label",
    "load_dir",
    "load_samples",
    "make_data",
    "save_samples",
    "scenario",
]

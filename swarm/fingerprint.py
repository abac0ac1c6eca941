"""What a shipped learned model was trained against: a digest of what its inputs *are*.

A model (NAC, the RL policy) carries the fingerprint of the code that made its training
inputs; a test compares it with the code's, so a change to what a feature or observation
means fails until the model is trained again. The digest is of behaviour, not of source:
the coalition problems that `problem_from_view` builds from a fixed set of recorded team
views (`REFERENCE`, views of the default scenario), each problem in its file form (robots,
capable sets, radio graph, every task's utility parameters), task utilities of some of
its coalitions in float64 (`utility_probe`) and the model's own inputs on it (`features`:
NAC's graph features, the RL observations). A refactor that computes the same values leaves it as it was; a change of one
bit in a feature changes it.

The recorded views are inputs, like a test's data: `python -m swarm.fingerprint --record`
writes them again (only when the view's wire format changes; then check that the shipped
models' fingerprints still match before and after, or retrain).
"""
from __future__ import annotations

import argparse
import hashlib
import json
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import msgpack
import numpy as np

if TYPE_CHECKING:
    from swarm.model.problem import CoalitionProblem
    from swarm.model.team import TeamUtility

REFERENCE = Path(__file__).with_name("fingerprint_views.msgpack")
SCENARIO = "default"
# (seed, steps) of the default scenario whose team views are recorded: the start, steps
# with captures and resources under way, and the last steps of a 60-step run
CASES: tuple[tuple[int, tuple[int, ...]], ...] = ((0, (0, 12, 30, 59)), (1, (5, 40)))

Features = Callable[["CoalitionProblem", "TeamUtility"], Iterable[np.ndarray]]


def reference_problems() -> Iterator[tuple[CoalitionProblem, TeamUtility]]:
    """The problem (and its utility) of each recorded view, as an agent builds it."""
    from swarm.config import load_scenario
    from swarm.model.team import TeamUtility
    from swarm.protocol.codec import decode
    from swarm.protocol.messages import TeamView
    from swarm.protocol.views import from_wire, tasks_of
    from swarm.tasks.build import problem_from_view

    cfg = load_scenario(SCENARIO)
    for data in msgpack.unpackb(REFERENCE.read_bytes()):
        msg = decode(data)
        if not isinstance(msg, TeamView):
            raise TypeError(f"{REFERENCE} holds something that is not a team view")
        problem = problem_from_view(from_wire(msg), cfg, previous=tasks_of(msg))
        yield problem, TeamUtility(problem)


def behaviour_fingerprint(features: Features) -> str:
    """12 hex digits over each reference problem's file form and `features` of it (every
    array with its dtype and shape)."""
    from swarm.model.problem import problem_to_json

    h = hashlib.sha256()
    for problem, team in reference_problems():
        h.update(json.dumps(problem_to_json(problem), sort_keys=True).encode())
        for a in [utility_probe(problem, team), *features(problem, team)]:
            a = np.ascontiguousarray(a)
            h.update(f"{a.dtype.str}{a.shape}".encode() + a.tobytes())
    return h.hexdigest()[:12]


def utility_probe(problem: CoalitionProblem, team: TeamUtility) -> np.ndarray:
    """f_m, in float64, of every task's coalition in the problem's initial assignment and
    of the first 1..4 robots capable of it (a model's features may round utilities to
    float32; what the solvers it starts see may not change either)."""
    coalitions = team.coalitions(problem.initial)
    capable = [[i for i, r in enumerate(problem.robots) if m in r.tasks]
               for m in range(problem.n_tasks)]
    out = []
    for m in range(problem.n_tasks):
        out.append(team.f(m, tuple(coalitions[m])) if coalitions[m] else 0.0)
        out.extend(team.f(m, tuple(capable[m][:n])) for n in range(1, 5)
                   if n <= len(capable[m]))
    return np.array(out, dtype=np.float64)


def record(path: Path = REFERENCE) -> int:
    """Run the reference episodes (GreedyNE coordinating) and write their views at CASES."""
    from swarm.config import load_scenario
    from swarm.episode import Episode, InProcess
    from swarm.model.problem import IDLE
    from swarm.protocol.codec import encode
    from swarm.protocol.views import to_wire

    cfg = load_scenario(SCENARIO)
    out = []
    for seed, steps in CASES:
        ep = Episode(cfg, seed, InProcess(cfg, "greedy_ne", seed), algo="greedy_ne",
                     steps=max(steps) + 1)
        for step in range(max(steps) + 1):
            previous = dict(ep.tasks_by_id)
            sensed = ep.sense()
            if step in steps:
                prev = np.array([previous.get(int(i), IDLE) for i in sensed.view.ids],
                                dtype=np.int64)
                out.append(encode(to_wire(sensed.view, prev, sensed.trigger)))
            assign = sensed.problem.initial
            if sensed.trigger >= 0:
                assign = ep.coordinate(step, sensed.trigger, sensed.problem, sensed.team)
            ep.advance(sensed, assign)
    path.write_bytes(msgpack.packb(out))
    return len(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m swarm.fingerprint", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--record", action="store_true", help=f"write {REFERENCE.name} again")
    args = ap.parse_args(argv)
    if args.record:
        print(f"wrote {record()} views to {REFERENCE}")
    from swarm.learn.data import fingerprint as nac
    from swarm.rl.policy import fingerprint as rl
    print(f"NAC features {nac()}, RL observations {rl()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

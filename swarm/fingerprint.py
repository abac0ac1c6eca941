"""What a shipped learned model was trained against: a digest of what its inputs *are*.

A model (NAC, the RL policy) carries the fingerprint of the code that made its training
inputs; a test compares it with the code's, so a change to what a feature or observation
means fails until the model is trained again. The digest is of behaviour, not of source:
the coalition problems that `problem_from_view` builds from a fixed set of recorded team
views (`REFERENCE`, views of the default scenario), each problem in its file form (robots,
capable sets, radio graph, every task's utility parameters), task utilities of some of
its coalitions in float64 (`utility_probe`) and the model's own inputs on it (`features`:
NAC's graph features, the RL observations), floats to 10 significant digits (5 for the
float32 features). A refactor that computes the same values leaves it as it was, and so
does a difference in the last bits of a sum from one processor to another; a change of a
feature or a probed utility beyond that changes it.

The recorded views are inputs, like a test's data: `python -m swarm.learn.fingerprints
--record` writes them again (only when the view's wire format changes; then check that the
shipped models' fingerprints still match before and after, or retrain).
"""
from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import msgpack
import numpy as np

from swarm.config import load_scenario
from swarm.model.problem import CoalitionProblem, problem_to_json
from swarm.model.team import TeamUtility
from swarm.protocol.codec import decode
from swarm.protocol.messages import TeamView
from swarm.protocol.views import from_wire, tasks_of
from swarm.tasks.build import problem_from_view

REFERENCE = Path(__file__).with_name("fingerprint_views.msgpack")
SCENARIO = "default"
# (seed, steps) of the default scenario whose team views are recorded: the start, steps
# with captures and resources under way, and the last steps of a 60-step run
CASES: tuple[tuple[int, tuple[int, ...]], ...] = ((0, (0, 12, 30, 59)), (1, (5, 40)))

Features = Callable[[CoalitionProblem, TeamUtility], Iterable[np.ndarray]]


def reference_problems() -> Iterator[tuple[CoalitionProblem, TeamUtility]]:
    """The problem (and its utility) of each recorded view, as an agent builds it."""
    cfg = load_scenario(SCENARIO)
    for data in msgpack.unpackb(REFERENCE.read_bytes()):
        msg = decode(data)
        if not isinstance(msg, TeamView):
            raise TypeError(f"{REFERENCE} holds something that is not a team view of this "
                            f"code (record it again: python -m swarm.learn.fingerprints --record)")
        problem = problem_from_view(from_wire(msg), cfg, previous=tasks_of(msg))
        yield problem, TeamUtility(problem)


# significant digits a float keeps in the digest: the last bits of a sum differ between
# processors (numpy's SIMD paths), and such differences must not make a model stale
DIGITS = {"f8": 10, "f4": 5}


def behaviour_fingerprint(features: Features) -> str:
    """12 hex digits over each reference problem's file form and `features` of it (every
    array with its dtype and shape; floats to `DIGITS` significant digits)."""
    h = hashlib.sha256()
    for problem, team in reference_problems():
        h.update(json.dumps(_rounded(problem_to_json(problem)), sort_keys=True).encode())
        for a in [utility_probe(problem, team), *features(problem, team)]:
            h.update(_array_bytes(np.asarray(a)))
    return h.hexdigest()[:12]


def _array_bytes(a: np.ndarray) -> bytes:
    head = f"{a.dtype.str}{a.shape}".encode()
    if a.dtype.kind != "f":
        return head + np.ascontiguousarray(a).tobytes()
    digits = DIGITS["f4" if a.dtype.itemsize <= 4 else "f8"]
    return head + " ".join(f"{x:.{digits}g}" for x in a.ravel().tolist()).encode()


def _rounded(obj: Any) -> Any:
    """A JSON-able object with its floats to `DIGITS["f8"]` significant digits."""
    if isinstance(obj, float):
        return float(f"{obj:.{DIGITS['f8']}g}")
    if isinstance(obj, dict):
        return {k: _rounded(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_rounded(v) for v in obj]
    return obj


def utility_probe(problem: CoalitionProblem, team: TeamUtility) -> np.ndarray:
    """f_m, in float64, of every task's coalition in the problem's initial assignment and
    of the first 1..4 robots capable of it (the models' features are float32, which can
    hide a change of the float64 utilities that the solvers they start work with)."""
    coalitions = team.coalitions(problem.initial)
    capable = [[i for i, r in enumerate(problem.robots) if m in r.tasks]
               for m in range(problem.n_tasks)]
    out = []
    for m in range(problem.n_tasks):
        out.append(team.f(m, tuple(coalitions[m])) if coalitions[m] else 0.0)
        out.extend(team.f(m, tuple(capable[m][:n])) for n in range(1, 5)
                   if n <= len(capable[m]))
    return np.array(out, dtype=np.float64)

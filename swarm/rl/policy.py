"""The RL baseline's shared policy in numpy: the network `swarm rl train` exports, run by
every robot on its own observation (swarm.rl.observe). No torch: agents load this.

The file (`.npz`, format `FORMAT`) holds the actor's layers `w0, b0, ..., w{L-1}, b{L-1}`
(tanh between layers, logits out, one per action: idle, then the robot's capable-task
slots) and `meta_json`: the format, `slots`, `side` (the workspace side the positions are
divided by), the observation fingerprint (`fingerprint()`) and the training report.

At run time a robot takes the most likely action among its valid ones (idle or a task it
can do); in training actions are sampled from the same masked softmax.
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from swarm import fingerprint as fp
from swarm import numerics as nm
from swarm.config import ScenarioCfg, load_scenario
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.rl.observe import obs_size, observe, valid_actions

FORMAT = "rl-npz/1"
SHIPPED = Path(__file__).with_name("rl.npz")
_LOADED: dict[Path, RlPolicy] = {}


def slots_of(cfg: ScenarioCfg) -> int:
    """The most tasks a robot of `cfg` can be capable of (a policy's slots): `max_explore`
    for a SCOUT, `max_capture + max_defend` for a SWAT."""
    return max(cfg.tasks.max_explore, cfg.tasks.max_capture + cfg.tasks.max_defend)


def fingerprint() -> str:
    """12 hex digits: the observations of the reference problems (swarm.fingerprint) with
    the default scenario's slots and side, so what an observation means -- the observation,
    the utilities, the tasks -- and not how it is computed."""
    cfg = load_scenario(fp.SCENARIO)
    slots, side = slots_of(cfg), cfg.world.size
    return fp.behaviour_fingerprint(lambda problem, team: [observe(problem, team, slots, side)])


class RlPolicy:
    """The exported actor: `logits`, `probabilities`, `act`."""

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray]], meta: dict[str, Any]) -> None:
        # float64 with swarm.numerics' fixed-order products: the same bits on every processor
        self.layers = [(np.asarray(w, dtype=np.float64), np.asarray(b, dtype=np.float64))
                       for w, b in layers]
        self.meta = meta
        self.slots = int(meta["slots"])
        self.side = float(meta["side"])
        if self.layers[0][0].shape[0] != obs_size(self.slots) or \
                self.layers[-1][0].shape[1] != 1 + self.slots:
            raise ValueError(f"layer shapes {[w.shape for w, _ in self.layers]} do not fit "
                             f"{self.slots} slots")

    @classmethod
    def load(cls, path: str | Path) -> RlPolicy:
        """Read a file `save` wrote; ValueError (one line) for one that is not such a file
        (OSError if it cannot be read)."""
        try:
            with np.load(path, allow_pickle=False) as f:
                arrays = {k: f[k] for k in f.files}
            doc = json.loads(str(arrays.pop("meta_json")))
            if not isinstance(doc, dict) or doc.get("format") != FORMAT:
                raise ValueError(f"format {doc.get('format') if isinstance(doc, dict) else doc!r}")
            n = len(arrays) // 2
            layers = [(arrays[f"w{i}"], arrays[f"b{i}"]) for i in range(n)]
            if not layers:
                raise ValueError("no layers")
            return cls(layers, doc["meta"])
        except FileNotFoundError:
            raise
        except (ValueError, KeyError, TypeError, zipfile.BadZipFile, EOFError) as e:
            raise ValueError(f"{path} is not a {FORMAT} policy file ({type(e).__name__}: "
                             f"{e})") from None

    def save(self, path: str | Path) -> None:
        arrays: dict[str, Any] = {}
        for i, (w, b) in enumerate(self.layers):
            arrays[f"w{i}"], arrays[f"b{i}"] = w, b
        arrays["meta_json"] = np.array(json.dumps({"format": FORMAT, "meta": self.meta}))
        with open(path, "wb") as f:
            np.savez_compressed(f, **arrays)

    def logits(self, obs: np.ndarray) -> np.ndarray:
        """(n, 1 + slots) float64 raw logits of (n, obs_size) observations."""
        x = np.asarray(obs, dtype=np.float64).reshape(-1, obs_size(self.slots))
        for i, (w, b) in enumerate(self.layers):
            x = nm.matmul(x, w) + b
            if i < len(self.layers) - 1:
                x = nm.tanh(x)
        return x

    def probabilities(self, obs: np.ndarray) -> np.ndarray:
        """(n, 1 + slots) the masked softmax: 0 on invalid actions."""
        z = np.where(valid_actions(obs, self.slots), self.logits(obs), -np.inf)
        z = nm.exp(z - z.max(axis=1, keepdims=True))
        return z / z.sum(axis=1, keepdims=True)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(n,) actions: the most likely valid one (the first of equals)."""
        z = np.where(valid_actions(obs, self.slots), self.logits(obs), -np.inf)
        return np.argmax(z, axis=1).astype(np.int64)

    def sample(self, obs: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """((n,) actions drawn from `probabilities`, (n,) their log-probabilities): how
        training explores."""
        p = self.probabilities(obs)
        u = rng.random((len(p), 1))
        act = np.minimum((np.cumsum(p, axis=1) < u).sum(axis=1), p.shape[1] - 1)
        rows = np.arange(len(p))
        off = p[rows, act] == 0.0  # u beyond the rounded total: the likeliest instead
        act[off] = p[off].argmax(axis=1)
        return act.astype(np.int64), nm.log(p[np.arange(len(p)), act])


def load_policy(path: str | Path | None = None) -> RlPolicy:
    """The policy at `path` (default: the shipped one), loaded once per process."""
    p = (Path(path) if path is not None else SHIPPED).resolve()
    policy = _LOADED.get(p)
    if policy is None:
        if not p.is_file():
            raise FileNotFoundError(
                f"no RL policy at {p}" + (" (none is shipped in this checkout: train one "
                                         "with swarm rl train)" if path is None else ""))
        policy = _LOADED[p] = RlPolicy.load(p)
    return policy


def to_assignment(problem: CoalitionProblem, actions: np.ndarray) -> np.ndarray:
    """(n_robots,) task index or IDLE of each robot's action (0 idle, s the s-th capable
    task; a slot the robot does not have means idle)."""
    out = np.full(problem.n_robots, IDLE, dtype=np.int64)
    for k, (r, a) in enumerate(zip(problem.robots, actions)):
        if 1 <= a <= len(r.tasks):
            out[k] = r.tasks[int(a) - 1]
    return out


def plan(problem: CoalitionProblem, policy: RlPolicy,
         team: TeamUtility | None = None) -> np.ndarray:
    """Every robot's task as the policy chooses it from the robot's own observation."""
    team = team or TeamUtility(problem)
    obs = observe(problem, team, policy.slots, policy.side)
    return to_assignment(problem, policy.act(obs))


__all__ = ["FORMAT", "SHIPPED", "RlPolicy", "fingerprint", "load_policy", "plan", "slots_of",
           "to_assignment"]

"""The learned models' reference views (swarm.fingerprint): record them, print the
fingerprints of this code.

    python -m swarm.learn.fingerprints [--record]

`--record` runs the reference episodes (`swarm.fingerprint.CASES` of the default scenario,
GreedyNE coordinating) and writes their team views, as the world server publishes them,
to `swarm/fingerprint_views.msgpack`; without it, the NAC and RL fingerprints of this code
are printed (compare them with the shipped models': docs/nac.md and docs/rl.md,
"Retraining")."""
from __future__ import annotations

import argparse
from pathlib import Path

import msgpack

from swarm.config import ScenarioCfg, load_scenario
from swarm.episode import Episode, InProcess
from swarm.fingerprint import CASES, REFERENCE, SCENARIO
from swarm.learn.data import fingerprint as nac_fingerprint
from swarm.model.problem import CoalitionProblem
from swarm.protocol.codec import encode
from swarm.protocol.views import published
from swarm.rl.policy import fingerprint as rl_fingerprint
from swarm.world.view import DefenderView


class _Recorder(InProcess):
    """GreedyNE in-process, keeping the encoded team view of each step in `steps`."""

    def __init__(self, cfg: ScenarioCfg, seed: int, steps: tuple[int, ...]) -> None:
        super().__init__(cfg, "greedy_ne", seed)
        self.steps, self.views = steps, list[bytes]()

    def begin(self, step: int, view: DefenderView, problem: CoalitionProblem, trigger: int,
              previous: dict[int, int]) -> None:
        if step in self.steps:
            self.views.append(encode(published(view, previous, trigger)))


def record(path: Path = REFERENCE) -> int:
    """Run the reference episodes and write their views at CASES."""
    cfg = load_scenario(SCENARIO)
    out: list[bytes] = []
    for seed, steps in CASES:
        recorder = _Recorder(cfg, seed, steps)
        Episode(cfg, seed, recorder, algo="greedy_ne", steps=max(steps) + 1).run()
        out += recorder.views
    path.write_bytes(msgpack.packb(out))
    return len(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m swarm.learn.fingerprints", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--record", action="store_true", help=f"write {REFERENCE.name} again")
    args = ap.parse_args(argv)
    if args.record:
        print(f"wrote {record()} views to {REFERENCE}")
    print(f"NAC features {nac_fingerprint()}, RL observations {rl_fingerprint()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

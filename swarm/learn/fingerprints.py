"""The learned models' reference views (swarm.fingerprint): record them, print the
fingerprints of this code.

    python -m swarm.learn.fingerprints [--record]

`--record` runs the reference episodes (`swarm.fingerprint.CASES` of the default scenario,
GreedyNE coordinating) and writes their team views to `swarm/fingerprint_views.msgpack`;
without it, the NAC and RL fingerprints of this code are printed (compare them with the
shipped models': docs/nac.md and docs/rl.md, "Retraining")."""
from __future__ import annotations

import argparse
from pathlib import Path

import msgpack
import numpy as np

from swarm.config import load_scenario
from swarm.episode import Episode, InProcess
from swarm.fingerprint import CASES, REFERENCE, SCENARIO
from swarm.learn.data import fingerprint as nac_fingerprint
from swarm.model.problem import IDLE
from swarm.protocol.codec import encode
from swarm.protocol.views import to_wire
from swarm.rl.policy import fingerprint as rl_fingerprint


def record(path: Path = REFERENCE) -> int:
    """Run the reference episodes (GreedyNE coordinating) and write their views at CASES."""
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

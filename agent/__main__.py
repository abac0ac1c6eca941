"""`python -m agent --id I [--target]`: one robot's agent on its own (`swarm up` starts
them too): a defender's, or with `--target` a TARGET robot's (agent/target.py).

Set OPENBLAS_NUM_THREADS=1 (and OMP_NUM_THREADS=1) in the environment of agents you start
by hand: numpy would otherwise start a thread pool in each.
"""
from __future__ import annotations

import argparse
import sys


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agent", description="run one robot's agent")
    p.add_argument("--id", type=int, required=True, help="the robot's world id")
    p.add_argument("--target", action="store_true",
                   help="a TARGET robot (the world server runs with --targets agents)")
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="this host's Zenoh router")
    p.add_argument("--run", default="swarm", help="run id: the keys are swarm/<run>/...")
    p.add_argument("--timeout", type=float, default=60.0,
                   help="seconds without a word from the world server before leaving")
    p.add_argument("--stats-dir", default=None, help="write agent-<id>.json here at the end")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.id < 0:
        print("error: --id must be >= 0", file=sys.stderr)
        return 2
    from agent.runtime import main_process, single_threaded

    single_threaded()
    if args.target:
        from agent import target

        return target.main_process(args.id, [args.connect], args.run, args.timeout,
                                   args.stats_dir)
    return main_process(args.id, [args.connect], args.run, args.timeout, args.stats_dir)


if __name__ == "__main__":
    sys.exit(main())

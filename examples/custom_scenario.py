"""Run in-process episodes of a scenario of your own, written as a TOML file.

Shows: `swarm.load_scenario` on a path (examples/scenarios/small.toml, a cut-down copy of
swarm/scenarios/default.toml; the keys are the fields of swarm/config.py, and an unknown
or ill-typed key is refused with its dotted name), `cfg.scaled(n)` (the same team mix
with n robots in all), and `swarm.run_episode`, the whole simulation in this process with
the coalition algorithm over an in-memory network, and its `EpisodeResult`.

    .venv/bin/python examples/custom_scenario.py
    .venv/bin/python examples/custom_scenario.py -n 20 -t 15 -a greedy_ne -s 3
    .venv/bin/python examples/custom_scenario.py path/to/your.toml --seeds 3

The score of an episode is captures (targets caught by SWAT robots) minus taken
(resources the targets reached); utility is the team utility rho summed over the steps.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import swarm

HERE = Path(__file__).resolve().parent
DEFAULT_SCENARIO = HERE / "scenarios" / "small.toml"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description="run in-process episodes of a TOML scenario")
    p.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO),
                   help="a scenario TOML path or a shipped name "
                        f"({', '.join(swarm.scenario_names())}); default: %(default)s")
    p.add_argument("-a", "--algo", default="ks2",
                   help=f"coalition algorithm, of: {', '.join(swarm.ALGORITHMS)} "
                        "(default: %(default)s)")
    p.add_argument("-n", "--robots", type=int, default=None,
                   help="scale the team mix to this many robots in all (cfg.scaled)")
    p.add_argument("-t", "--steps", type=int, default=None,
                   help="steps per episode (default: the scenario's world.steps)")
    p.add_argument("-s", "--seed", type=int, default=0, help="first seed (default: 0)")
    p.add_argument("--seeds", type=int, default=2,
                   help="episodes to run, seeds seed, seed+1, ... (default: %(default)s)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.algo not in swarm.ALGORITHMS:
        print(f"error: unknown algorithm {args.algo!r} (known: {', '.join(swarm.ALGORITHMS)})")
        return 2
    try:
        cfg = swarm.load_scenario(args.scenario)
        if args.robots is not None:
            cfg = cfg.scaled(args.robots)
    except swarm.SwarmError as e:  # unknown key, bad value, too few robots...
        print(f"error: {e}")
        return 2
    steps = cfg.world.steps if args.steps is None else args.steps
    print(f"scenario {cfg.name!r}: {cfg.swat.count} SWAT + {cfg.scout.count} SCOUT defenders, "
          f"{cfg.target.count} TARGET intruders, {cfg.world.size:g} m x {cfg.world.size:g} m, "
          f"{steps} steps, coordination every {cfg.coordination.period} steps by {args.algo}")
    print(f"{'seed':>4}{'steps':>7}{'captures':>10}{'taken':>7}{'score':>7}{'utility':>10}"
          f"{'triggers':>10}{'messages':>10}{'wall s':>8}")
    for seed in range(args.seed, args.seed + args.seeds):
        try:
            res = swarm.run_episode(cfg, args.algo, seed, steps=steps)
        except swarm.SwarmError as e:  # e.g. exact on a step's problem too big to enumerate
            print(f"error: seed {seed}: {e}")
            return 2
        print(f"{seed:>4}{res.steps:>7}{res.captures:>10}{res.taken:>7}{res.score:>7}"
              f"{res.utility:>10.3f}{res.triggers:>10}{res.messages:>10}{res.wall_s:>8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

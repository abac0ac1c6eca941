"""`swarm rl train`: the paper's RL baseline, a policy shared by all robots trained with PPO
on the PettingZoo environment (docs/rl.md). Needs the `nac` extra (torch) and the `rl` extra
(pettingzoo); running the policy (`--algo rl`) needs neither."""
from __future__ import annotations

import argparse
import shlex
from pathlib import Path
from typing import Any

from swarm.commands import add_parser
from swarm.commands.common import positive
from swarm.errors import SwarmError

RL_EXTRAS = 'swarm rl train needs the nac and rl extras: pip install -e ".[nac,rl]"'


def register(sub: Any) -> dict[str, Any]:
    r = add_parser(sub, "rl")
    steps = r.add_subparsers(dest="rl", metavar="STEP", required=True)
    t = steps.add_parser("train", help="PPO on the PettingZoo environment, one shared policy")
    t.add_argument("-o", "--output", required=True, help="the policy file (.npz)")
    t.add_argument("--scenario", default="default", help="a shipped scenario or a TOML file")
    t.add_argument("--episodes", type=positive, default=None,
                   help="training episodes (default 400; --quick: 4)")
    t.add_argument("--robots", type=positive, default=None,
                   help="the scenario's team mix scaled to this many robots")
    t.add_argument("--steps", type=positive, default=None, help="world steps per episode")
    t.add_argument("--jobs", type=positive, default=2,
                   help="episodes per iteration, one rollout process each")
    t.add_argument("--seed", type=int, default=0,
                   help="the initial weights and the episodes' seeds")
    t.add_argument("--quick", action="store_true",
                   help="a 12-robot team, 4 short episodes, a small network (tests)")
    return {"rl": cmd_rl}


def cmd_rl(args: argparse.Namespace) -> int:
    try:
        from swarm.learn.ppo import QUICK, RlConfig, train_policy
    except ImportError as e:
        raise SwarmError(f"{RL_EXTRAS} ({e})") from None
    given = {"scenario": args.scenario, "jobs": args.jobs, "seed": args.seed}
    for name in ("episodes", "robots", "steps"):
        if getattr(args, name) is not None:
            given[name] = getattr(args, name)
    cfg = RlConfig(**{**(QUICK if args.quick else {}), **given})
    out = Path(args.output)
    if out.suffix != ".npz":
        raise SwarmError(f"the policy file must end in .npz, got {out}")
    command = "swarm " + " ".join(shlex.quote(a) for a in args.argv)
    report = train_policy(cfg, out, command)
    last = report["curve"][-min(20, len(report["curve"])):]
    mean = sum(c["reward"] for c in last) / len(last)
    print(f"wrote {out}, {out.with_suffix('.png')} and {out.with_suffix('.json')}: "
          f"{len(report['curve'])} episodes in {report['wall_s']:.0f} s, mean reward of the "
          f"last {len(last)} {mean:.1f}")
    return 0

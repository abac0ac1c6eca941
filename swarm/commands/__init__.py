"""The subcommands of `swarm`, one module each (some hold several).

`COMMANDS` names each command's module and one-line help, so that `swarm --help` lists them
without importing any of them (a command module imports what its job needs: numpy, the
coalition code, zenoh); `swarm CMD` imports only CMD's module, whose `register(sub)` adds
its parsers (`add_parser` takes the help from here) and returns its handlers.
"""
from __future__ import annotations

import argparse
from typing import Any

COMMANDS: dict[str, tuple[str, str]] = {
    "solve": ("problem_cmds", "solve a coalition-problem file and print the assignment"),
    "check": ("problem_cmds", "validate a coalition-problem file and summarise it"),
    "scenarios": ("problem_cmds", "list the shipped scenarios"),
    "sim": ("sim_cmd", "run whole episodes in-process"),
    "snapshot": ("sim_cmd", "write the coalition problem of a simulation step"),
    "up": ("up_cmd", ("run the swarm on this host: router, world server, one process per "
                     "robot, Rerun bridge")),
    "router": ("up_cmd", "run a Zenoh router (one per host)"),
    "viz": ("up_cmd", "the Rerun bridge: log a running swarm"),
    "bench": ("bench_cmd", "the paper's experiments: static, dynamic, novel, accel, kpays"),
    "nac": ("nac_cmd", "NAC: training data, training, evaluation"),
    "rl": ("rl_cmd", "the RL baseline: train its shared policy"),
    "lab": ("lab_cmd", ("rehearse a deployment on one machine: one network namespace per "
                       "host (needs root)")),
    "credentials": ("credentials", ("per-team passwords and the router config that checks "
                                   "them (access control), for a deployment")),
    "fleet": ("fleet_cmd", ("a fake fleet: simulated robots speaking ROS 2 over rmw_zenoh's "
                           "keys (the rehearsal of --plant ros2)")),
    "export": ("fleet_cmd", ("a run directory's trajectory as an MCAP file (rosbag2 layout: "
                            "Foxglove, ros2 bag, Rerun)")),
}


# An example for each command's --help (its epilog), by its name after `swarm`.
EXAMPLES: dict[str, tuple[str, ...]] = {
    "solve": ("swarm solve examples/problems/three_robots.json --algo ks2",
              "swarm solve snap.json --algo nac --rounds 5 --json"),
    "check": ("swarm check examples/problems/three_robots.json",),
    "scenarios": ("swarm scenarios --json",),
    "sim": ("swarm sim --robots 40 --steps 50 --algo ks2", "swarm sim --seeds 0-9 --json"),
    "snapshot": ("swarm snapshot --scenario default --seed 1 --step 30 -o snap.json",),
    "up": ("swarm up --robots 40 --steps 50", "swarm up --viewer web --clock realtime",
           "swarm up --plant ros2 --fleet fake --robots 12"),
    "router": ("swarm router --listen tcp/0.0.0.0:7447 --connect tcp/10.0.0.2:7447",),
    "viz": ("swarm viz --connect tcp/127.0.0.1:7447 --run up-1234 --viewer web",),
    "bench": ("swarm bench dynamic --algos ks2,nac,greedy_ne --out results",),
    "bench static": ("swarm bench static --algos ks2,nac,greedy_ne --out results",),
    "bench dynamic": ("swarm bench dynamic --algos ks2,nac --seeds 0-9 --jobs 2 --out results",
                      "swarm bench dynamic --rounds 3 --algos nac,ks1,ks2 --out results/r3"),
    "bench novel": ("swarm bench novel --algos greedy_ne,nac --cases case1,case2 --out results",),
    "bench kpays": ("swarm bench kpays --seeds 0-4 --out results",),
    "bench accel": ("swarm bench accel --seeds 20-23 --per-seed 80 --jobs 2 --out results",),
    "bench budget": ("swarm bench budget results/r*/dynamic.json --out results",),
    "bench merge": ("swarm bench merge a/dynamic.json b/dynamic.json --out results",),
    "bench report": ("swarm bench report --dir docs/results -o docs/results.md",),
    "bench figures": ("swarm bench figures", "swarm bench figures --fix"),
    "nac": ("swarm nac data --seeds 100-109 --out results/nac-data",),
    "nac data": ("swarm nac data --scenario default --seeds 100-109 --jobs 2 --out results/nac-data",),
    "nac train": ("swarm nac train results/nac-data -o results/nac/nac.npz --threads 2",),
    "nac eval": ("swarm nac eval results/nac/nac.npz results/nac-data",),
    "rl": ("swarm rl train -o results/rl/policy.npz",),
    "rl train": ("swarm rl train --episodes 400 -o results/rl/policy.npz",),
    "lab": ("sudo swarm lab up --hosts 3 --robots 40 --steps 50",),
    "lab up": ("sudo swarm lab up --hosts 3 --robots 40 --steps 50 --secure",),
    "lab down": ("sudo swarm lab down", "sudo swarm lab down --id 7a05"),
    "credentials": ("swarm credentials --out deploy/creds --listen tcp/10.0.0.1:7447 --tls",),
    "fleet": ("swarm fleet --fake --connect tcp/127.0.0.1:7447 --robots 12",),
    "export": ("swarm export /tmp/swarm-up-1234 -o run.mcap",),
}


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Each option's default after its help (unless the help says it, or there is none
    worth saying), and the examples as written."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if ("%(default)" in text or "default" in text.lower() or default is None
                or default is False or default is argparse.SUPPRESS or default == []
                or action.option_strings == []):
            return text
        return text + " (default: %(default)s)"


def explain(parser: argparse.ArgumentParser, name: str = "") -> None:
    """Give `parser` and every parser under it the formatter and their examples."""
    parser.formatter_class = HelpFormatter
    if name in EXAMPLES and not parser.epilog:
        parser.epilog = "examples:\n" + "\n".join(f"  {e}" for e in EXAMPLES[name])
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                explain(sub, f"{name} {sub_name}".strip())


def add_parser(sub: Any, name: str, **kw: Any) -> Any:
    """`sub.add_parser(name)` with the command's help from `COMMANDS`."""
    return sub.add_parser(name, help=COMMANDS[name][1], **kw)

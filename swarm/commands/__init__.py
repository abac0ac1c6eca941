"""The subcommands of `swarm`, one module each (some hold several).

`COMMANDS` names each command's module and one-line help, so that `swarm --help` lists them
without importing any of them (a command module imports what its job needs: numpy, the
coalition code, zenoh); `swarm CMD` imports only CMD's module, whose `register(sub)` adds
its parsers (`add_parser` takes the help from here) and returns its handlers.
"""
from __future__ import annotations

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


def add_parser(sub: Any, name: str, **kw: Any) -> Any:
    """`sub.add_parser(name)` with the command's help from `COMMANDS`."""
    return sub.add_parser(name, help=COMMANDS[name][1], **kw)

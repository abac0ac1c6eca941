"""The world server's options, defined once: `python -m world_server`, `swarm up` and
`swarm lab up` all take them from here.

`ServerOptions` is what one server is started with. `add_arguments` puts the flags of the
options a command offers on its parser (one group, each flag with its help and default);
`ServerOptions.of(args, **set)` reads them back from the parsed arguments, with what the
command decides itself (`set`: the run id, the router, the summary's path...); `argv()` is
the server's command line for those options, written from the fields themselves.
"""
from __future__ import annotations

import argparse
from dataclasses import MISSING, dataclass, fields
from typing import Any

from swarm.argtypes import nonneg, nonneg_float, positive
from swarm.coalition.algorithms import DEFAULT, names
from swarm.config import BETWEEN, DENSITIES, DENSITY_HELP
from swarm.protocol import keys
from swarm.protocol.messages import CLOCKS, PLANTS, RADIOS

TARGET_MODES = ("world", "agents")  # who decides the TARGETs: the world, or their processes
PACE_HELP = ("lockstep: at most this many steps per wall second (0: as fast as the agents "
             "answer); the episode is the same, only slower")


def run_id(text: str) -> str:
    """An argparse type: a run id usable in key expressions, else a one-line error."""
    try:
        return keys.check_name(text, "run id")
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _flag(help: str, **argparse_kw: Any) -> Any:
    return {"help": help, "argparse": argparse_kw}


@dataclass(frozen=True, kw_only=True)
class ServerOptions:
    """One world server's options (field name = flag name, `_` as `-`)."""

    connect: str = "tcp/127.0.0.1:7447"
    run: str = "swarm"
    scenario: str = "default"
    robots: int | None = None
    density: str = "fixed"
    seed: int = 0
    steps: int | None = None
    clock: str = "lockstep"
    radio: str = "sim"
    algo: str = DEFAULT
    k: int | None = None
    between: str | None = None
    deadline: float = 10.0
    join_timeout: float = 60.0
    viewers: int = 0
    targets: str = "world"
    pace: float = 0.0
    plant: str = "sim"
    inventory: str | None = None
    summary: str | None = None
    trajectory: str | None = None
    mcap: str | None = None

    @classmethod
    def of(cls, args: argparse.Namespace, **set: Any) -> ServerOptions:
        """The options in `args` (those its parser has), then `set` over them."""
        given = vars(args)
        values = {f.name: given[f.name] for f in fields(cls) if f.name in given}
        values.update(set)
        return cls(**{k: v for k, v in values.items() if v is not None or _default(k) is None})

    def argv(self) -> list[str]:
        """`python -m world_server`'s arguments for these options (defaults left out)."""
        out: list[str] = []
        for f in fields(self):
            value = getattr(self, f.name)
            if value is not None and value != f.default:
                out += [f"--{f.name.replace('_', '-')}", str(value)]
        return out


def _default(name: str) -> Any:
    f = next(f for f in fields(ServerOptions) if f.name == name)
    return None if f.default is MISSING else f.default


def flags() -> dict[str, dict[str, Any]]:
    """Each option's help and argparse keywords (the algorithm choices read the registry)."""
    algos = names(agents=True)
    return {
        "connect": _flag("the Zenoh router"),
        "run": _flag("run id: the keys are swarm/<run>/...", type=run_id),
        "scenario": _flag("a shipped scenario name or a path"),
        "robots": _flag("robots in all, the scenario's team mix scaled", type=positive),
        "density": _flag(DENSITY_HELP, choices=DENSITIES),
        "seed": _flag("the episode's seed", type=nonneg),
        "steps": _flag("world steps (default: the scenario's)", type=positive),
        "clock": _flag("lockstep: every round called, reproducible (equals `swarm sim`); "
                       "realtime: the agents pace themselves", choices=CLOCKS),
        "radio": _flag("sim: the simulated radio range decides who hears whom; real: every "
                       "packet Zenoh delivers is heard", choices=RADIOS),
        "algo": _flag(f"the agents' coalition algorithm: {', '.join(algos)}",
                      choices=algos, metavar="ALGO"),
        "k": _flag("every robot's chain budget (KS and NAC families)", type=positive),
        "between": _flag("realtime clock: what a robot executes while a trigger's rounds run: "
                         "anytime (its best so far, after every round) or hold (what it "
                         "executed, until its rounds settle) (default: the scenario's "
                         "coordination.between, anytime)", choices=BETWEEN),
        "deadline": _flag("seconds to wait for an agent's answer before going on without it",
                          type=nonneg_float),
        "join_timeout": _flag("seconds to wait for every agent before the first step",
                              type=nonneg_float),
        "viewers": _flag("viewer bridges to wait for (with the agents) before the first step",
                         type=nonneg),
        "targets": _flag("TARGET robots decided by the world, or each by its own process "
                         "(`python -m agent --target --id I`)", choices=TARGET_MODES),
        "pace": _flag(PACE_HELP, type=nonneg_float),
        "plant": _flag("who moves the bodies: this simulation (sim), or robots over ROS 2 "
                       "(ros2: Twist out on each robot's cmd_vel, poses in; docs/hardware.md)",
                       choices=PLANTS),
        "inventory": _flag("with --plant ros2: a TOML inventory whose [ros2] tables give the "
                           "robots' topics, pose types and domain"),
        "summary": _flag("write the episode summary (JSON) here"),
        "trajectory": _flag("write the run step by step (npz; `swarm export` reads it) here"),
        "mcap": _flag("write an MCAP recording (rosbag2 layout) here while running"),
    }


def add_arguments(parser: argparse.ArgumentParser, only: tuple[str, ...] | None = None, *,
                  title: str = "world", notes: dict[str, str] | None = None,
                  **defaults: Any) -> argparse._ArgumentGroup:
    """The flags of the options `only` (default all) in one group of `parser`, each with its
    help and its default (`defaults` overrides a default, e.g. None where the command
    decides it; `notes` says in the help what such a default means)."""
    group = parser.add_argument_group(title)
    table, notes = flags(), notes or {}
    for f in fields(ServerOptions):
        if only is not None and f.name not in only:
            continue
        spec = table[f.name]
        default = defaults.get(f.name, f.default)
        shown = f" ({notes[f.name]})" if f.name in notes else \
            ("" if default is None else f" (default {default})")
        group.add_argument(f"--{f.name.replace('_', '-')}", default=default,
                           help=spec["help"] + shown, **spec["argparse"])
    return group


__all__ = ["PACE_HELP", "TARGET_MODES", "ServerOptions", "add_arguments", "flags"]

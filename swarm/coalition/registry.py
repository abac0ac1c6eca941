"""One entry per coalition algorithm: everything the rest of the system needs of it.

An `Algorithm` holds its name and one-line help, its in-process solve, the factory of one
robot (what an agent process runs at a trigger), the wire codec of its packets (`Wire`),
what it needs (a model file every robot must hold) and whether its robots talk at all.
`swarm solve/sim/up`, the agents, the world server, the benches and the CLI's choices all
read the registry (the modules of `BUILTIN` fill it with the shipped algorithms: the
KS family and the baselines, the NAC family, RL);
nothing else dispatches on an algorithm's name.

An algorithm of one's own is one module that defines its robot, its packet and an entry,
and calls `register` (and `swarm.protocol.codec.register_message` for its packet). Name
the module in `SWARM_PLUGINS` (module names or .py paths, comma-separated) and every
program, the agent processes of `swarm up` included, loads it before it reads the
registry: `examples/priority_greedy.py` is one (docs/baselines.md, "An algorithm of your own").
"""
from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from swarm.coalition.result import SolveResult
from swarm.errors import SwarmError
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.transport.base import Envelope
from swarm.transport.memory import MemoryNetwork

PLUGINS_ENV = "SWARM_PLUGINS"
# the modules that register the shipped algorithms, loaded (by name: they import this
# module, which never imports them) before any plugin
BUILTIN = ("swarm.coalition.algorithms", "swarm.nac.algorithms", "swarm.rl.algorithm")


class Robot(Protocol):
    """What a driver (the in-memory rounds, an agent process) asks of one robot."""

    i: int  # its index in the problem

    @property
    def best(self) -> np.ndarray: ...  # the assignment it would have the team execute

    @property
    def key(self) -> int: ...  # a fingerprint of `best`

    @property
    def idle(self) -> bool: ...  # nothing left to do until something arrives

    @property
    def own_task(self) -> int: ...  # what it executes: its task in its own best

    def step(self, inbox: list[Envelope]) -> Any: ...  # one round: its packet or None


@dataclass(frozen=True, kw_only=True)
class Options:
    """The knobs of one run; each algorithm reads those it has (its entry's help says)."""

    k: int | None = None  # --k: every robot's chain budget (KS and NAC families)
    rounds: int = 200  # the round budget of an in-process solve
    seed: int = 0  # Random-K's budgets, FastMaxSum's tie-breaking preferences
    initial: np.ndarray | None = None  # the start (default: the problem's)
    network: MemoryNetwork | None = None  # the in-memory radio (default: the problem's graph)
    refresh: int = 0  # KS-COAL: re-send every this many rounds (0: never)
    budget: int = 0  # KS-COAL: chains extended per robot and round (0: all)
    model: str | Path | None = None  # the NAC family's network file
    policy: str | Path | None = None  # RL's policy file


@dataclass(frozen=True, kw_only=True)
class Wire:
    """How one algorithm's packets cross a process boundary.

    `packet` is its wire message: a `swarm.protocol.messages.RadioHeader` subclass that the
    codec knows. `to_wire(payload, step=, trigger=, round=)` wraps what a robot's `step`
    returned, header blank for the radio to stamp; `from_wire(packet)` gives it back equal;
    `messages(payload)` counts the algorithm messages it bundles. `heartbeat(robot)`, if
    set, is what a robot with nothing to say sends each round, so that its neighbours learn
    its round is done; `empty(packet)` tells such a packet from one that says something."""

    packet: type[Any]
    to_wire: Callable[..., Any]
    from_wire: Callable[[Any], Any]
    messages: Callable[[Any], int]
    heartbeat: Callable[[Any], Any] | None = None
    empty: Callable[[Any], bool] = lambda packet: False


@dataclass(frozen=True, kw_only=True)
class Algorithm:
    """One coalition algorithm, as every program sees it."""

    name: str
    help: str  # one line, for the CLI
    solve: Callable[[CoalitionProblem, TeamUtility, Options], SolveResult]
    # robot `index` built as `solve` builds it; None: the algorithm runs in-process only
    robot: Callable[[CoalitionProblem, int, TeamUtility, Options], Robot] | None = None
    wire: Wire | None = None  # None: its robots send nothing
    family: str = "other"  # "ks", "nac", "learned", "baseline" or "floor": for the benches
    needs: str | None = None  # "model" or "policy": a file that every robot must hold
    exchanges: bool = True  # False: each robot computes its plan alone, in one round
    takes_k: bool = False  # whether --k (every robot's chain budget) means something
    fixed_k: int | None = None  # the chain budget every robot has, where it is fixed
    benched: bool = False  # in the benches' default set of methods (the non-learned ones)
    # an idle robot whose radio neighbours all kept silent in a round does nothing in the
    # next (its step returns None and changes nothing but its round count), so a lockstep
    # clock need not call it (`swarm.coalition.rounds.quiet`)
    quiet_when_idle: bool = False

    def __post_init__(self) -> None:
        if not self.name or not self.name.replace("_", "").isalnum():
            raise ValueError(f"an algorithm's name is letters, digits and _, got {self.name!r}")
        if self.robot is not None and self.exchanges and self.wire is None:
            raise ValueError(f"{self.name}: a robot that exchanges packets needs a Wire")

    @property
    def in_process_only(self) -> bool:
        return self.robot is None

    @property
    def learned(self) -> bool:
        """A learned method (the paper's section V.B): it needs a trained file."""
        return self.needs is not None

    def check_k(self, k: int | None) -> None:
        """SwarmError, in one line, for a --k this algorithm would not use."""
        if k is None:
            return
        if k < 1:
            raise SwarmError(f"--k must be >= 1, got {k}")
        if not self.takes_k:
            what = f"its k is {self.fixed_k}" if self.fixed_k else "it takes no --k"
            raise SwarmError(f"--k {k} does not apply to {self.name} ({what}); --k sets "
                             f"the chain budget of {', '.join(_takes_k())}")


_REGISTRY: dict[str, Algorithm] = {}
_loaded: set[str] = set()


def register(entry: Algorithm, *, replace: bool = False) -> Algorithm:
    """Add `entry` under its name; ValueError if the name is taken (unless `replace`)."""
    if entry.name in _REGISTRY and not replace and _REGISTRY[entry.name] is not entry:
        raise ValueError(f"an algorithm named {entry.name!r} is already registered")
    _REGISTRY[entry.name] = entry
    return entry


def load_plugins(spec: str | None = None) -> None:
    """Import each module of `spec` (default $SWARM_PLUGINS) once: a dotted module name or
    the path of a .py file. SwarmError, in one line, if one cannot be loaded."""
    spec = os.environ.get(PLUGINS_ENV, "") if spec is None else spec
    for item in (s.strip() for s in spec.split(",")):
        if not item or item in _loaded:
            continue
        _loaded.add(item)
        try:
            if item.endswith(".py"):
                path = Path(item).resolve()
                name = f"swarm_plugin_{path.stem}"
                mod_spec = importlib.util.spec_from_file_location(name, path)
                if mod_spec is None or mod_spec.loader is None:
                    raise ImportError(f"no module at {path}")
                module = importlib.util.module_from_spec(mod_spec)
                sys.modules[name] = module
                mod_spec.loader.exec_module(module)
            else:
                importlib.import_module(item)
        except (ImportError, OSError, SyntaxError, ValueError) as err:
            _loaded.discard(item)
            raise SwarmError(f"cannot load the algorithm plugin {item!r} "
                             f"(${PLUGINS_ENV}): {err}") from None


def _takes_k() -> list[str]:
    return [n for n, a in entries().items() if a.takes_k]


def entries() -> dict[str, Algorithm]:
    """Every registered algorithm, by name, in registration order (the shipped ones, then
    the plugins)."""
    for module in BUILTIN:
        if module not in sys.modules:
            importlib.import_module(module)
    load_plugins()
    return dict(_REGISTRY)


__all__ = ["BUILTIN", "PLUGINS_ENV", "Algorithm", "Options", "Robot", "Wire", "entries", "load_plugins",
           "register"]

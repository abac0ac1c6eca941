"""GreedyNE baseline (paper section V.B): best-response dynamics to a Nash-stable assignment.

Every switch is decided by an *arbiter*: a robot that holds the coalitions of some tasks
exactly, because every change to them goes through it. An arbiter serialises what it
decides (largest rise of rho first), each switch evaluated on the coalitions the ones
before it leave, and what it decides in one round takes effect together, so rho only goes
up. A robot all of whose tasks one arbiter holds is moved by it (that arbiter knows all its
best response depends on); any other robot asks for its best response on its copy of the
assignment, and a switch between two tasks of different arbiters takes both: each grants
its share of the rise for an agreed round and the mover commits iff the shares add up to a
rise, the arbiters counting with both outcomes until it says.

Two placements (`mode`): "cluster" (default) gives each set of tasks linked by shared
capable robots one arbiter, at the middle of their robots; no switch then spans two
arbiters and every robot is moved by its arbiter. "task" gives each task its own arbiter
(tasks with the same best spot share it). docs/baselines.md says why both are exact,
terminate and end Nash-stable, what each costs, and how the baseline was given its best
chance.

The package, along its seams: `records` (what robots and arbiters say, the constants they
compare with), `plan` (where the arbiters sit, `ArbiterPlan`), `arbiter` (`Arbiter`),
`robot` (`GreedyNeRobot`, `gne_robot`), `wire` (`GneWirePacket` and back, `GNE_WIRE`) and
`driver` (`run_greedy_ne`, in-process over the in-memory radio).
"""
from swarm.coalition.greedy_ne.arbiter import Arbiter
from swarm.coalition.greedy_ne.driver import executed, run_greedy_ne
from swarm.coalition.greedy_ne.plan import ArbiterPlan
from swarm.coalition.greedy_ne.records import (
    EPS,
    MAX_OPEN,
    MODES,
    Confirm,
    Decision,
    GnePacket,
    Record,
    Request,
)
from swarm.coalition.greedy_ne.robot import GreedyNeRobot, gne_robot
from swarm.coalition.greedy_ne.wire import GNE_WIRE, from_wire, to_wire

__all__ = ["EPS", "GNE_WIRE", "MAX_OPEN", "MODES", "Arbiter", "ArbiterPlan", "Confirm",
           "Decision", "GnePacket", "GreedyNeRobot", "Record", "Request", "executed",
           "from_wire", "gne_robot", "run_greedy_ne", "to_wire"]

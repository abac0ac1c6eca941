"""The one set of Zenoh key expressions of the swarm, all under `swarm/<run>/...`.

    swarm/<run>/world/info                  WorldInfo (put once, and a queryable)
    swarm/<run>/world/state                 WorldState, each step (for the viewer bridge)
    swarm/<run>/cmd/<team>/<id>             VelocityCommand from robot <id>
    swarm/<run>/view/<team>                 TeamView, each step (the team's shared knowledge)
    swarm/<run>/go/<team>                   RoundGo, the lockstep clock's coalition rounds
    swarm/<run>/done/<team>/<id>            RoundDone from robot <id> (lockstep clock)
    swarm/<run>/end                         EpisodeEnd (agents exit)
    swarm/<run>/coal/<team>/<cx>/<cy>       KsWirePacket, keyed by the sender's cell
    swarm/<run>/alive/<team>/<id>           liveliness token of robot <id>
    swarm/<run>/sense/target/<id>           TargetSense for TARGET robot <id> (world server)
    swarm/<run>/cmd/target/<id>             TargetCommand from TARGET robot <id>
    swarm/@router/sync                      the router's barrier queryable (not per run)

The team is a key chunk wherever a team owns the traffic, so that access control
(`deploy/`) can give each team its own `swarm/*/<kind>/<team>/**`; the TARGET team has
only `sense/target`, `cmd/target` and `alive/target` (and reads `world/info` and `end`), and
no defender key names it. Cells are
`floor(x / cell), floor(y / cell)` with the cell side `CELL_PER_RANGE` (0.6) of the radio
range (`cell_side`): a robot subscribes to every cell that holds a point within range of
it (`coal_in_range`), 16 on average and 21 at most, and so hears every sender in range;
three in five of the packets those cells carry in the default scene are in range, against
two in five on 3 x 3 cells of the range's side.
"""
from __future__ import annotations

import math
import re
from collections.abc import Iterable
from fractions import Fraction

from swarm.protocol.messages import Cell, Point

ROOT = "swarm"
VIEWER = "viewer"  # the liveliness "team" of viewer bridges: swarm/<run>/alive/viewer/<n>
ROUTER_SYNC = f"{ROOT}/@router/sync"  # '@' chunks are verbatim: no wildcard matches them
_NAME = re.compile(r"[A-Za-z0-9_.\-]+")


def check_name(name: str, what: str) -> str:
    """`name` if it is a valid key chunk for a run id or team, else ValueError."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"{what} must be a non-empty string, got {name!r}")
    if not _NAME.fullmatch(name):
        bad = next(c for c in name if not _NAME.fullmatch(c))
        raise ValueError(f"{what} {name!r} contains {bad!r}: use letters, digits, '_', '.', "
                         f"'-' only (no '/', '*', '$', '#', '?')")
    return name


def _robot(robot: int) -> int:
    if isinstance(robot, bool) or not isinstance(robot, int) or robot < 0:
        raise ValueError(f"robot id must be a non-negative int, got {robot!r}")
    return robot


def _base(run: str, kind: str) -> str:
    return f"{ROOT}/{check_name(run, 'run id')}/{kind}"


def _per_robot(run: str, kind: str, team: str, robot: int) -> str:
    return f"{_base(run, kind)}/{check_name(team, 'team')}/{_robot(robot)}"


def run_all(run: str) -> str:
    """Everything of one run."""
    return f"{ROOT}/{check_name(run, 'run id')}/**"


def world_info(run: str) -> str:
    return f"{_base(run, 'world')}/info"


def world_state(run: str) -> str:
    return f"{_base(run, 'world')}/state"




def command(run: str, team: str, robot: int) -> str:
    return _per_robot(run, "cmd", team, robot)


def commands(run: str) -> str:
    """Every robot's commands (what the world server subscribes to)."""
    return f"{_base(run, 'cmd')}/**"


def team_view(run: str, team: str) -> str:
    return f"{_base(run, 'view')}/{check_name(team, 'team')}"


def round_go(run: str, team: str) -> str:
    return f"{_base(run, 'go')}/{check_name(team, 'team')}"


def round_done(run: str, team: str, robot: int) -> str:
    return _per_robot(run, "done", team, robot)


def rounds_done(run: str) -> str:
    return f"{_base(run, 'done')}/**"


def episode_end(run: str) -> str:
    return f"{_base(run, 'end')}"




def alive_robot(key: str) -> tuple[str, int] | None:
    """(team, robot id) of a liveliness key `swarm/<run>/alive/<team>/<id>`, else None."""
    parts = str(key).split("/")
    if len(parts) != 5 or parts[0] != ROOT or parts[2] != "alive" or not parts[4].isdigit():
        return None
    return parts[3], int(parts[4])






def alive(run: str, team: str, robot: int) -> str:
    return _per_robot(run, "alive", team, robot)


def target_sense(run: str, robot: int) -> str:
    """Where the world server sends TARGET robot `robot` what it senses."""
    return _per_robot(run, "sense", "target", robot)


def alive_all(run: str) -> str:
    return f"{_base(run, 'alive')}/**"


def coal(run: str, team: str, cell: Cell) -> str:
    """Where a robot in `cell` publishes its coalition packets."""
    cx, cy = cell
    return f"{_base(run, 'coal')}/{check_name(team, 'team')}/{int(cx)}/{int(cy)}"


def coal_team(run: str, team: str) -> str:
    """Every coalition packet of one team (`--radio real`: no cell filter)."""
    return f"{_base(run, 'coal')}/{check_name(team, 'team')}/**"


def cell_of(position: Point, cell: float) -> Cell:
    """The cell (cx, cy) = (floor(x / cell), floor(y / cell)) of a position (metres)."""
    c = _side(cell)
    return (_floor(position[0], 0, c), _floor(position[1], 0, c))


def cells_around(position: Point, cell: float, radius: float | None = None) -> list[Cell]:
    """Every cell holding a point within `radius` (default: the cell side) of `position`:
    with radius == cell, the 3 x 3 cells around the position's own cell.

    Floors are taken in exact rational arithmetic (here and in `cell_of`), so the cover
    holds for every float position: a float quotient could round onto a cell border."""
    c = _side(cell)
    r = c if radius is None else Fraction(_side(radius))
    x, y = position
    xs = range(_floor(x, -r, c), _floor(x, r, c) + 1)
    ys = range(_floor(y, -r, c), _floor(y, r, c) + 1)
    return [(cx, cy) for cx in xs for cy in ys]


CELL_PER_RANGE = 0.6  # a cell's side, in radio ranges (docs/protocol.md)


def cell_side(radio_range: float) -> float:
    """The side of the coalition cells of a team whose radio range is `radio_range`."""
    return radio_range * CELL_PER_RANGE


def cells_in_range(position: Point, cell: float, radius: float) -> list[Cell]:
    """Every cell holding a point within `radius` of `position`: those of `cells_around`
    whose nearest point is within `radius`. The nearest-point test is in floats with a
    margin far above their rounding, so it may keep a cell that only touches the disc,
    never drop one that holds a point in it (the cover `cells_around` takes exactly)."""
    x, y = position
    slack = radius * (1 + 1e-9) + 1e-9 * (1.0 + abs(x) + abs(y))
    out = []
    for cx, cy in cells_around(position, cell, radius):
        dx = max(cx * cell - x, 0.0, x - (cx + 1) * cell)
        dy = max(cy * cell - y, 0.0, y - (cy + 1) * cell)
        if dx * dx + dy * dy <= slack * slack:
            out.append((cx, cy))
    return out


def coal_in_range(run: str, team: str, position: Point, radio_range: float) -> list[str]:
    """The coalition keys a robot at `position` subscribes to so as to hear every sender
    within `radio_range` (cells of side `cell_side(radio_range)`)."""
    return coal_cells(run, team, cells_in_range(position, cell_side(radio_range), radio_range))


def coal_cells(run: str, team: str, cells: Iterable[Cell]) -> list[str]:
    return [coal(run, team, c) for c in cells]


def _side(cell: float) -> Fraction:
    if isinstance(cell, bool) or not isinstance(cell, (int, float)) \
            or not math.isfinite(cell) or cell <= 0:
        raise ValueError(f"cell side must be a positive number of metres, got {cell!r}")
    return Fraction(cell)


def _floor(x: float, offset: Fraction | int, cell: Fraction) -> int:
    """floor((x + offset) / cell), exactly."""
    if not math.isfinite(x):
        raise ValueError(f"position must be finite, got {x!r}")
    return math.floor((Fraction(x) + offset) / cell)

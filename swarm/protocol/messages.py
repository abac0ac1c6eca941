"""Wire messages of the swarm (docs/protocol.md): frozen dataclasses, one type tag each.

Every message that crosses a process boundary is defined here and nowhere else; the codec
(`swarm.protocol.codec`) turns them into msgpack bytes and back, and the key builders
(`swarm.protocol.keys`) say where each one is published. Field types are deliberately
plain -- int, float, str, bool, tuples of those, `X | None` -- so that the codec can check
every field of every received message, except a field marked `ConsumerChecked`: the codec
only checks that it is a tuple, and its reader checks each item (a coalition packet's
chains: the receiving KS-COAL robot checks every chain it reads, and drops and counts a
malformed one, so checking them in the codec too was paid twice, by sender and receiver). Numpy arrays become tuples at the edge: use
`as_ints`, `as_points` and `as_poses`. Units: metres, seconds, radians, metres per second.

`__post_init__` holds the few checks the types cannot express (a known clock mode, one
position per id); the codec turns their ValueError into a counted drop.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, ClassVar

from swarm.protocol.coalition import Chain, KsPacket

Cell = tuple[int, int]  # (cx, cy): floor of x and y over the cell side
Point = tuple[float, float]  # (x, y), metres
Pose = tuple[float, float, float]  # (x, y, heading), metres and radians

# the marker of a tuple field whose items its reader checks, not the codec (see above)
CONSUMER_CHECKED = "items checked by the reader"

CLOCKS = ("lockstep", "realtime")
RADIOS = ("sim", "real")
PLANTS = ("sim", "ros2")  # who moves the bodies: the simulation, or robots over ROS 2
DEFENDER_TEAMS = ("swat", "scout")  # the teams of agents; each has its own keys


def as_ints(values: Any) -> tuple[int, ...]:
    """A 1-d int array (or sequence) as a tuple of Python ints."""
    return tuple(int(v) for v in values)


def as_points(rows: Any) -> tuple[Point, ...]:
    """An (n, >=2) array as a tuple of (x, y) float pairs (extra columns are dropped)."""
    return tuple((float(r[0]), float(r[1])) for r in rows)


def as_poses(rows: Any) -> tuple[Pose, ...]:
    """An (n, 3) array of (x, y, heading) rows as a tuple of float triples."""
    return tuple((float(r[0]), float(r[1]), float(r[2])) for r in rows)


def _same_length(ids: tuple[Any, ...], rows: tuple[Any, ...], what: str) -> None:
    if len(ids) != len(rows):
        raise ValueError(f"{what}: {len(ids)} ids but {len(rows)} positions")


@dataclass(frozen=True, slots=True, kw_only=True)
class WorldInfo:
    """What the world server announces once per run (and answers on request)."""

    TAG: ClassVar[str] = "info"
    run: str
    scenario: str  # scenario name (or path) the server loaded
    seed: int
    clock: str  # "lockstep" or "realtime"
    radio: str  # "sim" (range-filtered) or "real" (the physical network decides)
    size: float  # workspace side, metres ([0, size]^2)
    dt: float  # one step, seconds
    steps: int  # steps in the episode
    radio_range: float  # SWAT radio range, metres (also the coalition cell side)
    swat_ids: tuple[int, ...]  # world ids per team
    scout_ids: tuple[int, ...]
    target_ids: tuple[int, ...]
    algo: str  # the coalition algorithm every agent runs (the KS family)
    k: int  # chain budget for algo "ks" (0: the default)
    config: str  # the whole scenario (scaled) as JSON: `swarm.config.scenario_from_json`

    def __post_init__(self) -> None:
        if self.clock not in CLOCKS:
            raise ValueError(f"clock must be one of {CLOCKS}, got {self.clock!r}")
        if self.radio not in RADIOS:
            raise ValueError(f"radio must be one of {RADIOS}, got {self.radio!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class VelocityCommand:
    """An agent's unicycle command for one step (held over the step)."""

    TAG: ClassVar[str] = "cmd"
    step: int
    robot: int
    v: float  # linear speed, m/s
    omega: float  # angular speed, rad/s
    task: int  # the task the robot works on this step (-1 idle), for the viewer


@dataclass(frozen=True, slots=True, kw_only=True)
class WorldState:
    """The whole world at one step, for the viewer bridge only (never sent to agents)."""

    TAG: ClassVar[str] = "state"
    step: int
    time: float  # simulated seconds
    captures: int
    taken: int
    preserved: int
    score: int  # captures - taken
    swat_ids: tuple[int, ...]
    swat_pose: tuple[Pose, ...]
    scout_ids: tuple[int, ...]
    scout_pose: tuple[Pose, ...]
    target_ids: tuple[int, ...]
    target_pose: tuple[Pose, ...]
    resource_ids: tuple[int, ...]
    resource_pos: tuple[Point, ...]
    utility: float  # team utility rho accumulated so far (as `swarm sim` reports it)
    defender_ids: tuple[int, ...]  # live defenders, and the task id each executes (-1 idle)
    defender_task: tuple[int, ...]

    def __post_init__(self) -> None:
        _same_length(self.defender_ids, self.defender_task, "defender tasks")
        _same_length(self.swat_ids, self.swat_pose, "swat")
        _same_length(self.scout_ids, self.scout_pose, "scout")
        _same_length(self.target_ids, self.target_pose, "target")
        _same_length(self.resource_ids, self.resource_pos, "resources")


@dataclass(frozen=True, slots=True, kw_only=True)
class RadioHeader:
    """The header every packet between agents carries, stamped by the radio on
    `broadcast`: the receiver checks it (foreign run or team, own echo, range) and orders
    packets of one sender by `seq`; `step`, `trigger` and `round` say which coordination
    round the packet belongs to. The wire lists these fields first, in this order. A
    packet is built by keyword with `step`, `trigger` and `round`; the radio stamps the
    rest (their defaults are blanks)."""

    run: str = ""
    team: str = ""
    step: int  # simulation step of the trigger
    trigger: int  # index of the coordination trigger in the episode
    round: int  # communication round within the trigger
    sender: int = -1  # world id of the sending robot
    seq: int = -1  # per-sender sequence number, stamped by the radio
    sent_at: float = 0.0  # sender's wall clock (Unix seconds) when sent, for latency figures
    cell: Cell = (0, 0)  # the sender's cell, the last two chunks of the key it was published on
    position: Point = (0.0, 0.0)  # the sender's position when it sent, metres

    @property
    def messages(self) -> int:
        """The algorithm messages the packet bundles (each packet type says)."""
        return 1


@dataclass(frozen=True, slots=True, kw_only=True)
class KsWirePacket(RadioHeader):
    """One KS-COAL packet (`KsPacket`) after the radio's header (`RadioHeader`)."""

    TAG: ClassVar[str] = "coal"
    key: int  # KsPacket fields: fingerprint of the sender's best
    utility: float  # rho of the sender's best
    best: tuple[int, ...] | None
    chains: Annotated[tuple[Chain, ...], CONSUMER_CHECKED]  # KsCoalRobot checks each

    @classmethod
    def from_ks(cls, ks: KsPacket, *, step: int, trigger: int, round: int) -> KsWirePacket:
        """Wrap a KsPacket; the header is left blank for the radio to stamp."""
        return cls(step=step, trigger=trigger, round=round, key=ks.key, utility=ks.utility,
                   best=ks.best, chains=ks.chains)

    def ks(self) -> KsPacket:
        """The KsPacket this packet carries (what `KsCoalRobot.step` reads)."""
        return KsPacket(self.key, self.utility, self.best, self.chains)

    @property
    def messages(self) -> int:
        """Chain messages bundled (a best alone counts as one), as `KsPacket.messages`."""
        return self.ks().messages


# GreedyNE's records (swarm.coalition.greedy_ne) as plain tuples, problem indices throughout
WireRequest = tuple[int, int, int, float, float | None, int, int, int, int]  # floor None: -inf
WireConfirm = tuple[int, int, int, int, int, bool, int, int]
WireEntry = tuple[int, int, int, int]
WireDecision = tuple[int, int, tuple[WireEntry, ...], tuple[tuple[int, int], ...],
                     tuple[tuple[int, int, float], ...], tuple[WireEntry, ...]]
RECORD_KINDS = ("request", "confirm", "decision")


@dataclass(frozen=True, slots=True, kw_only=True)
class GneWirePacket(RadioHeader):
    """One GreedyNE packet (`swarm.coalition.greedy_ne.GnePacket`) after the radio's header
    (`RadioHeader`). Its records are split by kind, and
    `kinds` (an index into RECORD_KINDS per record) keeps their order; `size` is the
    packet's algorithm messages."""

    TAG: ClassVar[str] = "gne"
    kinds: tuple[int, ...]
    requests: tuple[WireRequest, ...]
    confirms: tuple[WireConfirm, ...]
    decisions: tuple[WireDecision, ...]
    size: int

    def __post_init__(self) -> None:
        counts = [sum(1 for k in self.kinds if k == n) for n in range(len(RECORD_KINDS))]
        if len(self.kinds) != sum(counts) or counts != [len(self.requests),
                                                        len(self.confirms),
                                                        len(self.decisions)]:
            raise ValueError("record kinds do not match the records")
        if self.size < 0:
            raise ValueError(f"size must be >= 0, got {self.size}")

    @property
    def messages(self) -> int:
        return self.size


@dataclass(frozen=True, slots=True, kw_only=True)
class FmsWirePacket(RadioHeader):
    """One FastMaxSum packet (`swarm.coalition.fast_max_sum.FmsPacket`) after the radio's
    header (`RadioHeader`). Each message is (hop, dest, task, robot, value,
    to_factor) in problem indices: one number on its way to a factor or a variable."""

    TAG: ClassVar[str] = "fms"
    values: tuple[tuple[int, int, int, int, float, bool], ...]

    @property
    def messages(self) -> int:
        return len(self.values)


RadioPacket = RadioHeader  # what radios carry: the built-in packets above, and a plugin's


@dataclass(frozen=True, slots=True, kw_only=True)
class TeamView:
    """What the defenders know at one step (a `DefenderView`), as the world server
    publishes it to every agent, plus what each agent needs to take its turn in lockstep.

    In simulation the world server keeps the team's shared knowledge (coverage, detections,
    the online GMM; `swarm.world.knowledge`) from the live defenders' own sensing, the
    stand-in for a shared map (docs/runtime.md). Arrays are flattened: `cell_age` row-major
    over `grid` x `grid` cells with None for a cell never seen. `tasks` is the task id every
    listed defender executed at the step before (-1 idle), the `previous` of
    `swarm.tasks.build.problem_from_view`. Built and read by `swarm.protocol.views`.
    """

    TAG: ClassVar[str] = "view"
    step: int
    time: float
    trigger: int  # index of this step's coordination trigger, -1 when none
    size: float
    ids: tuple[int, ...]  # live defenders, world-id order
    is_scout: tuple[bool, ...]
    pose: tuple[Pose, ...]
    speed: tuple[float, ...]
    tasks: tuple[int, ...]  # per listed defender: its task id at the step before
    target_ids: tuple[int, ...]
    target_pos: tuple[Point, ...]
    target_speed: float
    region_centers: tuple[Point, ...]
    region_half: float
    region_uncertainty: tuple[float, ...]
    grid: int
    cell_age: tuple[float | None, ...]
    cell: float
    resources: tuple[Point, ...]
    cluster_means: tuple[Point, ...]
    cluster_std: tuple[float, ...]
    cluster_weight: tuple[float, ...]
    cluster_count: tuple[int, ...]

    def __post_init__(self) -> None:
        n = len(self.ids)
        if not (len(self.is_scout) == len(self.pose) == len(self.speed) == len(self.tasks) == n):
            raise ValueError("defender columns differ in length")
        _same_length(self.target_ids, self.target_pos, "targets")
        if len(self.region_centers) != len(self.region_uncertainty):
            raise ValueError("regions: centres and uncertainties differ in length")
        if self.grid < 0 or len(self.cell_age) != self.grid * self.grid:
            raise ValueError(f"cell_age must hold grid^2 = {self.grid ** 2} cells")
        k = len(self.cluster_means)
        if not (len(self.cluster_std) == len(self.cluster_weight) == len(self.cluster_count) == k):
            raise ValueError("cluster columns differ in length")


@dataclass(frozen=True, slots=True, kw_only=True)
class RoundGo:
    """The lockstep clock's call for coalition round `round` of the trigger at `step`.

    Round 0 asks every agent to take its position on the radio (and answer when it is
    listening); rounds 1.. are KS-COAL rounds; `stop` ends the trigger, and then `tasks`
    holds what every defender of the view executes (its own task after the last round,
    -1 idle), the assignment the agents' motion goals are computed from. `senders` are the
    robots that broadcast in the round before: a robot waits for those of its neighbours
    before it steps, so its inbox is exactly the in-process one whatever the routes."""

    TAG: ClassVar[str] = "go"
    step: int
    trigger: int
    round: int
    stop: bool
    tasks: tuple[int, ...]  # empty unless stop
    senders: tuple[int, ...]


@dataclass(frozen=True, slots=True, kw_only=True)
class RoundDone:
    """An agent's answer to `RoundGo` (lockstep clock): it has stepped and broadcast.

    key / idle / task are the KS-COAL robot's state after the round, from which the clock
    tells convergence exactly as the in-process driver does; packets and messages are what
    it sent, counted per receiving neighbour (as `MemoryNetwork` counts), and `heard` the
    packets it accepted this round."""

    TAG: ClassVar[str] = "done"
    step: int
    trigger: int
    round: int
    robot: int
    key: int
    idle: bool
    task: int  # the robot's own task id after the round (-1 idle)
    sent: bool  # it broadcast a packet this round
    packets: int
    messages: int
    heard: int


@dataclass(frozen=True, slots=True, kw_only=True)
class EpisodeEnd:
    """The world server's last word: the episode is over (or aborted); agents exit."""

    TAG: ClassVar[str] = "end"
    step: int
    reason: str


@dataclass(frozen=True, slots=True, kw_only=True)
class TargetSense:
    """What one TARGET robot senses at a step (the world server's stand-in for its
    sensors), sent to that robot only: its pose, the exploration waypoint its team holds
    for it, the available resources within its sensing range and the SWATs within its
    threat range, each with its heading and its speed this step."""

    TAG: ClassVar[str] = "tsense"
    step: int
    robot: int  # the TARGET robot (its process; constant over the episode)
    intruder: int  # the world's id of the intruder it is now (a new one after a capture)
    pose: Pose
    waypoint: Point
    resources: tuple[Point, ...]
    swat_pose: tuple[Pose, ...]
    swat_speed: tuple[float, ...]

    def __post_init__(self) -> None:
        _same_length(self.swat_speed, self.swat_pose, "swat speeds")


@dataclass(frozen=True, slots=True, kw_only=True)
class TargetCommand:
    """A TARGET robot's decision for one step: the point it steers to (its controller
    tracks it over the step) and the waypoint it explores towards from now on."""

    TAG: ClassVar[str] = "tcmd"
    step: int
    robot: int
    goal: Point
    waypoint: Point


Message = (WorldInfo | VelocityCommand | WorldState | KsWirePacket | TeamView | RoundGo
           | RoundDone | EpisodeEnd | TargetSense | TargetCommand | GneWirePacket
           | FmsWirePacket | RadioHeader)  # the last: a plugin's packet (codec.register_message)
MESSAGE_TYPES: tuple[type[Any], ...] = (WorldInfo, VelocityCommand, WorldState,
                                        KsWirePacket, TeamView, RoundGo, RoundDone,
                                        EpisodeEnd, TargetSense, TargetCommand, GneWirePacket,
                                        FmsWirePacket)
TARGET_TEAM = "target"  # the intruders' team: its own keys (swarm.protocol.keys)

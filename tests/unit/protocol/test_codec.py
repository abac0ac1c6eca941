"""The wire protocol: a round trip per message type, every malformed input dropped and
counted (never raised), and the key builders (strings, the 3 x 3 cover, name checks)."""
from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.coalition.ks_coal import KsPacket, message_count
from swarm.protocol import keys
from swarm.protocol.codec import (
    DROPS,
    MAX_SIZE,
    SCHEMA,
    DropCounter,
    decode,
    decode_envelope,
    encode,
    radio_head,
    unpack,
)
from swarm.protocol.messages import (
    MESSAGE_TYPES,
    EpisodeEnd,
    FmsWirePacket,
    GneWirePacket,
    KsWirePacket,
    RadioHeader,
    RoundDone,
    RoundGo,
    TargetCommand,
    TargetSense,
    TeamView,
    VelocityCommand,
    WorldInfo,
    WorldState,
    as_ints,
    as_points,
    as_poses,
)
from swarm.transport.base import Counters
from swarm.transport.packets import PacketFilter

SETTINGS = settings(max_examples=40, deadline=None)
ints = st.integers(-(2**63), 2**63 - 1)
ids = st.integers(0, 10**6)
reals = st.floats(allow_nan=False, allow_infinity=False)
names = st.text("abcxyz0189_.-", min_size=1, max_size=12)
points = st.tuples(reals, reals)
poses = st.tuples(reals, reals, reals)


def placed(item: st.SearchStrategy) -> st.SearchStrategy:
    """(ids, positions) of equal length."""
    return st.lists(st.tuples(ids, item), max_size=6).map(
        lambda rows: (tuple(r[0] for r in rows), tuple(r[1] for r in rows)))


infos = st.builds(WorldInfo, run=names, scenario=st.text(max_size=20), seed=ints,
                  clock=st.sampled_from(["lockstep", "realtime"]),
                  radio=st.sampled_from(["sim", "real"]), size=reals, dt=reals, steps=ids,
                  radio_range=reals, swat_ids=st.lists(ids, max_size=5).map(tuple),
                  scout_ids=st.lists(ids, max_size=5).map(tuple),
                  target_ids=st.lists(ids, max_size=5).map(tuple), algo=names, k=ids,
                  config=st.text(max_size=40))
commands = st.builds(VelocityCommand, step=ids, robot=ids, v=reals, omega=reals,
                     task=st.integers(-1, 100))
states = st.builds(lambda s, t, c, k, p, sc, a, b, c2, r, u, dt: WorldState(
    step=s, time=t, captures=c, taken=k, preserved=p, score=sc, swat_ids=a[0], swat_pose=a[1],
    scout_ids=b[0], scout_pose=b[1], target_ids=c2[0], target_pose=c2[1], resource_ids=r[0],
    resource_pos=r[1], utility=u, defender_ids=dt[0], defender_task=dt[1]),
    ids, reals, ids, ids, ids, ints, placed(poses), placed(poses), placed(poses),
    placed(points), reals, placed(st.integers(-1, 2000)))
deltas = st.lists(st.tuples(ids, st.integers(-1, 50)), max_size=4).map(tuple)
chains = st.lists(st.tuples(deltas, st.integers(0, 4), reals), max_size=5).map(tuple)
packets = st.builds(KsWirePacket, run=names, team=names, step=ids, trigger=ids, round=ids,
                    sender=ids, seq=ids, sent_at=reals, cell=st.tuples(ints, ints),
                    position=points, key=st.integers(0, 2**63 - 1), utility=reals,
                    best=st.none() | st.lists(st.integers(-1, 50), max_size=8).map(tuple),
                    chains=chains)
dones = st.builds(RoundDone, step=ids, trigger=ids, round=ids, robot=ids,
                  key=st.integers(0, 2**63 - 1), idle=st.booleans(),
                  task=st.integers(-1, 2000), sent=st.booleans(), packets=ids, messages=ids,
                  heard=ids)
gos = st.builds(RoundGo, step=ids, trigger=ids, round=ids, stop=st.booleans(),
                tasks=st.lists(st.integers(-1, 2000), max_size=6).map(tuple),
                senders=st.lists(ids, max_size=6).map(tuple))
ends = st.builds(EpisodeEnd, step=ids, reason=st.text(max_size=20))

HEADER = {"run": "r1", "team": "swat", "step": 5, "trigger": 1, "round": 2, "sender": 0, "seq": 4,
          "sent_at": 1.7e9, "cell": (2, 3), "position": (45.0, 61.0)}


def _view(n: int, t: int, g: int, k: int) -> TeamView:
    return TeamView(step=4, time=4.0, trigger=-1 if n % 2 else 1, size=100.0,
                    ids=tuple(range(n)), is_scout=tuple(i % 3 == 0 for i in range(n)),
                    pose=((1.0, 2.0, 0.5),) * n, speed=(1.0,) * n,
                    tasks=tuple(range(-1, n - 1)), target_ids=tuple(range(t)),
                    target_pos=((3.0, 4.0),) * t, target_speed=0.9,
                    region_centers=((16.5, 16.5),), region_half=16.5,
                    region_uncertainty=(0.25,), grid=g,
                    cell_age=tuple(None if i % 2 else 1.5 for i in range(g * g)), cell=5.0,
                    resources=((7.0, 8.0),), cluster_means=((9.0, 9.5),) * k,
                    cluster_std=(0.75,) * k, cluster_weight=(1.0 / max(k, 1),) * k,
                    cluster_count=(2,) * k)


views = st.builds(_view, st.integers(0, 6), st.integers(0, 4), st.integers(0, 3),
                  st.integers(0, 3))
ANY_MESSAGE = st.one_of(infos, commands, states, packets, dones, gos, ends, views)


def sample(tag: str):
    return {
        "info": WorldInfo(run="r1", scenario="default", seed=7, clock="lockstep", radio="sim",
                          size=100.0, dt=1.0, steps=200, radio_range=20.0, swat_ids=(0, 1),
                          scout_ids=(2,), target_ids=(3, 4), algo="ks2", k=0,
                          config='{"name": "default"}'),
        "cmd": VelocityCommand(step=3, robot=1, v=0.8, omega=-0.2, task=2),
        "state": WorldState(step=3, time=3.0, captures=1, taken=0, preserved=5, score=1,
                            swat_ids=(0,), swat_pose=((1.0, 1.0, 0.0),), scout_ids=(),
                            scout_pose=(), target_ids=(), target_pose=(), resource_ids=(9,),
                            resource_pos=((5.0, 5.0),), utility=2.5, defender_ids=(0,),
                            defender_task=(1002,)),
        "coal": KsWirePacket(**HEADER, key=2**62, utility=0.4, best=(1, -1),
                                chains=((((0, 1),), 2, 0.25),)),
        "view": _view(3, 2, 2, 1),
        "go": RoundGo(step=3, trigger=0, round=2, stop=False, tasks=(), senders=(4, 7)),
        "done": RoundDone(step=3, trigger=0, round=1, robot=4, key=2**40, idle=True, task=1002,
                          sent=True, packets=3, messages=6, heard=2),
        "end": EpisodeEnd(step=200, reason="finished"),
        "tsense": TargetSense(step=3, robot=120, intruder=171, pose=(4.0, 5.0, 0.5),
                              waypoint=(60.0, 70.0), resources=((4.5, 5.5),),
                              swat_pose=((9.0, 9.0, 3.1),), swat_speed=(1.2,)),
        "tcmd": TargetCommand(step=3, robot=120, goal=(5.0, 6.0), waypoint=(60.0, 70.0)),
        "gne": GneWirePacket(**HEADER, kinds=(0, 2, 1),
                            requests=((1, -1, 4, 0.5, None, 0, 1, 7, 7),),
                            confirms=((1, 1, -1, 4, 9, True, 7, 3),),
                            decisions=((7, 2, ((1, -1, 4, 3),), ((2, 5),), ((3, 1, 0.25),), ()),),
                            size=3),
        "fms": FmsWirePacket(**HEADER, values=((3, 7, 2, 1, -0.125, True),
                                              (1, 1, 2, 1, 0.5, False))),
    }[tag]


# ---------------------------------------------------------------- round trips
@pytest.mark.parametrize("tag", [cls.TAG for cls in MESSAGE_TYPES])
def test_each_message_type_round_trips(tag):
    msg = sample(tag)
    assert decode(encode(msg)) == msg
    assert type(msg).TAG == tag


@SETTINGS
@given(ANY_MESSAGE)
def test_round_trip_of_generated_messages(msg):
    drops = DropCounter()
    assert decode(encode(msg), drops) == msg
    assert drops.total == 0


def test_tags_are_unique_and_stable():
    assert [c.TAG for c in MESSAGE_TYPES] == ["info", "cmd", "state", "coal", "view", "go",
                                              "done", "end", "tsense", "tcmd", "gne",
                                              "fms"]


def test_payload_carries_the_schema_version_and_the_tag():
    version, tag, fields = msgpack.unpackb(encode(sample("end")))
    assert (version, tag, fields) == (SCHEMA, "end", [200, "finished"])


def test_coalition_packet_wraps_a_ks_packet():
    ks = KsPacket(11, 0.5, (0, 2, -1), ((((1, 2),), 1, 0.1),))
    pkt = KsWirePacket.from_ks(ks, step=4, trigger=0, round=3)
    assert decode(encode(pkt)).ks() == ks
    assert pkt.messages == message_count(ks) == 1
    assert KsWirePacket.from_ks(KsPacket(1, 0.0, (0,), ()), step=0, trigger=0,
                                   round=0).messages == 1


def test_numpy_arrays_become_plain_tuples_at_the_edge():
    pose = as_poses(np.array([[1.0, 2.0, 3.0]]))
    state = WorldState(step=0, time=0.0, captures=0, taken=0, preserved=0, score=0, swat_ids=(2,),
                       swat_pose=pose, scout_ids=(), scout_pose=(),
                       target_ids=as_ints(np.array([5, 6])), target_pose=pose * 2,
                       resource_ids=(7,), resource_pos=as_points(np.array([[3, 4.5]])), utility=0.0,
                       defender_ids=(), defender_task=())
    assert decode(encode(state)) == state
    assert type(state.target_ids[0]) is int and state.resource_pos[0] == (3.0, 4.5)


# ---------------------------------------------------------------- malformed input
def _payload(version, tag, fields) -> bytes:
    return msgpack.packb([version, tag, fields], use_bin_type=True)


def _fields(msg) -> list:
    return list(msgpack.unpackb(encode(msg))[2])


def dropped(data, reason: str) -> None:
    drops = DropCounter()
    assert decode(data, drops) is None
    assert drops.as_dict() == {reason: 1}


@SETTINGS
@given(st.binary(max_size=200))
def test_random_bytes_are_dropped_and_counted(data):
    drops = DropCounter()
    assert decode(data, drops) is None
    assert drops.total == 1


@SETTINGS
@given(ANY_MESSAGE, st.data())
def test_corrupted_payloads_never_raise(msg, data):
    _corrupt_and_decode(msg, data)


def _corrupt_and_decode(msg, data) -> None:
    """1 to 4 bytes of `msg`'s encoding overwritten: decoded to some valid message, or
    dropped with exactly one count; nothing raised."""
    raw = bytearray(encode(msg))
    for _ in range(data.draw(st.integers(1, 4))):
        raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    drops = DropCounter()
    out = decode(bytes(raw), drops)
    assert (out is None) == (drops.total == 1)
    assert out is None or type(out) in MESSAGE_TYPES


ALL_TAGS = [cls.TAG for cls in MESSAGE_TYPES]
ANY_VALUE = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(),
              st.text(max_size=8), st.binary(max_size=8)),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=3), inner,
                                                                max_size=3),
    max_leaves=12)


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(ALL_TAGS), st.data())
def test_structured_mutations_of_every_message_type_never_raise(tag, data):
    """Any field of any message type replaced by a value of any shape (or fields dropped,
    added, reordered): the decoder returns a valid message of that type or drops exactly
    one, counted by reason; nothing escapes."""
    fields = _fields(sample(tag))
    for _ in range(data.draw(st.integers(1, 3))):
        how = data.draw(st.sampled_from(["replace", "drop", "add", "swap"]))
        if how == "replace" and fields:
            fields[data.draw(st.integers(0, len(fields) - 1))] = data.draw(ANY_VALUE)
        elif how == "drop" and fields:
            fields.pop(data.draw(st.integers(0, len(fields) - 1)))
        elif how == "add":
            fields.insert(data.draw(st.integers(0, len(fields))), data.draw(ANY_VALUE))
        elif how == "swap" and len(fields) > 1:
            i = data.draw(st.integers(0, len(fields) - 1))
            j = data.draw(st.integers(0, len(fields) - 1))
            fields[i], fields[j] = fields[j], fields[i]
    try:
        raw = _payload(SCHEMA, tag, fields)
    except (TypeError, ValueError, OverflowError):  # msgpack cannot even pack it
        return
    drops = DropCounter()
    out = decode(raw, drops)
    assert (out is None) == (drops.total == 1)
    assert out is None or type(out).TAG == tag


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(ALL_TAGS), st.data())
def test_corrupted_bytes_of_every_message_type_never_raise(tag, data):
    _corrupt_and_decode(sample(tag), data)


@pytest.mark.parametrize("tag", ["coal", "state", "info"])
def test_every_truncation_is_dropped_as_malformed(tag):
    data = encode(sample(tag))
    for n in range(len(data)):
        dropped(data[:n], "malformed")


def test_trailing_bytes_are_malformed():
    dropped(encode(sample("done")) + b"\x00", "malformed")


def test_wrong_schema_version():
    fields = _fields(sample("done"))
    dropped(_payload(SCHEMA + 1, "done", fields), "version")
    dropped(_payload(str(SCHEMA), "done", fields), "version")
    dropped(_payload(True, "done", fields), "version")


def test_unknown_tag():
    dropped(_payload(SCHEMA, "teleport", [1, 2]), "unknown_tag")
    dropped(_payload(SCHEMA, 7, [1, 2]), "unknown_tag")
    dropped(msgpack.packb([SCHEMA, b"done", [1, 2]], use_bin_type=True), "unknown_tag")


def test_wrong_field_count():
    dropped(_payload(SCHEMA, "done", [1]), "fields")
    dropped(_payload(SCHEMA, "done", [1, 2, 3]), "fields")
    dropped(_payload(SCHEMA, "done", {"step": 1}), "fields")


@pytest.mark.parametrize("index, value", [
    (5, "zero"),  # sender: str for int
    (5, 1.0),  # sender: float for int
    (5, True),  # sender: bool for int
    (7, "now"),  # sent_at: str for float
    (8, [1]),  # cell: one int for a pair
    (8, [1, 2, 3]),
    (9, [1.0, "x"]),  # position
    (11, "0.5"),  # utility: str for float
    (12, [1, 2.5]),  # best: float task
    (12, 3),  # best: int for a tuple
    (13, 3),  # chains: an int for a tuple (each chain is the robot's to check)
    (0, b"r1"),  # run: bin for str
])
def test_wrong_field_types(index, value):
    fields = _fields(sample("coal"))
    fields[index] = value
    dropped(_payload(SCHEMA, "coal", fields), "types")


@pytest.mark.parametrize(("index", "value"), [
    (16, [1.5, math.nan, None, 2.0]),  # a cell age that is not finite
    (16, [None, math.inf, None, None]),
    (16, [1.5, True, None, 2.0]),  # a bool for a float
    (16, [1.5, "x", None, 2.0]),
    (16, 7),
    (5, [True, 1, False]),  # a flag that is an int
    (5, [True, None, False]),
])
def test_cell_ages_and_flags_are_checked_item_by_item(index, value):
    fields = _fields(sample("view"))
    fields[index] = value
    dropped(_payload(SCHEMA, "view", fields), "types")


def test_cell_ages_keep_their_unseen_cells_and_become_floats():
    fields = _fields(sample("view"))
    fields[16] = [None, 3, 1.5, None]
    msg = decode(_payload(SCHEMA, "view", fields))
    assert msg.cell_age == (None, 3.0, 1.5, None) and type(msg.cell_age[1]) is float
    fields[16] = [0.5, 3.0, 1.5, 2.0]
    assert decode(_payload(SCHEMA, "view", fields)).cell_age == (0.5, 3.0, 1.5, 2.0)
    # a sender's float subclass (numpy's) is a float, as in every other float field
    view = dataclasses.replace(sample("view"), cell_age=(np.float64(2.5), None, None, 1.0))
    assert decode(encode(view)).cell_age == (2.5, None, None, 1.0)


def test_a_chain_msgpack_cannot_carry_is_refused_at_the_sender():
    pkt = dataclasses.replace(sample("coal"), chains=(((), 2**64, 0.5),))
    with pytest.raises(ValueError, match="msgpack cannot carry"):
        encode(pkt)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_floats_are_refused(bad):
    fields = _fields(sample("cmd"))
    fields[2] = bad
    dropped(_payload(SCHEMA, "cmd", fields), "types")
    with pytest.raises(ValueError, match="v"):
        encode(VelocityCommand(step=1, robot=1, v=bad, omega=0.0, task=-1))


def test_values_the_types_cannot_express():
    fields = _fields(sample("info"))
    fields[3] = "fast"
    dropped(_payload(SCHEMA, "info", fields), "values")
    fields = _fields(sample("state"))
    fields[12] = [9, 10]  # two resource ids, one position
    dropped(_payload(SCHEMA, "state", fields), "values")


def test_oversized_payloads_are_dropped_before_unpacking():
    dropped(b"\x00" * (MAX_SIZE + 1), "oversized")
    big = sample("done")
    with pytest.raises(ValueError, match="limit"):
        encode(WorldState(step=0, time=0.0, captures=0, taken=0, preserved=0, score=0, swat_ids=(),
                          swat_pose=(), scout_ids=(), scout_pose=(), target_ids=(), target_pose=(),
                          resource_ids=tuple(range(200_000)), resource_pos=((0.0, 0.0),) * 200_000,
                          utility=0.0, defender_ids=(), defender_task=()))
    assert decode(encode(big)) == big


def test_extension_types_maps_and_non_bytes_are_refused():
    ext = msgpack.packb([SCHEMA, "done", [msgpack.ExtType(1, b"x"), 2]])
    dropped(ext, "malformed")
    dropped(msgpack.packb({"v": SCHEMA}), "envelope")
    dropped(msgpack.packb({1: 2}), "malformed")  # strict map keys
    dropped(msgpack.packb([SCHEMA, "done"]), "envelope")
    dropped("not bytes", "not_bytes")
    dropped(None, "not_bytes")


def test_decode_counts_in_the_module_counter_by_default():
    before = DROPS["unknown_tag"]
    assert decode(_payload(SCHEMA, "nope", [])) is None
    assert DROPS["unknown_tag"] == before + 1


def test_encode_refuses_what_would_not_decode():
    with pytest.raises(ValueError, match="step"):
        encode(EpisodeEnd(step=np.int64(3), reason="x"))
    with pytest.raises(ValueError, match="not a wire message"):
        encode(KsPacket(1, 0.0, None, ()))  # type: ignore[arg-type]


# ---------------------------------------------------------------- keys
def test_builders_produce_the_documented_keys():
    assert keys.world_info("r1") == "swarm/r1/world/info"
    assert keys.world_state("r1") == "swarm/r1/world/state"
    assert keys.command("r1", "scout", 12) == "swarm/r1/cmd/scout/12"
    assert keys.commands("r1") == "swarm/r1/cmd/**"
    assert keys.round_done("r1", "swat", 3) == "swarm/r1/done/swat/3"
    assert keys.rounds_done("r1") == "swarm/r1/done/**"
    assert keys.team_view("r1", "scout") == "swarm/r1/view/scout"
    assert keys.round_go("r1", "swat") == "swarm/r1/go/swat"
    assert keys.episode_end("r1") == "swarm/r1/end"
    assert keys.alive_robot("swarm/r1/alive/swat/3") == ("swat", 3)
    assert keys.alive_robot("swarm/r1/alive/swat/x") is None
    assert keys.alive_robot("swarm/r1/cmd/swat/3") is None
    assert keys.coal("r1", "swat", (2, -1)) == "swarm/r1/coal/swat/2/-1"
    assert keys.coal_team("r1", "swat") == "swarm/r1/coal/swat/**"
    assert keys.alive("r1", "swat", 3) == "swarm/r1/alive/swat/3"
    assert keys.alive_all("r1") == "swarm/r1/alive/**"
    assert keys.run_all("r1") == "swarm/r1/**"
    assert keys.ROUTER_SYNC == "swarm/@router/sync"


def test_cells_are_six_tenths_of_the_range_and_a_robot_hears_those_within_range():
    assert keys.cell_side(20.0) == 12.0
    assert keys.cell_of((45.0, 10.0), 12.0) == (3, 0)
    assert keys.cell_of((-0.1, 40.0), 20.0) == (-1, 2)
    got = keys.coal_in_range("r1", "swat", (45.0, 10.0), 20.0)
    cells = keys.cells_in_range((45.0, 10.0), 12.0, 20.0)
    assert got == [f"swarm/r1/coal/swat/{cx}/{cy}" for cx, cy in cells]
    # of the 4 x 4 cells that the square of +-20 m touches, the one whose nearest point,
    # (60, 24), is 20.5 m away holds no point within range
    square = keys.cells_around((45.0, 10.0), 12.0, 20.0)
    assert len(square) == 16 and set(square) - set(cells) == {(5, 2)}


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e4, 1e4) | st.sampled_from([0.0, -5e-324, 5e-324, 20.0, 100.0, -20.0]),
       st.floats(-1e4, 1e4) | st.sampled_from([0.0, 40.0, -5e-324]),
       st.floats(0.01, 100.0) | st.sampled_from([1.0, 20.0]),
       st.floats(0.0, 2 * math.pi), st.floats(0.0, 1.0) | st.just(1.0))
def test_the_cells_around_a_position_hold_every_point_within_range(x, y, cell, angle, frac):
    q = (x + frac * cell * math.cos(angle), y + frac * cell * math.sin(angle))
    exact = (Fraction(q[0]) - Fraction(x)) ** 2 + (Fraction(q[1]) - Fraction(y)) ** 2
    around = keys.cells_around((x, y), cell)
    assert len(around) == 9
    side = keys.cell_side(cell)
    in_range = keys.cells_in_range((x, y), side, cell)
    assert set(in_range) <= set(keys.cells_around((x, y), side, cell))
    assert len(in_range) <= 21
    if exact <= Fraction(cell) ** 2:  # within range in exact arithmetic
        assert keys.cell_of(q, cell) in around
        assert keys.cell_of(q, side) in in_range


def test_cells_out_of_range_are_not_heard():
    # every cell kept holds a point within range; each one dropped holds none
    side, r = keys.cell_side(20.0), 20.0
    for x, y in [(45.0, 10.0), (0.0, 0.0), (12.0, 12.0), (99.9, 50.1), (-3.5, 7.25)]:
        for cx, cy in keys.cells_around((x, y), side, r):
            nx = min(max(x, cx * side), (cx + 1) * side)
            ny = min(max(y, cy * side), (cy + 1) * side)
            near = math.hypot(nx - x, ny - y)
            assert ((cx, cy) in keys.cells_in_range((x, y), side, r)) == (near <= r + 1e-6)


def test_cover_at_float_edges():
    # a float quotient rounds onto the next border here; the exact floors do not
    assert keys.cell_of((1.0 - 2**-53, 0.0), 1.0) == (0, 0)
    assert (0, 0) in keys.cells_around((-5e-324, 0.0), 1.0)
    assert len(keys.cells_around((-5e-324, 0.0), 1.0)) == 9


@pytest.mark.parametrize("bad", ["a/b", "*", "**", "r$1", "#", "what?", "", "a b", "@x", 3])
def test_invalid_run_ids_and_team_names_raise(bad):
    with pytest.raises(ValueError, match="run id"):
        keys.world_info(bad)
    with pytest.raises(ValueError, match="team"):
        keys.coal("r1", bad, (0, 0))
    with pytest.raises(ValueError, match="team"):
        keys.alive("r1", bad, 0)


def test_invalid_robot_ids_and_cells_raise():
    for bad in (-1, True, 1.5):
        with pytest.raises(ValueError, match="robot id"):
            keys.command("r1", "swat", bad)
    with pytest.raises(ValueError, match="cell side"):
        keys.cells_around((0.0, 0.0), 0.0)
    with pytest.raises(ValueError, match="finite"):
        keys.cell_of((math.nan, 0.0), 20.0)


def test_the_error_names_the_bad_character():
    with pytest.raises(ValueError, match=r"contains '/'"):
        keys.run_all("run/1")


# ---------------------------------------------------------------- the receiver's header
@pytest.mark.parametrize("tag", [cls.TAG for cls in MESSAGE_TYPES])
def test_a_receiver_reads_a_coalition_packets_header_before_its_fields(tag):
    msg = sample(tag)
    env = unpack(encode(msg))
    assert decode_envelope(env) == msg  # one unpack, then every field checked
    head = radio_head(env)
    if isinstance(msg, RadioHeader):
        assert head == (msg.run, msg.team, msg.sender, *msg.position)
    else:
        assert head is None


def test_a_header_is_read_without_the_rest_and_the_rest_still_checked():
    version, tag, values = unpack(encode(sample("coal")))
    broken = list(values)
    broken[-1] = "not chains"  # the chains are the receiver's to check
    env = (version, tag, tuple(broken))
    assert radio_head(env) == (HEADER["run"], HEADER["team"], HEADER["sender"],
                               *HEADER["position"])
    assert decode_envelope(env) == "types"
    for i, bad in ((0, 5), (5, "7"), (9, ("x", 1.0)), (9, (1.0,))):  # run, sender, position
        wrong = list(values)
        wrong[i] = bad
        assert radio_head((version, tag, tuple(wrong))) is None
    assert unpack(b"\x93\x01") == "malformed" and unpack("text") == "not_bytes"


def test_a_filter_drops_what_is_out_of_range_or_unlinked_before_checking_it():
    counters, drops = Counters(), DropCounter()
    f = PacketFilter(HEADER["run"], HEADER["team"], robot=50, radio_range=20.0,
                     counters=counters, drops=drops)
    version, tag, values = unpack(encode(sample("coal")))
    garbled = list(values)
    garbled[-1] = "not chains"
    data = msgpack.packb([version, tag, garbled])
    x, y = HEADER["position"]
    assert f.one(data, (x + 30.0, y)) is None and drops.as_dict() == {"out_of_range": 1}
    assert f.one(data, (x + 1.0, y)) is None and drops["types"] == 1  # in range: checked
    f.neighbours = frozenset({HEADER["sender"] + 1})
    assert f.one(encode(sample("coal")), (x + 1.0, y)) is None and drops["not_neighbour"] == 1
    f.neighbours = frozenset({HEADER["sender"]})
    assert f.one(encode(sample("coal")), (x + 1.0, y)) == sample("coal")
    assert counters.dropped == 3

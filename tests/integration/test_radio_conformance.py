"""One conformance suite for every Radio (STYLE rule 2): in memory and over Zenoh.

The Zenoh side runs a router session on a free loopback port and one client session per
robot, multicast scouting off. `deliver()` is a barrier, not a sleep: every session does a
round trip to the router twice (the first pass flushes what was sent through the router,
the second makes sure what the router routed has arrived), so "nothing arrived" is a fact
and not a guess. Positive checks still poll with a hard deadline.
"""
from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Iterator

import pytest

from swarm.protocol import keys
from swarm.protocol.codec import encode
from swarm.protocol.messages import CoalitionPacket, Point, WorldInfo
from swarm.transport.radio import MemoryAir, Radio

RUN = "conf"
RANGE = 20.0  # metres; also the cell side
DEADLINE = 5.0  # seconds a positive check may wait
CHAINS = ((((0, 1), (3, 2)), 2, 0.5), ((), 1, 0.0))


def packet(rnd: int = 0, best: tuple[int, ...] | None = (1, -1, 2)) -> CoalitionPacket:
    return CoalitionPacket("", "", 7, 1, rnd, -1, -1, 0.0, (0, 0), (0.0, 0.0), 12345, 0.75,
                           best, CHAINS)


def foreign(run: str, team: str, position: Point) -> bytes:
    pkt = CoalitionPacket(run, team, 7, 1, 0, 99, 0, 0.0, keys.cell_of(position, RANGE), position,
                          1, 0.1, None, ())
    return encode(pkt)


class MemoryFabric:
    polls = False

    def __init__(self) -> None:
        self.air = MemoryAir(capacity=32, radio_range=RANGE)
        self.air_wide = MemoryAir(capacity=8, radio_range=None)
        self._injectors: dict[tuple[str, str, Point], int] = {}

    def radio(self, robot: int, position: Point, *, team: str = "swat", run: str = RUN,
              ranged: bool = True) -> Radio:
        air = self.air if ranged else self.air_wide
        return air.radio(run=run, team=team, robot=robot, position=position)

    def settle(self) -> None:
        pass

    def inject(self, data: bytes, position: Point, team: str = "swat") -> None:
        where = (RUN, team, position)
        if where not in self._injectors:
            self._injectors[where] = self.air.radio(run=RUN, team=team, robot=900 + len(
                self._injectors), position=position).index
        self.air.net.broadcast(self._injectors[where], data, 0)

    def deliver(self) -> None:
        self.air.advance()
        self.air_wide.advance()

    def close(self) -> None:
        pass


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class ZenohFabric:
    polls = True

    def __init__(self) -> None:
        from swarm.transport import zenoh as zt

        self.zt = zt
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.router = zt.Router(self.endpoint)
        self.raw = zt.client_session(self.endpoint)  # a misbehaving publisher
        self.radios: list[zt.ZenohRadio] = []

    def radio(self, robot: int, position: Point, *, team: str = "swat", run: str = RUN,
              ranged: bool = True) -> Radio:
        r = self.zt.ZenohRadio.connect(self.endpoint, run=run, team=team, robot=robot,
                                       position=position, radio_range=RANGE,
                                       radio="sim" if ranged else "real")
        self.radios.append(r)
        return r

    def settle(self) -> None:
        for r in self.radios:
            assert r.sync(), "no answer from the router"
        assert self.zt.sync(self.raw)

    def inject(self, data: bytes, position: Point, team: str = "swat") -> None:
        self.raw.put(keys.coal(RUN, team, keys.cell_of(position, RANGE)), data)

    def deliver(self) -> None:
        self.settle()
        self.settle()

    def close(self) -> None:
        for r in self.radios:
            r.close()
        self.raw.close()
        self.router.close()


def gather(fabric: MemoryFabric | ZenohFabric, radio: Radio, n: int) -> list[CoalitionPacket]:
    """What `radio` receives, polling until `n` packets or the deadline."""
    out = list(radio.receive())
    end = time.monotonic() + DEADLINE
    while fabric.polls and len(out) < n and time.monotonic() < end:
        time.sleep(0.005)
        out += radio.receive()
    return out


def _threads() -> set[str]:
    return {t.name for t in threading.enumerate()}


@pytest.fixture(params=["memory", pytest.param("zenoh", marks=pytest.mark.timeout(60))])
def fabric(request: pytest.FixtureRequest) -> Iterator[MemoryFabric | ZenohFabric]:
    before = _threads()
    f: MemoryFabric | ZenohFabric = MemoryFabric() if request.param == "memory" \
        else ZenohFabric()
    try:
        yield f
    finally:
        f.close()
        end = time.monotonic() + DEADLINE
        while _threads() - before and time.monotonic() < end:
            time.sleep(0.01)
        assert not _threads() - before, f"threads left behind: {_threads() - before}"


def test_a_packet_reaches_every_robot_in_range_and_only_those(fabric):
    sender = fabric.radio(0, (50.0, 50.0))
    near = [fabric.radio(1, (60.0, 50.0)), fabric.radio(2, (50.0, 69.9)),
            fabric.radio(3, (35.9, 64.0)), fabric.radio(4, (70.0, 50.0))]  # 4: exactly 20 m
    beyond = fabric.radio(5, (70.0, 70.0))  # 28 m, in a neighbouring cell
    far = fabric.radio(6, (95.0, 5.0))  # in no cell around the sender
    fabric.settle()
    sender.broadcast(packet())
    fabric.deliver()
    for r in near:
        got = gather(fabric, r, 1)
        assert len(got) == 1, r.position
        p = got[0]
        assert (p.run, p.team, p.sender, p.seq) == (RUN, "swat", 0, 0)
        assert (p.cell, p.position) == ((2, 2), (50.0, 50.0))
        assert (p.key, p.utility, p.best, p.chains, p.round) == (12345, 0.75, (1, -1, 2),
                                                                 CHAINS, 0)
        assert p.ks().chains == CHAINS
        assert r.counters.delivered == 1
    for r in (beyond, far, sender):
        assert r.receive() == []
    assert sender.counters.packets == 1 and sender.counters.messages == len(CHAINS)


def test_a_robot_does_not_receive_its_own_packet(fabric):
    me = fabric.radio(0, (10.0, 10.0))
    other = fabric.radio(1, (15.0, 10.0))
    fabric.settle()
    me.broadcast(packet())
    fabric.deliver()
    assert len(gather(fabric, other, 1)) == 1
    assert me.receive() == []
    assert me.drops.total == 0  # an echo is not a drop


def test_malformed_bytes_on_a_coal_key_are_dropped_and_counted(fabric):
    rx = fabric.radio(0, (10.0, 10.0))
    tx = fabric.radio(1, (12.0, 10.0))
    fabric.settle()
    info = WorldInfo(RUN, "default", 1, "lockstep", "sim", 100.0, 1.0, 200, 20.0, (0,), (1,),
                     (2,), "ks2", 0, "{}")
    for junk in (b"\xc1", b"not msgpack at all", os.urandom(64), encode(info), b""):
        fabric.inject(junk, (11.0, 11.0))
    fabric.deliver()
    tx.broadcast(packet())
    fabric.deliver()
    got = gather(fabric, rx, 1)
    assert [p.sender for p in got] == [1]  # the radio still works
    assert rx.drops.total == 5 and rx.counters.dropped == 5
    assert rx.drops["not_coalition"] == 1
    assert rx.counters.delivered == 1


def test_packets_of_another_team_or_run_are_not_delivered(fabric):
    rx = fabric.radio(0, (10.0, 10.0))
    scout = fabric.radio(1, (11.0, 10.0), team="scout")
    stranger = fabric.radio(2, (12.0, 10.0), run="other")
    mate = fabric.radio(3, (13.0, 10.0))
    fabric.settle()
    scout.broadcast(packet())
    stranger.broadcast(packet())
    fabric.inject(foreign("other", "swat", (11.0, 11.0)), (11.0, 11.0))  # wrong run, our key
    fabric.inject(foreign(RUN, "scout", (11.0, 11.0)), (11.0, 11.0))  # wrong team, our key
    fabric.deliver()
    mate.broadcast(packet())
    fabric.deliver()
    assert [p.sender for p in gather(fabric, rx, 1)] == [3]
    assert rx.drops["foreign_run"] == 1 and rx.drops["foreign_team"] == 1
    assert scout.receive() == [] and stranger.receive() == []


def test_the_order_of_one_senders_packets_is_preserved(fabric):
    tx = fabric.radio(0, (30.0, 30.0))
    other = fabric.radio(1, (31.0, 30.0))
    rx = fabric.radio(2, (35.0, 35.0))
    fabric.settle()
    for rnd in range(20):
        tx.broadcast(packet(rnd, best=None))
        other.broadcast(packet(100 + rnd))
    fabric.deliver()
    got = gather(fabric, rx, 40)
    assert [p.round for p in got if p.sender == 0] == list(range(20))
    assert [p.seq for p in got if p.sender == 0] == list(range(20))
    assert [p.round for p in got if p.sender == 1] == list(range(100, 120))


def test_order_is_preserved_when_the_sender_changes_cells(fabric):
    tx = fabric.radio(0, (19.0, 10.0))  # cell (0, 0)
    rx = fabric.radio(1, (21.0, 12.0))  # cell (1, 0): in range before and after
    fabric.settle()
    for rnd in range(10):
        if rnd == 5:
            tx.move((22.0, 10.0))  # cell (1, 0)
        tx.broadcast(packet(rnd))
    fabric.deliver()
    got = gather(fabric, rx, 10)
    assert [p.round for p in got] == list(range(10))
    assert {p.cell for p in got} == {(0, 0), (1, 0)}


def test_after_a_move_across_a_cell_border_a_robot_hears_its_new_neighbours(fabric):
    mover = fabric.radio(0, (10.0, 10.0))  # cell (0, 0)
    old = fabric.radio(1, (5.0, 10.0))  # 5 m before the move, 25 m after
    new = fabric.radio(2, (45.0, 10.0))  # cell (2, 0): not heard before the move
    fabric.settle()
    new.broadcast(packet(0))
    fabric.deliver()
    assert mover.receive() == []
    mover.move((30.0, 10.0))  # cell (1, 0)
    fabric.settle()
    new.broadcast(packet(1))
    old.broadcast(packet(2))
    mover.broadcast(packet(3))
    fabric.deliver()
    assert [(p.sender, p.round) for p in gather(fabric, mover, 1)] == [(2, 1)]
    got = gather(fabric, new, 1)
    assert [(p.sender, p.cell, p.position) for p in got] == [(0, (1, 0), (30.0, 10.0))]
    assert [p.round for p in old.receive()] == []


def test_without_the_range_filter_the_whole_team_hears(fabric):
    a = fabric.radio(0, (1.0, 1.0), ranged=False)
    b = fabric.radio(1, (99.0, 99.0), ranged=False)
    c = fabric.radio(2, (50.0, 50.0), team="scout", ranged=False)
    fabric.settle()
    a.broadcast(packet())
    fabric.deliver()
    assert [p.sender for p in gather(fabric, b, 1)] == [0]
    assert c.receive() == [] and a.receive() == []


@pytest.mark.timeout(60)
def test_zenoh_start_up_errors_are_one_clear_line():
    from swarm.transport import zenoh as zt
    from swarm.transport.radio import TransportError

    before = _threads()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with zt.Router(endpoint):
        with pytest.raises(TransportError, match="port in use") as err:
            zt.Router(endpoint)
        assert "\n" not in str(err.value) and ".rs:" not in str(err.value)
    with pytest.raises(TransportError, match="is it running"):
        zt.ZenohRadio.connect(endpoint, run=RUN, team="swat", robot=0, position=(0.0, 0.0))
    # the port is free again after close; a bad name does not leak the session it opened
    with zt.Router(endpoint), pytest.raises(ValueError, match="team"):
        zt.ZenohRadio.connect(endpoint, run=RUN, team="sw/at", robot=0, position=(0, 0))
    assert _threads() <= before

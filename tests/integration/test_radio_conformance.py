"""One conformance suite for every `Radio` (docs/conventions.md): in memory and over Zenoh.

Both fabrics give each radio the same radio graph, computed from the robots' positions as
the problem's is (same run and team, within `RANGE`, or the whole team), through
`Radio.reach`; the memory one over a `MemoryNetwork`, the Zenoh one over a router session
on a free loopback port and one client session per robot, multicast scouting off.
`deliver()` is a barrier, not a sleep: over Zenoh every session does a round trip to the
router twice (the first pass flushes what was sent through the router, the second makes
sure what the router routed has arrived), so "nothing arrived" is a fact and not a guess.
Positive checks still poll with a hard deadline. What only a radio over bytes can meet
(malformed bytes, foreign runs and teams on our keys, the stamped header) is Zenoh's alone.
"""
from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest

from swarm.protocol import keys
from swarm.protocol.codec import encode
from swarm.protocol.messages import KsWirePacket, Point, WorldInfo
from swarm.transport.base import Envelope, Radio
from swarm.transport.memory import MemoryNetwork
from tests.integration.procs import free_port

RUN = "conf"
RANGE = 20.0  # metres; cells of keys.cell_side(RANGE), 12 m
DEADLINE = 5.0  # seconds a positive check may wait
CHAINS = ((((0, 1), (3, 2)), 2, 0.5), ((), 1, 0.0))
CAPACITY = 64


def packet(rnd: int = 0, best: tuple[int, ...] | None = (1, -1, 2)) -> KsWirePacket:
    return KsWirePacket(step=7, trigger=1, round=rnd, key=12345, utility=0.75, best=best,
                           chains=CHAINS)


def send(radio: Radio, pkt: KsWirePacket) -> None:
    radio.broadcast(pkt, pkt.messages)


def foreign(run: str, team: str, position: Point) -> bytes:
    pkt = KsWirePacket(run=run, team=team, step=7, trigger=1, round=0, sender=99, seq=0,
                          cell=keys.cell_of(position, keys.cell_side(RANGE)), position=position, key=1,
                          utility=0.1, best=None, chains=())
    return encode(pkt)


class Fabric:
    """Radios by robot id, and the radio graph their positions make."""

    polls = False

    def __init__(self) -> None:
        self.placed: dict[int, tuple[Radio, str, str, bool]] = {}  # robot -> radio, run, team

    def add(self, robot: int, radio: Radio, run: str, team: str, ranged: bool) -> Radio:
        self.placed[robot] = (radio, run, team, ranged)
        self.rewire()
        return radio

    def move(self, radio: Radio, position: Point) -> None:
        radio.move(position)
        self.rewire()

    def rewire(self) -> None:
        for me, (radio, run, team, ranged) in self.placed.items():
            radio.reach([other for other, (r, run2, team2, _) in self.placed.items()
                         if other != me and (run2, team2) == (run, team)
                         and (not ranged or math.dist(r.position, radio.position) <= RANGE)])


class MemoryFabric(Fabric):
    def __init__(self) -> None:
        super().__init__()
        self.net = MemoryNetwork([() for _ in range(CAPACITY)])

    def radio(self, robot: int, position: Point, *, team: str = "swat", run: str = RUN,
              ranged: bool = True) -> Radio:
        r = self.net.radio(robot)
        r.move(position)
        return self.add(robot, r, run, team, ranged)

    def settle(self) -> None:
        pass

    def deliver(self) -> None:
        self.net.advance()

    def close(self) -> None:
        pass



class ZenohFabric(Fabric):
    """Radios over Zenoh: read from Zenoh's channels (as a lockstep agent's), or, with
    `notify`, from the callback's queue, waking the reader (as a realtime agent's)."""

    polls = True

    def __init__(self, notify: bool = False) -> None:
        from swarm.transport import zenoh as zt

        super().__init__()
        self.notified = 0
        self.notify = self._notified if notify else None
        self.zt = zt
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.router = zt.Router(self.endpoint)
        self.raw = zt.client_session(self.endpoint)  # a misbehaving publisher
        self.radios: list[Any] = []

    def radio(self, robot: int, position: Point, *, team: str = "swat", run: str = RUN,
              ranged: bool = True) -> Radio:
        r = self.zt.ZenohRadio.connect(self.endpoint, run=run, team=team, robot=robot,
                                       position=position, radio_range=RANGE,
                                       radio="sim" if ranged else "real",
                                       notify=self.notify)
        self.radios.append(r)
        return self.add(robot, r, run, team, ranged)

    def _notified(self) -> None:
        self.notified += 1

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


def envelopes(fabric: Fabric, radio: Radio, n: int) -> list[Envelope]:
    """What `radio` receives, polling until `n` envelopes or the deadline. A Zenoh radio with
    `notify` queues each subscription's samples on that subscription's own thread, so a
    sender heard through two cells (it moved) may have a later packet queued before an
    earlier one; its order holds within one `receive` (swarm/transport/zenoh.py), so the `n`
    samples are awaited before the first `receive`."""
    end = time.monotonic() + DEADLINE
    if getattr(radio, "notifies", False):  # a Zenoh radio with notify
        while radio.queued < n and time.monotonic() < end:  # type: ignore[attr-defined]
            time.sleep(0.005)
    out = radio.receive()
    while fabric.polls and len(out) < n and time.monotonic() < end:
        time.sleep(0.005)
        out += radio.receive()
    return out


def gather(fabric: Fabric, radio: Radio, n: int) -> list[KsWirePacket]:
    """The packets `radio` receives (`envelopes`)."""
    return [e.payload for e in envelopes(fabric, radio, n)]


def senders(fabric: Fabric, radio: Radio, n: int) -> list[int]:
    """Who sent what `radio` receives (`Envelope.sender`)."""
    return [e.sender for e in envelopes(fabric, radio, n)]


def _threads() -> set[threading.Thread]:
    return set(threading.enumerate())


def _threads_left(before: set[threading.Thread]) -> list[str]:
    """The names of threads started since `before` that are still alive after waiting up to
    `DEADLINE` for them to end: Zenoh ends a session's callback threads (`pyo3-closure`)
    asynchronously, shortly after `close()` returns."""
    end = time.monotonic() + DEADLINE
    while (left := [t for t in _threads() - before if t.is_alive()]) and time.monotonic() < end:
        time.sleep(0.01)
    return sorted(t.name for t in left)


@pytest.fixture(params=["memory", pytest.param("zenoh", marks=pytest.mark.timeout(60)),
                        pytest.param("zenoh-notify", marks=pytest.mark.timeout(60))])
def fabric(request: pytest.FixtureRequest) -> Iterator[Fabric]:
    before = _threads()
    f: Fabric = MemoryFabric() if request.param == "memory" else \
        ZenohFabric(notify=request.param == "zenoh-notify")
    try:
        yield f
    finally:
        f.close()
        assert not (left := _threads_left(before)), f"threads left behind: {left}"


def test_a_packet_reaches_every_robot_in_range_and_only_those(fabric):
    sender = fabric.radio(0, (50.0, 50.0))
    near = [fabric.radio(1, (60.0, 50.0)), fabric.radio(2, (50.0, 69.9)),
            fabric.radio(3, (35.9, 64.0)), fabric.radio(4, (70.0, 50.0))]  # 4: exactly 20 m
    beyond = fabric.radio(5, (70.0, 70.0))  # 28 m, in a cell it hears
    far = fabric.radio(6, (95.0, 5.0))  # hears no cell the sender is in
    fabric.settle()
    send(sender, packet())
    fabric.deliver()
    for r in near:
        got = gather(fabric, r, 1)
        assert len(got) == 1, r.position
        p = got[0]
        assert (p.key, p.utility, p.best, p.chains, p.round) == (12345, 0.75, (1, -1, 2),
                                                                 CHAINS, 0)
        assert p.ks().chains == CHAINS
        assert r.counters.delivered == 1
    for r in (beyond, far, sender):
        assert r.receive() == []
    # one packet and its messages per neighbour reached, as the paper counts them
    assert sender.counters.packets == 4 and sender.counters.messages == 4 * len(CHAINS)


def test_the_envelope_names_the_sender(fabric):
    a = fabric.radio(3, (10.0, 10.0))
    b = fabric.radio(7, (15.0, 10.0))
    fabric.settle()
    send(a, packet())
    fabric.deliver()
    assert senders(fabric, b, 1) == [3]


def test_a_robot_does_not_receive_its_own_packet(fabric):
    me = fabric.radio(0, (10.0, 10.0))
    other = fabric.radio(1, (15.0, 10.0))
    fabric.settle()
    send(me, packet())
    fabric.deliver()
    assert len(gather(fabric, other, 1)) == 1
    assert me.receive() == []
    assert me.drops.total == 0  # an echo is not a drop


def test_unread_packets_wait_for_the_receiver(fabric):
    tx = fabric.radio(0, (10.0, 10.0))
    rx = fabric.radio(1, (12.0, 10.0))
    fabric.settle()
    send(tx, packet(0))
    fabric.deliver()
    send(tx, packet(1))
    fabric.deliver()
    assert [p.round for p in gather(fabric, rx, 2)] == [0, 1]


def test_the_order_of_one_senders_packets_is_preserved(fabric):
    tx = fabric.radio(0, (30.0, 30.0))
    other = fabric.radio(1, (31.0, 30.0))
    rx = fabric.radio(2, (35.0, 35.0))
    fabric.settle()
    for rnd in range(20):
        send(tx, packet(rnd, best=None))
        send(other, packet(100 + rnd))
    fabric.deliver()
    got = gather(fabric, rx, 40)
    assert [p.round for p in got if p.round < 100] == list(range(20))
    assert [p.round for p in got if p.round >= 100] == list(range(100, 120))


def test_order_is_preserved_when_the_sender_changes_cells(fabric):
    tx = fabric.radio(0, (19.0, 10.0))  # cell (1, 0)
    rx = fabric.radio(1, (21.0, 12.0))  # in range before and after
    fabric.settle()
    for rnd in range(10):
        if rnd == 5:
            fabric.move(tx, (25.0, 10.0))  # cell (2, 0)
        send(tx, packet(rnd))
    fabric.deliver()
    assert [p.round for p in gather(fabric, rx, 10)] == list(range(10))


@pytest.mark.timeout(60)
def test_a_notifying_zenoh_radio_counts_the_samples_it_has_queued():
    """What `envelopes` waits on: the samples the callback threads queued, taken by one
    `receive`; a radio that reads Zenoh's channels queues nothing before it is asked."""
    before = _threads()
    for notify in (True, False):
        f = ZenohFabric(notify=notify)
        try:
            tx, rx = f.radio(0, (10.0, 10.0)), f.radio(1, (12.0, 10.0))
            f.settle()
            for rnd in range(3):
                send(tx, packet(rnd))
            f.deliver()
            end = time.monotonic() + DEADLINE
            while notify and rx.queued < 3 and time.monotonic() < end:
                time.sleep(0.005)
            assert (rx.notifies, rx.queued) == (notify, 3 if notify else 0)
            assert [e.payload.round for e in rx.receive()] == [0, 1, 2]
            assert rx.queued == 0
        finally:
            f.close()
    assert not (left := _threads_left(before)), f"threads left behind: {left}"


def test_after_a_move_across_a_cell_border_a_robot_hears_its_new_neighbours(fabric):
    mover = fabric.radio(0, (10.0, 10.0))  # cell (0, 0)
    old = fabric.radio(1, (5.0, 10.0))  # 5 m before the move, 25 m after
    new = fabric.radio(2, (45.0, 10.0))  # cell (3, 0): not heard before the move
    fabric.settle()
    send(new, packet(0))
    fabric.deliver()
    assert mover.receive() == []
    fabric.move(mover, (30.0, 10.0))  # cell (2, 0): hears cell (3, 0) now
    fabric.settle()
    send(new, packet(1))
    send(old, packet(2))
    send(mover, packet(3))
    fabric.deliver()
    assert [p.round for p in gather(fabric, mover, 1)] == [1]
    assert [p.round for p in gather(fabric, new, 1)] == [3]
    assert [e.payload.round for e in old.receive()] == []


def test_without_the_range_filter_the_whole_team_hears(fabric):
    a = fabric.radio(0, (1.0, 1.0), ranged=False)
    b = fabric.radio(1, (99.0, 99.0), ranged=False)
    c = fabric.radio(2, (50.0, 50.0), team="scout", ranged=False)
    fabric.settle()
    send(a, packet())
    fabric.deliver()
    assert senders(fabric, b, 1) == [0]
    assert c.receive() == [] and a.receive() == []


# ------------------------------------------------------ a radio over bytes (Zenoh) only

def test_the_radio_stamps_the_header(zenoh_fabric):
    fabric = zenoh_fabric
    tx = fabric.radio(0, (50.0, 50.0))
    rx = fabric.radio(1, (60.0, 50.0))
    fabric.settle()
    for rnd in range(3):
        send(tx, packet(rnd))
    fabric.deliver()
    got = gather(fabric, rx, 3)
    assert [(p.run, p.team, p.sender, p.seq) for p in got] == [(RUN, "swat", 0, s)
                                                              for s in range(3)]
    assert {(p.cell, p.position) for p in got} == {((4, 4), (50.0, 50.0))}


def test_malformed_bytes_on_a_coal_key_are_dropped_and_counted(zenoh_fabric):
    fabric = zenoh_fabric
    rx = fabric.radio(0, (10.0, 10.0))
    tx = fabric.radio(1, (12.0, 10.0))
    fabric.settle()
    info = WorldInfo(run=RUN, scenario="default", seed=1, clock="lockstep", radio="sim", size=100.0,
                     dt=1.0, steps=200, radio_range=20.0, swat_ids=(0,), scout_ids=(1,),
                     target_ids=(2,), algo="ks2", k=0, config="{}")
    for junk in (b"\xc1", b"not msgpack at all", os.urandom(64), encode(info), b""):
        fabric.inject(junk, (11.0, 11.0))
    fabric.deliver()
    send(tx, packet())
    fabric.deliver()
    assert senders(fabric, rx, 1) == [1]  # the radio still works
    assert rx.drops.total == 5 and rx.counters.dropped == 5
    assert rx.drops["not_coalition"] == 1
    assert rx.counters.delivered == 1


def test_packets_of_another_team_or_run_or_no_neighbour_are_not_delivered(zenoh_fabric):
    fabric = zenoh_fabric
    rx = fabric.radio(0, (10.0, 10.0))
    scout = fabric.radio(1, (11.0, 10.0), team="scout")
    stranger = fabric.radio(2, (12.0, 10.0), run="other")
    mate = fabric.radio(3, (13.0, 10.0))
    fabric.settle()
    send(scout, packet())
    send(stranger, packet())
    fabric.inject(foreign("other", "swat", (11.0, 11.0)), (11.0, 11.0))  # wrong run, our key
    fabric.inject(foreign(RUN, "scout", (11.0, 11.0)), (11.0, 11.0))  # wrong team, our key
    fabric.inject(foreign(RUN, "swat", (11.0, 11.0)), (11.0, 11.0))  # robot 99: not linked
    fabric.deliver()
    send(mate, packet())
    fabric.deliver()
    assert senders(fabric, rx, 1) == [3]
    assert rx.drops["foreign_run"] == 1 and rx.drops["foreign_team"] == 1
    assert rx.drops["not_neighbour"] == 1
    assert scout.receive() == [] and stranger.receive() == []


def test_wait_says_whether_a_packet_came(zenoh_fabric):
    fabric = zenoh_fabric
    tx = fabric.radio(0, (10.0, 10.0))
    rx = fabric.radio(1, (12.0, 10.0))
    fabric.settle()
    t0 = time.monotonic()
    assert rx.wait(0.2) is False  # nothing sent: it waits its timeout out
    assert time.monotonic() - t0 >= 0.2
    send(tx, packet(0))
    fabric.deliver()
    assert rx.wait(DEADLINE) is True  # it came before the call: no wait
    assert [p.round for p in gather(fabric, rx, 1)] == [0]
    assert rx.receive() == []
    if fabric.notify is not None:
        assert fabric.notified >= 1  # each arriving sample woke the reader


def test_without_notify_no_python_thread_serves_the_subscriptions(zenoh_fabric):
    """zenoh-python runs a Python callback in a thread of its own per subscription, which
    takes the GIL for every sample; a radio read from Zenoh's channels starts none."""
    fabric = zenoh_fabric
    before = threading.active_count()
    rx = fabric.radio(0, (50.0, 50.0))  # 16 cells within range of it
    fabric.settle()
    threads = threading.active_count() - before
    assert len(rx.listening()) == 16
    assert threads == (0 if fabric.notify is None else 16)


def test_a_radio_read_late_keeps_the_newest_packets(zenoh_fabric):
    fabric = zenoh_fabric
    tx = fabric.radio(0, (10.0, 10.0))
    rx = fabric.zt.ZenohRadio.connect(fabric.endpoint, run=RUN, team="swat", robot=1,
                                      position=(12.0, 10.0), radio_range=RANGE, buffer=8,
                                      notify=fabric.notify)
    fabric.radios.append(rx)
    fabric.add(1, rx, RUN, "swat", True)
    fabric.settle()
    for rnd in range(20):
        send(tx, packet(rnd))
    fabric.deliver()
    assert [p.round for p in gather(fabric, rx, 8)] == list(range(12, 20))
    if fabric.notify is not None:  # the callback's queue counts what it lost
        assert rx.drops["overflow"] == 12


def test_what_the_cells_a_robot_leaves_delivered_is_still_read(zenoh_fabric):
    fabric = zenoh_fabric
    tx = fabric.radio(0, (19.0, 10.0))  # cell (1, 0)
    rx = fabric.radio(1, (21.0, 12.0))  # hears cell (1, 0)
    fabric.settle()
    send(tx, packet(0))
    fabric.deliver()
    fabric.move(rx, (50.0, 12.0))  # cell (1, 0) is left: no point of it within 20 m
    fabric.settle()
    assert rx.receive() == []
    assert rx.drops["out_of_range"] == 1, rx.drops.as_dict()  # read and dropped as out of range, not lost


@pytest.fixture
def zenoh_fabric(fabric: Fabric) -> Fabric:
    if not isinstance(fabric, ZenohFabric):
        pytest.skip("a radio over bytes only: the memory medium carries objects")
    return fabric


@pytest.mark.timeout(60)
def test_zenoh_start_up_errors_are_one_clear_line():
    from swarm.errors import TransportError
    from swarm.transport import zenoh as zt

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
    assert not (left := _threads_left(before)), f"threads left behind: {left}"


SHM_CHILD = r'''
import os, sys, time
from swarm.transport.zenoh import client_session
with client_session(sys.argv[1]) as session:
    for _ in range(3):  # above Zenoh's 3 KB threshold for moving a payload to shared memory
        session.put("conf/shm", os.urandom(20_000))
        time.sleep(0.05)
    time.sleep(0.2)
    print(sorted({open(f"/proc/self/task/{t}/comm").read().strip()
                  for t in os.listdir("/proc/self/task")}), flush=True)
'''


@pytest.mark.timeout(60)
def test_sessions_send_large_payloads_without_shared_memory():
    """Zenoh's shared-memory transport is off in every session we open: a process that
    publishes a large payload starts no shared-memory watchdog threads (with it on, each
    such process kept a pool and two watchdogs: a quarter of 120 agents' CPU on 2 cores,
    docs/runtime.md), and the payload still arrives."""
    import subprocess
    import sys

    from swarm.transport import zenoh as zt

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    got: list[int] = []
    with zt.Router(endpoint), zt.client_session(endpoint) as session:
        sub = session.declare_subscriber("conf/shm", lambda s: got.append(len(s.payload)))
        zt.sync(session)
        out = subprocess.run([sys.executable, "-c", SHM_CHILD, endpoint], capture_output=True,
                             text=True, timeout=30, check=True).stdout
        zt.sync(session)
        sub.undeclare()
    assert "python" in out and "Watchdog" not in out, out
    assert got == [20_000] * 3

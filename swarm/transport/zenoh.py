"""The Zenoh adapter: the only module of the project that imports zenoh (docs/conventions.md).

- `zenoh_config`: the one place where transport flags are set (mode, endpoints,
  multicast scouting), as zenoh-python's examples/common/common.py does.
- `Router`: a Python session in router mode, listening on given endpoints
  (docs/runtime.md: one router per host; agents are its clients -- 170 peers collapse, 170
  clients of a router do not). It answers `keys.ROUTER_SYNC`, the barrier `sync` uses.
- `ZenohRadio`: one robot's `Radio` (`swarm.transport.base`) over a client session. It
  publishes on the key of its current cell and subscribes to the cells within its range
  (simulated radio: `keys.coal_in_range`), re-subscribing when it moves; or, with
  `radio="real"`, to the whole team's key without a range check.

How samples come in depends on `notify`. Without it (a lockstep agent, which reads its
radio when the clock calls a round), each subscription keeps its samples in a Zenoh ring
channel, and `receive()` (or `wait()`) takes them off: no Python runs on Zenoh's side. With it (a realtime agent, which must wake when a packet comes), a
callback appends each sample with its arrival time to one bounded deque and calls
`notify`; zenoh-python runs such a callback in a Python thread of its own per
subscription, taking the GIL for every sample, which is why a lockstep agent goes without
(its cost: docs/results.md, "The lockstep protocol alone"). Either way `receive()` decodes and filters the samples (`PacketFilter`), records
each accepted packet (an `Envelope` from the sender's world id) and its latency, and
orders them by (sender, seq) within that call (with `notify` each subscription's thread
queues its own samples, so a sender heard through two cells, having moved, may have a later
packet taken by an earlier `receive` than an earlier packet). The latency is the time the
sample was taken in (its arrival with `notify`, when `receive` or `wait` took it off the
channel without) minus the
sender's `sent_at` (one clock on one host, an NTP-disciplined one across hosts). A full
deque loses its oldest samples, counted as `overflow` drops; a full ring channel (`RING`
samples, or `buffer` if fewer) loses its oldest too, uncounted (Zenoh does not say), so a
radio without `notify` must be read at least every `RING` samples of one cell (a lockstep
agent reads every round, a few dozen).
"""
from __future__ import annotations

import json
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Collection, Iterable, Sequence
from typing import Any, Self

import zenoh

from swarm.errors import TransportError
from swarm.protocol import keys
from swarm.protocol.codec import DropCounter
from swarm.protocol.messages import RADIOS, Point, RadioHeader, RadioPacket
from swarm.transport.base import Counters, Envelope
from swarm.transport.packets import Header, PacketFilter, as_point

MODES = ("router", "client", "peer")


def zenoh_config(mode: str, listen: Sequence[str] | None = None,
                 connect: Sequence[str] | None = None, multicast: bool = False,
                 scouting_delay_ms: int | None = None) -> zenoh.Config:
    """A Zenoh config: `mode` (router, client, peer), endpoints like "tcp/127.0.0.1:7447",
    multicast scouting off unless asked (on a lab network, peers would find each other).

    `scouting_delay_ms`: how long `zenoh.open` waits for scouting (Zenoh's default: 500 ms
    for routers and peers, useless when there is nobody to find)."""
    if mode not in MODES:
        raise ValueError(f"zenoh mode must be one of {MODES}, got {mode!r}")
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast)))
    # Zenoh's shared-memory transport would move our payloads above 3 KB (a view of about
    # 10 KB, a packet with a best) through a shared pool (16 MB by default), with two
    # watchdog threads in each process that publishes one: with 170 processes on 2 cores
    # that cost about a quarter of the agents' CPU, for payloads a copy carries cheaply
    # (docs/runtime.md)
    conf.insert_json5("transport/shared_memory/enabled", "false")
    if listen is not None:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect is not None:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if scouting_delay_ms is not None:
        conf.insert_json5("scouting/delay", json.dumps(int(scouting_delay_ms)))
    return conf


def open_session(conf: zenoh.Config, what: str) -> zenoh.Session:
    """zenoh.open with its error turned into one clear line (TransportError)."""
    try:
        return zenoh.open(conf)
    except zenoh.ZError as err:
        first = str(err).split(" at /")[0]
        raise TransportError(f"{what}: {first}") from None


USER_ENV, PASSWORD_ENV = "SWARM_ZENOH_USER", "SWARM_ZENOH_PASSWORD"
# TLS with a client certificate (mutual TLS; `swarm credentials --tls` writes them)
CA_ENV, CERT_ENV, KEY_ENV = "SWARM_ZENOH_CA", "SWARM_ZENOH_CERT", "SWARM_ZENOH_KEY"


def client_session(connect: Sequence[str] | str) -> zenoh.Session:
    """A client session of the router(s) at `connect`. With SWARM_ZENOH_USER and
    SWARM_ZENOH_PASSWORD set, it authenticates (a router with access control:
    `swarm credentials`); with SWARM_ZENOH_CA, SWARM_ZENOH_CERT and SWARM_ZENOH_KEY it
    speaks TLS to `tls/` endpoints and shows its certificate (mutual TLS). Close it (`with client_session(...) as session:`): a process
    that exits with a session open can hang at interpreter exit."""
    eps = [connect] if isinstance(connect, str) else list(connect)
    conf = zenoh_config("client", connect=eps)
    user = os.environ.get(USER_ENV)
    if user:
        conf.insert_json5("transport/auth/usrpwd", json.dumps(
            {"user": user, "password": os.environ.get(PASSWORD_ENV, "")}))
    ca = os.environ.get(CA_ENV)
    if ca:  # tls/ endpoints: check the router against this CA and show our certificate
        tls = {"root_ca_certificate": ca, "enable_mtls": True,
               "connect_certificate": os.environ.get(CERT_ENV, ""),
               "connect_private_key": os.environ.get(KEY_ENV, "")}
        conf.insert_json5("transport/link/tls", json.dumps(tls))
    return open_session(conf, f"cannot reach the Zenoh router at {', '.join(eps)} (is it "
                              f"running{'; are the user and password right' if user else ''}?)")


class Router:
    """A Zenoh router in this process, listening on `listen` (set the address: Zenoh
    listens on every interface by default) and optionally connecting to other routers."""

    def __init__(self, listen: Sequence[str] | str = "tcp/127.0.0.1:7447",
                 connect: Sequence[str] = (), config_file: str | None = None) -> None:
        self.listen = [listen] if isinstance(listen, str) else list(listen)
        # alone (no routers to connect to) there is nothing to wait for at start
        conf = zenoh_config("router", listen=self.listen, connect=list(connect) or None,
                            scouting_delay_ms=None if connect else 0)
        if config_file is not None:  # a deployment's file (access control, TLS), our endpoints
            try:
                conf = zenoh.Config.from_file(config_file)
            except (zenoh.ZError, OSError, ValueError) as err:
                raise TransportError(f"cannot load the router config {config_file}: "
                                     f"{str(err).split(' at /')[0]}") from None
            conf.insert_json5("listen/endpoints", json.dumps(self.listen))
            if connect:
                conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
        self.session = open_session(conf, f"cannot start a Zenoh router on "
                                          f"{', '.join(self.listen)} (port in use? pick another)")
        self._sync = self.session.declare_queryable(keys.ROUTER_SYNC, _answer_sync)

    def close(self) -> None:
        if not self.session.is_closed():
            self._sync.undeclare()
            self.session.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _answer_sync(query: zenoh.Query) -> None:
    query.reply(query.key_expr, b"")


def sync(session: zenoh.Session, timeout: float = 2.0) -> bool:
    """A round trip to the router; False if no answer within `timeout` seconds.

    A barrier: the router handles one link's messages in order and answers on the same
    link, so when it returns, the router has routed everything this session sent before
    (puts, subscriptions) and this session holds everything routed to it before."""
    for reply in session.get(keys.ROUTER_SYNC, timeout=timeout):
        return reply.ok is not None
    return False


def fetch(session: zenoh.Session, key: str, timeout: float = 2.0) -> bytes | None:
    """The payload of the first answer to a query on `key`, or None (none, or an error)."""
    for reply in session.get(key, timeout=timeout):
        if reply.ok is not None:
            return bytes(reply.ok.payload.to_bytes())
    return None


def serve(session: zenoh.Session, key: str, payload: bytes) -> Any:
    """Answer every query on `key` with `payload` (the handle: undeclare it to stop)."""
    def answer(query: zenoh.Query) -> None:
        query.reply(key, payload)

    return session.declare_queryable(key, answer)


def watch_liveliness(session: zenoh.Session, key: str,
                     on_change: Callable[[str, bool], None]) -> Any:
    """Call on_change(token key, alive) for every liveliness token matching `key`: first
    for those already declared (history), then as tokens appear and disappear (a process
    that dies loses its token when its link closes)."""
    def changed(sample: zenoh.Sample) -> None:
        on_change(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

    return session.liveliness().declare_subscriber(key, changed, history=True)


def declare_token(session: zenoh.Session, key: str) -> Any:
    """A liveliness token on `key`, alive while the returned handle is: keep a reference
    (a dropped handle is undeclared at once), undeclare it or close the session to end it."""
    return session.liveliness().declare_token(key)


def publisher(session: zenoh.Session, key: str, reliable: bool = True) -> Any:
    """A publisher whose puts block rather than drop when a link is congested (`reliable`):
    the lockstep clock and its agents must not lose a message, or a round stalls."""
    cc = zenoh.CongestionControl.BLOCK if reliable else zenoh.CongestionControl.DROP
    return session.declare_publisher(key, congestion_control=cc)


POLL_S = 0.002  # seconds between looks at the channels while `wait` waits (no `notify`)
# samples a subscription's ring channel holds (no `notify`): Zenoh allocates the ring up
# front, and 4096 a cell cost 0.3 GiB of PSS over a 170-robot run; a lockstep agent reads
# its radio every round, when a cell holds a few dozen at most
RING = 256


class ZenohRadio:
    """One robot's Radio over Zenoh (see the module docstring).

    `radio_range` (metres) is the simulated range, whence the cell side
    (`keys.cell_side`); None or 0 (as `TeamCfg.comm_range`) means team-wide
    (publish on cell (0, 0), hear the whole team). `radio="real"` keeps the cell keys for
    publishing but hears the whole team with no range check: the physical network decides.
    The radio owns `session` only if it opened it (`ZenohRadio.connect`). `notify`, if
    given, is called on zenoh-python's callback thread after each arriving sample is queued
    (keep it short: the realtime agent puts a wake-up mark on its own queue); without it
    the samples wait in Zenoh's channels until `receive` or `wait` takes them (module
    docstring)."""

    def __init__(self, session: zenoh.Session, *, run: str, team: str, robot: int,
                 position: Iterable[float], radio_range: float | None = None,
                 radio: str = "sim", buffer: int = 4096, owns_session: bool = False,
                 notify: Callable[[], None] | None = None) -> None:
        if radio not in RADIOS:
            raise ValueError(f"radio must be one of {RADIOS}, got {radio!r}")
        self.session, self._owns = session, owns_session
        self.radio, self.buffer = radio, buffer
        self.counters, self.drops = Counters(), DropCounter()
        self._header = Header(run, team, robot, radio_range)
        exact = radio_range if radio == "sim" else None
        self._filter = PacketFilter(run, team, robot, exact, self.counters, self.drops)
        self._lock = threading.Lock()
        self._subs: dict[str, Any] = {}
        self._inq: deque[tuple[float, bytes]] = deque()
        self._data = threading.Event()  # set when a sample arrives
        self._notify = notify  # also called then (an agent's loop wakes on it)
        self._latencies: deque[float] = deque(maxlen=100_000)  # seconds, newest kept
        self._recipients = 1  # neighbours a broadcast is counted for (`reach`)
        self._pub: Any = None
        self._pub_key = ""
        self._closed = False
        self._position = as_point(position)
        self._subs_max, self._subs_sum, self._retunes = 0, 0, 0
        self._retune()

    @classmethod
    def connect(cls, endpoint: Sequence[str] | str, **kwargs: Any) -> ZenohRadio:
        """A radio on its own client session of the router at `endpoint`."""
        session = client_session(endpoint)
        try:
            return cls(session, owns_session=True, **kwargs)
        except BaseException:
            session.close()
            raise

    @property
    def position(self) -> Point:
        return self._position

    @property
    def robot(self) -> int:
        return self._header.robot

    @property
    def latencies(self) -> Sequence[float]:
        return self._latencies

    @property
    def echoes(self) -> int:
        return self._filter.echoes

    @property
    def notifies(self) -> bool:
        """Whether samples are queued as they arrive, on zenoh-python's callback threads
        (`notify` given), rather than taken from Zenoh's channels by `receive` and `wait`."""
        return self._notify is not None

    @property
    def queued(self) -> int:
        """Samples queued and not yet taken by `receive` (with `notify`: each subscription's
        thread adds its own, so the count can grow between two calls)."""
        return len(self._inq)

    @property
    def subscriptions(self) -> tuple[int, float]:
        """(the most coalition subscriptions held at once, their mean over the positions
        the radio has taken)."""
        return self._subs_max, self._subs_sum / max(self._retunes, 1)

    def listening(self) -> list[str]:
        """The key expressions subscribed to now."""
        with self._lock:
            return sorted(self._subs)

    def broadcast(self, payload: RadioPacket, messages: int) -> None:
        """Stamp the header on `payload` and publish it on the key of our cell; counted
        for the neighbours `reach` named (one when it named none)."""
        if not isinstance(payload, RadioHeader):
            raise TypeError(f"a ZenohRadio carries coalition packets (RadioHeader "
                            f"subclasses: KsWirePacket, GneWirePacket, ...), not {type(payload)}")
        with self._lock:
            self._check_open()
            _, data = self._header.stamp(payload, self._position)
            self._pub.put(data)
            self.counters.sent(self._recipients, messages)

    def withhold(self, payload: RadioPacket, messages: int) -> None:
        """Count `payload` as `broadcast` would, without putting it on the air: a packet of
        a trigger's last round, which no one reads (its stop, or the rounds' end, follows).
        The figures stay those of `swarm sim`, which counts every packet a robot emits."""
        if not isinstance(payload, RadioHeader):
            raise TypeError(f"a ZenohRadio carries coalition packets, not {type(payload)}")
        with self._lock:
            self._check_open()
            self.counters.sent(self._recipients, messages)

    def receive(self) -> list[Envelope]:
        with self._lock:
            self._check_open()
            self._data.clear()
            self._take()
            out = []
            while self._inq:
                arrived, data = self._inq.popleft()
                pkt = self._filter.one(data, self._position)
                if pkt is not None:
                    out.append(pkt)
                    self._latencies.append(arrived - pkt.sent_at)
            return [Envelope(p.sender, p, p.messages) for p in self._filter.order(out)]

    def reach(self, neighbours: Collection[int]) -> None:
        """Count broadcasts for these neighbours (world ids); with the simulated radio,
        hear only them (`not_neighbour` drops): the problem's graph is the range's."""
        with self._lock:
            self._recipients = len(neighbours)
            if self.radio == "sim":
                self._filter.neighbours = frozenset(int(n) for n in neighbours)

    def _arrive(self, sample: Any) -> None:
        """With `notify`, on zenoh-python's callback thread: keep the bytes and the arrival
        time, nothing more, and say so."""
        self._queue(time.time(), sample.payload.to_bytes())
        self._data.set()
        if self._notify is not None:
            self._notify()

    def _queue(self, t: float, data: bytes) -> None:
        if len(self._inq) >= self.buffer:
            self._inq.popleft()
            self.drops.add("overflow")
            self.counters.dropped += 1
        self._inq.append((t, data))

    def wait(self, timeout: float) -> bool:
        """Block until a sample may have arrived since the last `receive` (or timeout)."""
        if self._notify is not None:
            return self._data.wait(timeout)
        end = time.monotonic() + timeout
        while True:  # the channels cannot be waited on together: look every POLL_S
            with self._lock:
                if not self._closed:
                    self._take()
                if self._inq:
                    return True
            left = end - time.monotonic()
            if left <= 0:
                return False
            time.sleep(min(left, POLL_S))

    def move(self, position: Iterable[float]) -> None:
        with self._lock:
            self._check_open()
            self._position = as_point(position)
            self._retune()

    def sync(self, timeout: float = 2.0) -> bool:
        """A barrier with the router (see `sync`); for tests and lockstep start-up."""
        return sync(self.session, timeout)

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            if not self.session.is_closed():  # a shared session may have gone first
                for sub in self._subs.values():
                    sub.undeclare()
                if self._pub is not None:
                    self._pub.undeclare()
                if self._owns:
                    self.session.close()
            self._subs.clear()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ internals
    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("ZenohRadio is closed")

    def _wanted(self) -> list[str]:
        h = self._header
        if self.radio == "real" or h.radio_range is None:
            return [keys.coal_team(h.run, h.team)]
        return keys.coal_in_range(h.run, h.team, self._position, h.radio_range)

    def _retune(self) -> None:
        """Publish on the current cell; subscribe to the new cells before dropping the old
        ones (what they delivered is already queued), so a move loses nothing queued."""
        h = self._header
        key = keys.coal(h.run, h.team, h.cell(self._position))
        if key != self._pub_key:
            old, self._pub = self._pub, publisher(self.session, key)
            self._pub_key = key
            if old is not None:
                old.undeclare()
        wanted = self._wanted()
        for k in wanted:
            if k not in self._subs:
                handler: Any = self._arrive if self._notify is not None \
                    else zenoh.handlers.RingChannel(min(self.buffer, RING))
                self._subs[k] = self.session.declare_subscriber(k, handler)
        gone = set(self._subs) - set(wanted)
        if gone:
            self._take()  # what the channels of the cells we leave hold stays queued
        for k in gone:
            self._subs.pop(k).undeclare()
        self._subs_max = max(self._subs_max, len(self._subs))
        self._subs_sum += len(self._subs)
        self._retunes += 1

    def _take(self) -> None:
        """Without `notify`: move the samples the subscriptions' channels hold to the deque,
        stamped with the time they are taken (hold the lock)."""
        if self._notify is not None:
            return
        now = time.time()
        for sub in self._subs.values():
            while (sample := sub.try_recv()) is not None:
                self._queue(now, sample.payload.to_bytes())

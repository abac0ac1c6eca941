"""FastMaxSum's packets on the wire, as agents send them: robots built one at a time
(`fms_robot`, as an agent builds its own) and fed through the codec run exactly as the
in-process driver's."""
from __future__ import annotations

import numpy as np

from swarm.coalition.fast_max_sum import FmsPacket, fms_robot, from_wire, run_fast_max_sum, to_wire
from swarm.config import load_scenario
from swarm.episode import snapshot_problem
from swarm.protocol.codec import DropCounter, decode, encode
from swarm.protocol.messages import FmsWirePacket
from swarm.transport.base import Envelope
from swarm.transport.memory import MemoryNetwork


def _through_the_wire(pkt: FmsPacket) -> FmsPacket:
    drops = DropCounter()
    msg = decode(encode(to_wire(pkt, step=1, trigger=0, round=1)), drops)
    assert drops.total == 0 and isinstance(msg, FmsWirePacket)
    assert msg.messages == len(pkt.messages)
    return from_wire(msg)


def test_robots_built_alone_and_fed_through_the_wire_run_as_in_process():
    problem = snapshot_problem(load_scenario("default").scaled(60), 4, 30)
    robots = [fms_robot(problem, i, seed=7, damping=0.5) for i in range(problem.n_robots)]
    net = MemoryNetwork(problem.neighbours)
    relayed = 0
    for _ in range(20):
        for rb, radio in zip(robots, net.radios()):
            inbox = [Envelope(e.sender, _through_the_wire(e.payload), e.messages)
                     for e in radio.receive()]
            pkt = rb.step(inbox)
            if pkt is not None:
                assert _through_the_wire(pkt) == pkt
                relayed += sum(m.hop != m.dest for m in pkt.messages)
                radio.broadcast(pkt, len(pkt.messages))
        net.advance()
    want = run_fast_max_sum(problem, rounds=20, seed=7, damping=0.5)
    assert np.array_equal([rb.own_task for rb in robots], want.assignment)
    assert net.counters.messages == want.messages and relayed > 0

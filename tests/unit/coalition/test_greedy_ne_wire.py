"""GreedyNE's packets on the wire (`to_wire` / `from_wire` through the codec), as agents
send them: every packet of real runs comes back equal, and robots fed through the wire run
exactly as robots fed in memory."""
from __future__ import annotations

import numpy as np
import pytest

from swarm.coalition.greedy_ne import GnePacket, from_wire, gne_robot, run_greedy_ne, to_wire
from swarm.config import load_scenario
from swarm.episode import snapshot_problem
from swarm.model.team import TeamUtility
from swarm.protocol.codec import DropCounter, decode, encode
from swarm.protocol.messages import GneWirePacket
from swarm.transport.base import Envelope
from swarm.transport.memory import MemoryNetwork


def _through_the_wire(pkt: GnePacket) -> GnePacket:
    drops = DropCounter()
    msg = decode(encode(to_wire(pkt, step=3, trigger=1, round=2)), drops)
    assert drops.total == 0 and isinstance(msg, GneWirePacket)
    assert msg.messages == pkt.size
    return from_wire(msg)


@pytest.mark.parametrize("mode", ["cluster", "task"])
def test_robots_fed_through_the_wire_run_as_in_memory(mode):
    problem = snapshot_problem(load_scenario("default").scaled(60), 2, 30)
    team = TeamUtility(problem)
    robots = [gne_robot(problem, i, team, mode) for i in range(problem.n_robots)]
    net = MemoryNetwork(problem.neighbours)
    kinds: set[str] = set()
    for _ in range(60):
        for rb, radio in zip(robots, net.radios()):
            inbox = [Envelope(e.sender, _through_the_wire(e.payload), e.messages)
                     for e in radio.receive()]
            pkt = rb.step(inbox)
            if pkt is not None:
                back = _through_the_wire(pkt)
                assert back == pkt
                kinds |= {type(r).__name__ for r in pkt.records}
                radio.broadcast(pkt, pkt.size)
        net.advance()
    want = run_greedy_ne(problem, rounds=60, mode=mode)
    got = np.array([rb.own_task for rb in robots])
    assert np.array_equal(got, want.assignment)
    # the records the run exercised: in "cluster" mode arbiters move every robot
    assert kinds == ({"Decision"} if mode == "cluster" else {"Request", "Decision", "Confirm"})


def test_a_request_with_no_alternative_keeps_its_minus_infinite_floor():
    from swarm.coalition.greedy_ne import Request

    pkt = GnePacket((Request(1, -1, 4, 0.5, -np.inf, 0, 1, 7, 7),))
    assert _through_the_wire(pkt) == pkt

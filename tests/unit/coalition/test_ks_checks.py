"""KS-COAL and bad input (swarm/coalition/ks_checks.py): odd problems, malformed chains and
whatever comes off the wire are dropped and counted, never a crash; the hot path accepts
exactly what the checks accept.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from swarm.coalition.ks_checks import BAD, own_if_well_formed
from swarm.coalition.ks_coal import KsCoalRobot, KsPacket
from swarm.coalition.ks_search import ChainSearch
from swarm.coalition.kss import improving_chain
from swarm.coalition.runner import run_ks_coal
from swarm.model.problem import IDLE
from swarm.model.team import TeamUtility
from swarm.protocol.codec import decode, encode
from swarm.protocol.messages import KsWirePacket
from swarm.transport.base import Envelope
from tests.unit.coalition.ks_support import (
    FAST,
    ONE,
    flat_two_tasks,
    problem_of,
)

# ---------------------------------------------------------------- (7) odd input

@pytest.mark.parametrize("problem,want", [
    (problem_of([{"id": 0, "tasks": []}, {"id": 1, "tasks": []}], []), 0.0),  # zero tasks
    (problem_of([{"id": 0, "tasks": [0]}], [{"id": 0, "utility": ONE}]), 1.0),  # one robot
    (problem_of([], [{"id": 0, "utility": ONE}]), 0.0),  # no robots
    (problem_of([{"id": 0, "tasks": []}, {"id": 1, "tasks": [0]}], [{"id": 0, "utility": ONE}], []),
     1.0),  # a robot with no task, no edges
])
@pytest.mark.parametrize("k", [1, 9])
def test_odd_inputs_do_not_crash(problem, want, k):
    ks = problem.chain_budgets(k)
    res = run_ks_coal(problem, ks, rounds=50)
    assert res.converged and res.consensus and res.utility == want
    assert improving_chain(problem, res.assignment, ks) is None


def test_k_zero_is_refused():
    problem = problem_of([{"id": 0, "tasks": [0]}], [{"id": 0, "utility": ONE}])
    with pytest.raises(ValueError):
        KsCoalRobot(0, problem, TeamUtility(problem), 0, problem.initial)


def test_malformed_chain_is_dropped_not_a_crash():
    problem = problem_of([{"id": 0, "tasks": [0]}, {"id": 1, "tasks": [0]}], [{"id": 0, "utility": ONE}])
    rb = KsCoalRobot(0, problem, TeamUtility(problem), 2, problem.initial)
    rb.step([])
    pkt = KsPacket(rb.key, rb.best_u, None, ((((7, 3),), 1, 0.0),))
    rb.step([Envelope(1, pkt)])
    assert problem.is_valid(rb.best)


# what msgpack can decode into (use_list=False): the chains a peer can put on the wire
_WIRE_ATOMS = (st.integers(-3, 3) | st.integers(-2**63, 2**64 - 1) | st.floats() | st.booleans() | st.none()
               | st.text(max_size=3) | st.binary(max_size=3))
_WIRE = st.recursive(_WIRE_ATOMS, lambda inner: st.lists(inner, max_size=4).map(tuple),
                     max_leaves=12)


def _bad_shape(chain: Any) -> bool:
    """Refused whatever the robot holds: not (tuple delta, switches left 1..64, finite
    float gain)."""
    return not (type(chain) is tuple and len(chain) == 3 and type(chain[0]) is tuple
                and type(chain[1]) is int and 1 <= chain[1] <= 64
                and type(chain[2]) is float and math.isfinite(chain[2]))


@FAST
@given(st.lists(_WIRE, max_size=6).map(tuple), st.lists(st.booleans(), max_size=6))
def test_any_chains_off_the_wire_are_checked_by_the_robot(junk, valid_at):
    """The codec leaves a coalition packet's chains to the robot (CONSUMER_CHECKED): any
    chains msgpack can carry, mixed with valid ones, decode; the robot grows the valid
    ones, drops and counts the others (a chain equal to one it already extended may be
    dropped uncounted: it adds nothing), and never raises."""

    problem = flat_two_tasks(3)
    rb = _Counting(0, problem, TeamUtility(problem), 2, problem.initial)
    rb.step([])
    good = ((((1, 0),), 1, 0.0), (((1, 1), (2, 0)), 1, 0.0))
    chains = list(junk)
    for k, v in enumerate(valid_at):
        if v:
            chains.insert(min(k, len(chains)), good[k % 2])
    pkt = KsWirePacket(run="r", team="swat", step=0, trigger=0, round=1, sender=1, seq=0,
                          key=rb.key, utility=rb.best_u, best=None, chains=tuple(chains))
    got = decode(encode(pkt))
    assert isinstance(got, KsWirePacket) and repr(got.chains) == repr(pkt.chains)  # (NaN)
    before, grown = rb.rejected, rb.search.grown
    rb.step([Envelope(1, got.ks())])
    assert sum(map(_bad_shape, junk)) <= rb.rejected - before <= len(junk)
    assert rb.search.grown - grown >= len({good[k % 2] for k, v in enumerate(valid_at) if v})
    assert problem.is_valid(rb.best)


class _CountingSearch(ChainSearch):
    """Counts the chains it grows: `grow`, or `grow_last` for a chain's last switch
    (which `receive` calls directly, and `grow` with none left hands on)."""

    grown = 0

    def grow(self, delta: Any, left: int, gain: float, own: int) -> None:
        self.grown += left > 0
        super().grow(delta, left, gain, own)

    def grow_last(self, delta: Any, gain: float, own: int) -> None:
        self.grown += 1
        super().grow_last(delta, gain, own)


def _Counting(index: int, problem: Any, team: TeamUtility, k: int,  # a class once
              initial: np.ndarray) -> KsCoalRobot:
    """A KsCoalRobot whose search counts the chains it grows (`rb.search.grown`)."""
    rb = KsCoalRobot(index, problem, team, k, initial)
    rb.search = _CountingSearch(index, problem, rb.current.evaluator, rb.search.budget)
    rb.search.root(rb.k, rb.round)
    return rb


# chains near well formed on `flat_two_tasks(3)`: pairs equal to its switches (robots 0-2
# on task 0, 1 or idle), some as lookalikes (1.0 and True equal 1 and hash as 1), others out
# of range; robots out of order or twice; bad budgets and gains
_ROBOTS = st.sampled_from([0, 1, 2, 1, 2, 1.0, True, 3])
_TASKS = st.sampled_from([0, 1, IDLE, 0, 1, 0.0, False, 2])
_NEAR_CHAINS = st.tuples(
    st.lists(st.tuples(_ROBOTS, _TASKS), max_size=3).map(tuple),
    st.sampled_from([1, 1, 1, 2, 3, 0, 65, 1.0, True]),
    st.floats(-2.0, 2.0) | st.sampled_from([math.nan, math.inf, 1]))


@FAST
@given(_NEAR_CHAINS | _NEAR_CHAINS | _WIRE)
@example((((1.0, 0),), 1, 0.5))  # a lookalike switch
@example((((1, False),), 2, 0.5))
@example((((2, 0), (1, 1)), 1, 0.5))  # robots out of order
@example((((1, 0),), 1, 0.5))  # well formed
def test_receive_accepts_what_own_if_well_formed_accepts(chain):
    """`ChainSearch.receive` checks a chain inline (the hot path); the budgeted path checks
    it with `own_if_well_formed`: the same chains must pass. One chain on a fresh robot: it is
    grown iff well formed and not dominated, and counted as rejected iff its head is bad,
    or it is not dominated and its switches are bad."""
    problem = flat_two_tasks(3)
    rb = _Counting(0, problem, TeamUtility(problem), 2, problem.initial)
    own = own_if_well_formed(chain, problem.switches, 0)
    head = type(chain) is tuple and len(chain) == 3 and not _bad_shape(chain)
    dominated = head and rb.search.seen.get(chain[0], -1) >= chain[1] - 1
    grown, rejected = rb.search.grown, rb.rejected
    rb.search.receive((chain,))
    assert rb.search.grown - grown == int(own != BAD and not dominated)
    assert rb.rejected - rejected == int(not head or (own == BAD and not dominated))


def test_chain_with_incapable_task_is_not_adopted():
    problem = problem_of([{"id": 0, "tasks": [0]}, {"id": 1, "tasks": []}],
                 [{"id": 0, "utility": {"kind": "size_table", "table": [0.0, 1.0, 3.0]}}],
                 [[0, 1]])
    team = TeamUtility(problem)
    rb = KsCoalRobot(0, problem, team, 2, np.array([0, IDLE]))
    rb.step([])
    # robot 1 cannot do task 0; the claimed gain is the true one of that (invalid) change
    pkt = KsPacket(rb.key, rb.best_u, None, ((((1, 0),), 1, 2.0),))
    rb.step([Envelope(1, pkt)])
    assert problem.is_valid(rb.best)

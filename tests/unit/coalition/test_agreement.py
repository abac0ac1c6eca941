"""Robots on different processors agree: a received best is judged by `claim_agrees`, which
accepts the last-bit differences of another processor's arithmetic and refuses a claim
that is off by a material amount (docs/ks_coal.md, "Robots on different processors")."""
from __future__ import annotations

import math
import zlib

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarm.coalition.chains import assignment_key
from swarm.coalition.ks_coal import KsCoalRobot, KsPacket, message_count
from swarm.coalition.ks_consensus import AGREE, claim_agrees
from swarm.coalition.ks_search import EPS
from swarm.coalition.kss import improving_chain
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.transport.base import Envelope
from swarm.transport.memory import MemoryNetwork
from tests.unit.coalition.problems import problems

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _nudged(x: float, ulps: int) -> float:
    """x moved by `ulps` units in the last place (towards +inf when positive)."""
    for _ in range(abs(ulps)):
        x = math.nextafter(x, math.inf if ulps > 0 else -math.inf)
    return x


@settings(max_examples=500, deadline=None)
@given(st.floats(-1e3, 1e3), st.integers(-4096, 4096))
def test_last_bit_differences_agree(rho, ulps):
    assert claim_agrees(rho, _nudged(rho, ulps))
    assert claim_agrees(_nudged(rho, ulps), rho)  # either side may be the other processor


@settings(max_examples=500, deadline=None)
@given(st.floats(-200.0, 200.0), st.floats(EPS / 4, 1e6), st.booleans())
def test_claims_off_by_a_quarter_of_eps_or_more_do_not(rho, off, up):
    # the rule's margin, for |rho| < 250 (a team utility is a mean of task values of order 1)
    assert AGREE * max(1.0, abs(rho)) < EPS / 4
    assert not claim_agrees(rho, rho + off if up else rho - off)


def test_infinite_and_nan_claims_never_agree():
    for bad in (math.inf, -math.inf, math.nan):
        assert not claim_agrees(1.0, bad)


class OtherProcessor(TeamUtility):
    """A team utility as another processor computes it: each task utility a few units in
    the last place off (a fixed amount per coalition, as a processor's rounding is)."""

    def f(self, m: int, members: tuple[int, ...]) -> float:
        v = super().f(m, members)
        return _nudged(v, zlib.crc32(repr((m, members)).encode()) % 9 - 4) if v else v


def _run(problem: CoalitionProblem, teams: list[TeamUtility]) -> list[KsCoalRobot]:
    ks = problem.chain_budgets(2)
    robots = [KsCoalRobot(i, problem, teams[i], int(ks[i]), problem.initial)
              for i in range(problem.n_robots)]
    net = MemoryNetwork(problem.neighbours)
    floor = {rb.i: rb.best_u for rb in robots}
    for _ in range(400):
        for rb, radio in zip(robots, net.radios()):
            pkt = rb.step(radio.receive())
            if pkt is not None:
                radio.broadcast(pkt, message_count(pkt))
            assert rb.best_u >= floor[rb.i]  # the carried utility never falls
            floor[rb.i] = rb.best_u
        net.advance()
        if all(rb.idle for rb in robots) and net.in_flight() == 0:
            return robots
    raise AssertionError("the team did not settle")


@SETTINGS
@given(problems(max_robots=5, max_tasks=3))
def test_a_team_on_two_processors_reaches_one_k_serial_stable_best(problem):
    exact = TeamUtility(problem)
    other = OtherProcessor(problem)
    teams = [exact if i % 2 == 0 else other for i in range(problem.n_robots)]
    robots = _run(problem, teams)
    # one best, one utility for it, on every robot: the finder's figure travels with it
    assert len({(rb.key, rb.best_u) for rb in robots}) == 1
    best, best_u = robots[0].best, robots[0].best_u
    assert all(rb.rejected == 0 for rb in robots)  # no honest claim was refused
    assert claim_agrees(exact.rho(best), best_u)
    # K-serial stable by the exact rho, up to EPS and the other processor's rounding
    assert improving_chain(problem, best, problem.chain_budgets(2), exact, eps=2 * EPS) is None


@SETTINGS
@given(problems(max_robots=5, max_tasks=3), st.floats(EPS / 4, 1.0), st.booleans())
def test_a_best_whose_claim_is_off_is_refused(problem, off, up):
    """A real assignment, better than ours by its claim, whose claim is not its rho."""
    team = TeamUtility(problem)
    rb = KsCoalRobot(0, problem, team, 1, problem.initial)
    before = (rb.key, rb.best_u)
    for robot in range(problem.n_robots):
        for task in problem.options(robot):
            other = np.array(problem.initial, dtype=np.int64)
            if other[robot] == task:
                continue
            other[robot] = task
            rho = team.rho(other)
            claim = rho + off if up else rho - off
            if claim <= before[1]:
                continue  # not a better best by its claim: consensus never looks at it
            pkt = KsPacket(assignment_key(other), claim, tuple(other.tolist()), ())
            rejected = rb.rejected
            rb._consensus([Envelope(1, pkt, 1)])
            assert rb.rejected == rejected + 1 and (rb.key, rb.best_u) == before
            pkt = KsPacket(assignment_key(other), _nudged(rho, 3), tuple(other.tolist()), ())
            if _nudged(rho, 3) > before[1]:  # the same best, honestly claimed: taken
                rb._consensus([Envelope(1, pkt, 1)])
                assert (rb.key, rb.best_u) == (assignment_key(other), _nudged(rho, 3))
            return

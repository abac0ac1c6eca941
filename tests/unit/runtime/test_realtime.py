"""The realtime agent's rules, on real problems of consecutive steps: what it executes when a
trigger's best outlives its step, and when its next round may run."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from agent.base import Agent
from agent.realtime import RealtimeAgent
from swarm.config import load_scenario
from swarm.episode import Episode, InProcess
from swarm.model.problem import IDLE


def _problems(first: int, second: int):
    cfg = load_scenario("default").scaled(40)
    ep = Episode(cfg, 0, InProcess(cfg, "ks2", 0), algo="ks2")
    got = {}
    while ep.step_count <= second:
        ep.step()
        if ep.step_count - 1 in (first, second):
            got[ep.step_count - 1] = (ep.problem, ep.assignment)
    return got[first], got[second]


def test_a_triggers_best_is_executed_on_a_later_steps_problem_by_task_id():
    (p5, a5), (p8, _) = _problems(5, 8)
    tr = SimpleNamespace(problem=p5, robot=SimpleNamespace(best=a5),
                         by_id={r.id: i for i, r in enumerate(p5.robots)})
    out = Agent._executed(SimpleNamespace(problem=p8, trigger=tr))
    assert out.shape == (len(p8.robots),)
    ids_now = {t.id: j for j, t in enumerate(p8.tasks)}
    kept = vanished = 0
    for i, r in enumerate(p8.robots):
        k = tr.by_id.get(r.id)
        j = IDLE if k is None else int(a5[k])
        want_id = None if j == IDLE else p5.tasks[j].id
        if k is None or (j != IDLE and (want_id not in ids_now
                                        or not p8.capable[i, ids_now[want_id]])):
            assert out[i] == p8.initial[i]  # nothing to carry over: the previous task
            vanished += k is not None
        elif j == IDLE:
            assert out[i] == IDLE
        else:
            assert p8.tasks[int(out[i])].id == want_id  # the same task, by its id
            kept += 1
    assert kept > 0
    assert p8.is_valid(out)
    # on the trigger's own problem the best is executed as it is
    same = Agent._executed(SimpleNamespace(problem=p5, trigger=tr))
    assert np.array_equal(same, a5)


def test_a_round_waits_for_every_neighbour_still_working():
    tr = SimpleNamespace(round=0, neighbour_ids=(11, 12, 13), heard={}, quiet={})
    assert RealtimeAgent._ready(None, tr)  # the first round needs nobody
    tr.round = 2
    assert not RealtimeAgent._ready(None, tr)  # nobody heard in round 2 yet
    tr.heard = {11: 2, 12: 2}
    assert not RealtimeAgent._ready(None, tr)  # 13 still missing
    tr.quiet = {13: True}  # 13's last packet was a heartbeat: it has settled
    assert RealtimeAgent._ready(None, tr)
    tr.quiet = {13: False}
    tr.heard[13] = 1  # heard, but only in round 1
    assert not RealtimeAgent._ready(None, tr)
    tr.heard[13] = 3  # ahead of us
    assert RealtimeAgent._ready(None, tr)


def _holding(p, tr, hold: bool) -> RealtimeAgent:
    agent = RealtimeAgent.__new__(RealtimeAgent)  # only what _executed and _tick read
    agent._hold, agent.problem, agent.trigger = hold, p, tr
    return agent


def test_a_holding_robot_executes_what_it_executed_until_its_rounds_settle():
    (p5, a5), _ = _problems(5, 8)
    assert not np.array_equal(a5, p5.initial)  # the trigger's best moves someone
    tr = SimpleNamespace(problem=p5, robot=SimpleNamespace(best=a5), active=True,
                         by_id={r.id: i for i, r in enumerate(p5.robots)})
    hold, anytime = _holding(p5, tr, True), _holding(p5, tr, False)
    assert np.array_equal(hold._executed(), p5.initial)  # rounds running: the previous
    assert np.array_equal(anytime._executed(), a5)  # anytime: the best so far
    tr.active = False  # settled
    assert np.array_equal(hold._executed(), a5)


def test_a_holding_robot_commands_its_best_when_its_rounds_settle():
    (p5, a5), _ = _problems(5, 8)
    for hold in (True, False):
        tr = SimpleNamespace(problem=p5, robot=SimpleNamespace(best=a5), active=True,
                             by_id={r.id: i for i, r in enumerate(p5.robots)})
        agent, sent = _holding(p5, tr, hold), []
        agent._command = lambda assign, sent=sent: sent.append(assign.copy())
        agent._round_if_due = lambda t: None  # a round that does not settle
        agent._tick(tr)
        assert sent == []
        agent._round_if_due = lambda t: setattr(t, "active", False)  # this one settles
        agent._tick(tr)
        if hold:
            assert len(sent) == 1 and np.array_equal(sent[0], a5)
        else:  # an anytime robot commanded each new task in its round, not at the end
            assert sent == []

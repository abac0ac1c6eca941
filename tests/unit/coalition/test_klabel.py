"""NAC's K labels (swarm.coalition.klabel): what each one means, checked on solves."""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings

from swarm.coalition.klabel import CHAIN_K, EPSILON, K_LEVELS, chain_lengths, executed_at, k_labels
from swarm.coalition.runner import run_ks_coal
from swarm.model.problem import CoalitionProblem
from swarm.model.team import TeamUtility
from tests.unit.coalition.problems import problems

ROUNDS = 12


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_chain_labels_credit_exactly_the_robots_an_improvement_moved(problem: CoalitionProblem):
    team = TeamUtility(problem)
    res = run_ks_coal(problem, np.full(problem.n_robots, CHAIN_K), ROUNDS, team=team)
    length = chain_lengths(res)
    moved = np.asarray(res.extra["raising_switches"]) > 0
    assert np.array_equal(length > 0, moved)
    assert length.max(initial=0) <= CHAIN_K
    # a k = 1 solve finds chains of one switch only
    one = run_ks_coal(problem, np.ones(problem.n_robots, dtype=np.int64), ROUNDS, team=team)
    assert set(chain_lengths(one, 1).tolist()) <= {0, 1}


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_the_counterfactual_caps_the_chain_label_only_where_no_utility_is_lost(
        problem: CoalitionProblem):
    team = TeamUtility(problem)
    lab = k_labels(problem, team, problem.initial, rounds=ROUNDS, budget=0)
    assert set(lab.chain.tolist()) <= set(K_LEVELS)
    assert np.array_equal(lab.counterfactual, np.minimum(lab.chain, lab.cap))
    target = executed_at(lab.solve, ROUNDS)
    kept = run_ks_coal(problem, lab.counterfactual, ROUNDS, problem.initial, team=team)
    assert executed_at(kept, ROUNDS) >= (1 - EPSILON) * target - 1e-12 or \
        np.array_equal(lab.counterfactual, lab.chain)
    for c in K_LEVELS:  # no smaller cap that changes the budgets would have done
        if c >= lab.cap:
            break
        ks = np.minimum(lab.chain, c)
        if not np.array_equal(ks, lab.chain):
            res = run_ks_coal(problem, ks, ROUNDS, problem.initial, team=team)
            assert executed_at(res, ROUNDS) < (1 - EPSILON) * target

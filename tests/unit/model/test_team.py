"""TeamUtility's memoised evaluations agree with one another and with the task's value."""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarm.model.team import TeamUtility, mask_of
from tests.unit.coalition.problems import problems


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(), st.data())
def test_f_mask_is_f_of_the_sorted_members(problem, data):
    team = TeamUtility(problem)
    n = problem.n_robots
    for _ in range(5):
        m = data.draw(st.integers(0, problem.n_tasks - 1))
        members = data.draw(st.sets(st.integers(0, n - 1)))
        want = float(problem.tasks[m].utility.value(np.asarray(sorted(members), dtype=np.int64)))
        # twice: the first call fills the memo, the second reads it
        assert team.f_mask(m, mask_of(members)) == want
        assert team.f_mask(m, mask_of(members)) == want
        assert team.f(m, tuple(sorted(members))) == want


@given(problems(max_robots=3, max_tasks=2))
def test_f_mask_decodes_robots_above_a_machine_word(problem):
    # a team of 170 robots has bits above 63: f_mask hands f the sorted robots it names
    team = TeamUtility(problem)
    asked: list[tuple[int, tuple[int, ...]]] = []
    team.f = lambda m, members: asked.append((m, members)) or 1.5  # type: ignore[method-assign]
    assert team.f_mask(0, mask_of([169, 0, 64, 63])) == 1.5
    assert team.f_mask(0, mask_of([169, 0, 64, 63])) == 1.5
    assert asked == [(0, (0, 63, 64, 169))]

"""The k-pays study: problems cut from the world are small, valid and solved exactly."""
from __future__ import annotations

from swarm.bench.kpays import cut, problems, study
from swarm.coalition.exact import search_size
from swarm.config import load_scenario
from swarm.episode import snapshot_problem
from swarm.tasks.kinds import task_ref


def test_cut_problems_are_small_and_hold_a_capture_task():
    cfg = load_scenario("default").scaled(60)
    cut_ = problems(cfg, [1], [25], 4, 6, 5_000)
    assert cut_, "no problem cut from the snapshot"
    for p in cut_:
        assert 2 <= p.n_robots <= 6 and search_size(p) <= 5_000
        assert any(task_ref(t.id)[0] == "capture" for t in p.tasks)
        assert all(r.team == "swat" for r in p.robots)
        assert all(len(nb) == p.n_robots - 1 for nb in p.neighbours)  # complete graph


def test_longer_chains_never_end_below_the_optimum_or_above_it():
    cfg = load_scenario("default").scaled(60)
    snap = snapshot_problem(cfg, 1, 25, algo="idle")
    centre = next(i for i, r in enumerate(snap.robots) if r.team == "swat"
                  and any(task_ref(snap.tasks[m].id)[0] == "capture" for m in r.tasks))
    p = cut(snap, centre, 5, 5_000)
    assert p is not None
    row = study(p, 300)
    for k in (1, 2, 3):
        assert row[f"ks{k}"]["converged"]
        assert row[f"ks{k}"]["utility"] <= row["optimum"] + 1e-9
        assert row[f"ks{k}"]["optimal"] == (row[f"ks{k}"]["utility"] >= row["optimum"] - 1e-9)
    # with k as large as the number of robots, a KSS assignment on a complete graph is
    # optimal (docs/ks_coal.md): on a cut of at most 3 robots, KS3 reaches the optimum
    small = cut(snap, centre, 3, 5_000)
    assert small is not None and small.n_robots <= 3
    assert study(small, 300)["ks3"]["optimal"]

"""The learned models' fingerprints are of behaviour (swarm.fingerprint): they follow what
the features and observations are, on the recorded reference views, not the source text."""
from __future__ import annotations

import numpy as np
import pytest

from swarm import fingerprint as fp
from swarm.learn.data import fingerprint as nac_fingerprint
from swarm.rl.policy import fingerprint as rl_fingerprint
from swarm.tasks.capture import CaptureTime


def test_the_reference_problems_are_the_default_scenarios_with_every_task_kind():
    problems = [p for p, _ in fp.reference_problems()]
    assert len(problems) == sum(len(steps) for _, steps in fp.CASES)
    kinds = {t.kind for p in problems for t in p.tasks}
    assert {"explore", "capture_time", "defend"} <= kinds, kinds
    assert all(p.n_robots == 120 for p in problems)


def test_the_fingerprints_are_stable():
    assert nac_fingerprint() == nac_fingerprint()
    assert rl_fingerprint() == rl_fingerprint()
    assert nac_fingerprint() != rl_fingerprint()


def _scaled_capture_utilities(monkeypatch, factor: float) -> None:
    value, values = CaptureTime.value, CaptureTime.values
    monkeypatch.setattr(CaptureTime, "value",
                        lambda self, members: value(self, members) * factor)
    monkeypatch.setattr(CaptureTime, "values",
                        lambda self, pool, masks: values(self, pool, masks) * factor)


def test_a_change_in_a_task_utility_changes_both_fingerprints(monkeypatch):
    before = nac_fingerprint(), rl_fingerprint()
    _scaled_capture_utilities(monkeypatch, 1 + 1e-6)
    after = nac_fingerprint(), rl_fingerprint()
    assert after[0] != before[0] and after[1] != before[1]


def test_last_bit_differences_keep_both_fingerprints(monkeypatch):
    """A sum's last bits differ between processors; a model must not go stale for that."""
    before = nac_fingerprint(), rl_fingerprint()
    problem, _ = next(fp.reference_problems())
    m = next(m for m, t in enumerate(problem.tasks) if t.kind == "capture_time")
    members = np.array([i for i, r in enumerate(problem.robots) if m in r.tasks][:2])
    exact = problem.tasks[m].utility.value(members)
    _scaled_capture_utilities(monkeypatch, 1 + 4 * np.finfo(float).eps)
    assert problem.tasks[m].utility.value(members) != exact  # the values did change
    assert (nac_fingerprint(), rl_fingerprint()) == before


def test_a_changed_feature_changes_only_its_models_fingerprint(monkeypatch):
    from swarm.learn import data

    before = nac_fingerprint(), rl_fingerprint()
    graph = data.team_graph

    def shifted(*args, **kwargs):
        g = graph(*args, **kwargs)
        g.edge_attr[:, -1] += np.float32(1e-3)  # the on-task indicator, nudged
        return g

    monkeypatch.setattr(data, "team_graph", shifted)
    assert nac_fingerprint() != before[0] and rl_fingerprint() == before[1]


def test_a_reference_file_of_anything_but_views_is_refused(tmp_path, monkeypatch):
    import msgpack

    bad = tmp_path / "views.msgpack"
    bad.write_bytes(msgpack.packb([b"not a view"]))
    monkeypatch.setattr(fp, "REFERENCE", bad)
    with pytest.raises(TypeError, match="not a team view"):
        nac_fingerprint()

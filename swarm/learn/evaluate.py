"""`swarm nac eval`: how well a model's K and Init heads match a data folder's labels
(numpy only: the same forward pass the agents run)."""
from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from swarm.coalition.klabel import DEFAULT_LABEL
from swarm.learn.data import K_LEVELS, STARTS, Sample, load_dir
from swarm.nac.infer import NacModel


def metrics(model: NacModel, samples: Iterable[Sample]) -> dict[str, Any]:
    """K accuracy (the prediction at the model's thresholds = k*), K MSE (raw output against k*), K accuracy per
    level, and Init top-1 accuracy (the highest-scored option = nu*'s task, idle included),
    over every robot of every sample."""
    k_hit = init_hit = robots = graphs = 0
    k_se = 0.0
    per_level = {k: [0, 0] for k in K_LEVELS}
    for s in samples:
        outputs = model.forward(s.graph)
        k_raw = outputs[0]
        k_int, choice = model.predict(s.graph, outputs)
        k_hit += int((k_int == s.k).sum())
        k_se += float(((k_raw - s.k) ** 2).sum())
        init_hit += int((choice == s.task).sum())
        for k in K_LEVELS:
            mask = s.k == k
            per_level[k][0] += int((k_int[mask] == k).sum())
            per_level[k][1] += int(mask.sum())
        robots += s.graph.n_robots
        graphs += 1
    n = max(robots, 1)
    return {"samples": graphs, "robots": robots, "k_accuracy": k_hit / n, "k_mse": k_se / n,
            "k_accuracy_by_level": {str(k): (h / c if c else None)
                                    for k, (h, c) in per_level.items()},
            "init_top1": init_hit / n}


def evaluate(model: NacModel, data_dir: Path) -> dict[str, Any]:
    """`metrics` over every sample of a data folder, and apart for each start, against the
    K label the model learned."""
    data = model.meta.get("data", {}) if isinstance(model.meta, dict) else {}
    _, by_seed = load_dir(data_dir, data.get("k_label", DEFAULT_LABEL))
    samples = [s for seed in sorted(by_seed) for s in by_seed[seed]]
    out = metrics(model, samples)
    out["by_start"] = {start: metrics(model, [s for s in samples if s.start == start])
                       for start in STARTS if any(s.start == start for s in samples)}
    out["seeds"] = sorted(by_seed)
    return out


__all__ = ["evaluate", "metrics"]

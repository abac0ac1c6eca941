"""`swarm nac eval`: how well a model's K and Init heads match a data folder's labels
(numpy only: the same forward pass the agents run)."""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarm.coalition.klabel import DEFAULT_LABEL
from swarm.errors import SwarmError
from swarm.learn.data import DEFAULT_INIT, K_LEVELS, STARTS, Sample, load_dir
from swarm.model.problem import IDLE
from swarm.nac.infer import NacModel


def metrics(model: NacModel, samples: Iterable[Sample]) -> dict[str, Any]:
    """K accuracy (the prediction at the model's thresholds = k*), K MSE (raw output against k*), K accuracy per
    level, and Init top-1 accuracy (the highest-scored option = nu*'s task, idle included),
    over every robot of every sample."""
    return _rates([_tally(model, s) for s in samples])


# one sample's counts: K hits, K squared error, Init hits, robots, per level (hits, robots)
Tally = tuple[int, float, int, int, dict[int, tuple[int, int]]]


def _tally(model: NacModel, s: Sample) -> Tally:
    """The forward pass on one sample and what `metrics` counts of it."""
    outputs = model.forward(s.graph)
    k_int, choice = model.predict(s.graph, outputs)
    levels = {k: (int((k_int[s.k == k] == k).sum()), int((s.k == k).sum())) for k in K_LEVELS}
    return (int((k_int == s.k).sum()), float(((outputs[0] - s.k) ** 2).sum()),
            int((choice == s.task).sum()), s.graph.n_robots, levels)


def _rates(tallies: Sequence[Tally]) -> dict[str, Any]:
    """`metrics` of samples from their tallies, summed in their order."""
    k_hit = init_hit = robots = 0
    k_se = 0.0
    per_level = {k: [0, 0] for k in K_LEVELS}
    for hit, se, init, n_robots, levels in tallies:
        k_hit += hit
        k_se += se
        init_hit += init
        robots += n_robots
        for k, (h, c) in levels.items():
            per_level[k][0] += h
            per_level[k][1] += c
    n = max(robots, 1)
    return {"samples": len(tallies), "robots": robots, "k_accuracy": k_hit / n,
            "k_mse": k_se / n,
            "k_accuracy_by_level": {str(k): (h / c if c else None)
                                    for k, (h, c) in per_level.items()},
            "init_top1": init_hit / n}


def label_shares(samples: Sequence[Sample]) -> dict[str, Any]:
    """What the labels are, over every robot of `samples`: the share of each k* level and
    the share that nu* leaves idle."""
    if not samples:
        return {"robots": 0, "k_shares": {}, "idle": None}
    k = np.concatenate([s.k for s in samples])
    task = np.concatenate([s.task[s.graph.robots] for s in samples])
    return {"robots": len(k),
            "k_shares": {str(lv): float(np.mean(k == lv)) for lv in K_LEVELS},
            "idle": float(np.mean(task == IDLE))}


def evaluate(model: NacModel, data_dir: Path, seeds: Sequence[int] | None = None,
             ) -> dict[str, Any]:
    """`metrics` over every sample of a data folder (of its episodes `seeds`, default all),
    and apart for each start, against the K and Init labels the model learned, with the
    labels' shares (`label_shares`) per start."""
    data = model.meta.get("data", {}) if isinstance(model.meta, dict) else {}
    meta, by_seed = load_dir(data_dir, data.get("k_label", DEFAULT_LABEL),
                             data.get("init_label", DEFAULT_INIT))
    if seeds is not None:
        missing = sorted(set(seeds) - set(by_seed))
        if missing:
            raise SwarmError(f"{data_dir} holds no episode of seed {', '.join(map(str, missing))}")
        by_seed = {sd: by_seed[sd] for sd in seeds}
    samples = [s for seed in sorted(by_seed) for s in by_seed[seed]]
    tallies = [_tally(model, s) for s in samples]  # one forward pass a sample
    out = _rates(tallies)
    starts = [st for st in STARTS if any(s.start == st for s in samples)]
    out["by_start"] = {st: _rates([t for s, t in zip(samples, tallies, strict=True)
                                   if s.start == st]) for st in starts}
    out["labels"] = {st: label_shares([s for s in samples if s.start == st]) for st in starts}
    out["seeds"] = sorted(by_seed)
    out["scenario"] = meta.get("scenario")
    return out


def held_out(model: NacModel, data_dir: Path) -> list[int]:
    """The episodes of `data_dir` the model was validated on (its metadata's split of that
    folder); SwarmError if the model was not trained on the folder."""
    folders = (model.meta.get("data", {}) if isinstance(model.meta, dict) else {}).get(
        "folders", [])
    for f in folders:
        if Path(f.get("dir", "")).resolve() == data_dir.resolve():
            return [int(s) for s in f.get("val_seeds", [])]
    raise SwarmError(f"the model was not trained on {data_dir}: its folders are "
                     + (", ".join(str(f.get("dir")) for f in folders) or "not recorded"))


__all__ = ["evaluate", "held_out", "label_shares", "metrics"]

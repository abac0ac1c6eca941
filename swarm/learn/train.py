"""`swarm nac train`: HGAN-K and HGAN-Init trained together, supervised (paper section III.C).

- Data: one or more folders `swarm nac data` wrote (the default scene's first: its
  scenario picks the K thresholds), e.g. the default scene and the novel cases.
- Split by episode seed, in each folder: the last `val_share` of its seeds (at least one)
  are held out, so no trigger of a validation episode is seen in training (consecutive
  triggers of one episode are nearly the same problem); a folder of one episode trains only.
- Labels: the K label `label` of `swarm.coalition.klabel.LABELS` (default `chain`,
  `swarm.coalition.klabel.DEFAULT_LABEL`), and nu*'s task.
- Losses: HGAN-K an ordinal loss on its one real output k: the all-threshold logistic loss
  with cut points between the levels (1.5 and 2.5), each robot weighted by the inverse
  frequency of its k* level in the training set (most robots are k* = 1); HGAN-Init a
  cross entropy per robot over its task edges and idle, against nu*'s task. The total is
  their sum; the curves show both.
- Thresholds: after training, the cut of the head's output into k = 1, 2, 3 is picked on
  the cost of the solves it leads to (`swarm.learn.tune`) and stored in the model.
- Adam, mini-batches of graphs, the learning rate halved after `lr_patience` epochs without
  a better validation total, early stopping on it after `patience`; the
  best epoch's weights are exported (`swarm.nac.model.export_npz`) with the metadata the
  shipped model carries (data seeds, metrics, the feature fingerprint, the command).
- Reproducible from `seed` (torch and the batch order), single process.
"""
from __future__ import annotations

import copy
import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch_geometric.data import Batch

from swarm.bench.harness import machine, progress, pyplot
from swarm.coalition.klabel import DEFAULT_LABEL
from swarm.config import ScenarioCfg
from swarm.errors import SwarmError
from swarm.learn.data import DEFAULT_INIT, K_LEVELS, Sample, fingerprint, load_dir
from swarm.learn.evaluate import metrics
from swarm.learn.tune import SEEDS as TUNE_SEEDS
from swarm.learn.tune import TRIGGERS as TUNE_TRIGGERS
from swarm.learn.tune import tune_thresholds
from swarm.nac.infer import NacModel
from swarm.nac.model import NacNet, export_npz, to_heterodata, to_numpy


def split_seeds(seeds: list[int], val_share: float) -> tuple[list[int], list[int]]:
    """(train, validation) episode seeds: the last `val_share` of them, at least one, held out."""
    if len(seeds) < 2:
        raise SwarmError("training needs the data of at least 2 episodes (one is held out)")
    n_val = min(len(seeds) - 1, max(1, round(val_share * len(seeds))))
    ordered = sorted(seeds)
    return ordered[:-n_val], ordered[-n_val:]


def _tensors(samples: list[Sample]) -> list[Any]:
    out = []
    for s in samples:
        d = to_heterodata(s.graph)
        d["robot"].k_label = torch.as_tensor(s.k, dtype=torch.float32)
        d["robot"].task_label = torch.as_tensor(s.task, dtype=torch.long)
        out.append(d)
    return out


def _init_loss(batch: Any, edge_score: torch.Tensor, idle_score: torch.Tensor) -> torch.Tensor:
    """Mean over robots of the cross entropy over (its task edges, idle) against nu*."""
    er, et = batch["robot", "can", "task"].edge_index
    n = idle_score.shape[0]
    # log-sum-exp per robot over its edges and idle, stable: shift by the per-robot max
    top = idle_score.detach().clone()
    top = top.scatter_reduce(0, er, edge_score.detach(), reduce="amax")
    denom = torch.exp(idle_score - top)
    denom = denom.index_add(0, er, torch.exp(edge_score - top[er]))
    log_z = top + torch.log(denom)
    label = batch["robot"].task_label
    # the label's score: idle, or the edge of that robot to the label's task vertex
    picked = idle_score.clone()
    task_offset = batch["task"].ptr[batch["robot"].batch] if hasattr(batch["task"], "ptr") \
        else torch.zeros(n, dtype=torch.long)
    want = torch.where(label >= 0, label + task_offset, torch.full_like(label, -1))
    hit = want[er] == et
    picked = picked.index_put((er[hit],), edge_score[hit])
    return (log_z - picked).mean()


CUTS = (1.5, 2.5)  # the ordinal loss's cut points between the K levels
SHARPNESS = 4.0  # its logistic slope per unit of k


def _k_loss(k: torch.Tensor, label: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Class-weighted all-threshold ordinal loss: for each cut c, softplus of the margin by
    which k sits on the wrong side of c (label above c: k should be too)."""
    w = weights[label.long() - K_LEVELS[0]]
    loss = torch.zeros_like(k)
    for c in CUTS:
        side = torch.where(label > c, 1.0, -1.0)
        loss = loss + torch.nn.functional.softplus(-side * (k - c) * SHARPNESS)
    return (w * loss).sum() / w.sum()


def _epoch(net: NacNet, data: list[Any], weights: torch.Tensor, batch_size: int,
           opt: torch.optim.Optimizer | None, rng: np.random.Generator | None) -> dict[str, float]:
    order = rng.permutation(len(data)) if rng is not None else np.arange(len(data))
    tot_k = tot_init = 0.0
    count = 0
    net.train(opt is not None)
    for start in range(0, len(data), batch_size):
        batch = Batch.from_data_list([data[j] for j in order[start:start + batch_size]])
        with torch.set_grad_enabled(opt is not None):
            k, edge_score, idle_score = net(batch)
            lk = _k_loss(k, batch["robot"].k_label, weights)
            li = _init_loss(batch, edge_score, idle_score)
            if opt is not None:
                opt.zero_grad()
                (lk + li).backward()
                opt.step()
        n = batch["robot"].num_nodes
        tot_k += float(lk.detach()) * n
        tot_init += float(li.detach()) * n
        count += n
    return {"k": tot_k / max(count, 1), "init": tot_init / max(count, 1)}


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """How `train_model` trains (the flags of `swarm nac train`)."""

    epochs: int = 60  # at most this many
    patience: int = 8  # epochs without a better validation loss before stopping
    hidden: int = 32  # the layers' width
    heads: int = 2  # attention heads (divides `hidden`)
    batch: int = 16  # graphs per batch
    lr: float = 3e-3  # Adam's learning rate
    lr_patience: int = 3  # epochs without a better validation loss before halving it (0: never)
    val_share: float = 0.2  # share of episode seeds held out
    seed: int = 0  # the initial weights and the batch order
    threads: int | None = None  # torch threads (None: torch's own)
    label: str = DEFAULT_LABEL  # the K label HGAN-K learns
    init: str = DEFAULT_INIT  # the Init label HGAN-Init learns (swarm.learn.data.INIT_LABELS)
    tune_seeds: Sequence[int] = TUNE_SEEDS  # held-out episodes that pick the K thresholds
    tune_triggers: int = TUNE_TRIGGERS  # triggers per tuning episode (0: no tuning)
    command: str = ""  # the command line, for the model's metadata

    def __post_init__(self) -> None:
        if self.hidden % self.heads:
            raise SwarmError(f"--hidden ({self.hidden}) must be a multiple of --heads "
                             f"({self.heads})")


def train_model(data_dirs: Path | Sequence[Path], out: Path, config: TrainConfig = TrainConfig(),
                tune_cfg: ScenarioCfg | None = None) -> dict[str, Any]:
    """Train on the data folders, pick the K thresholds on `tune_cfg`'s held-out triggers
    (None, or `config.tune_triggers` 0: rounding), export the best epoch to `out` (.npz),
    with its curves (.png) and its report (.json: what the .npz's metadata holds) beside it.
    The report's metrics are over all validation episodes and per folder's scenario."""
    c = config
    epochs, patience, hidden, heads, batch, lr = c.epochs, c.patience, c.hidden, c.heads, \
        c.batch, c.lr
    label, seed = c.label, c.seed
    if c.threads:
        torch.set_num_threads(c.threads)
    dirs = [Path(data_dirs)] if isinstance(data_dirs, (str, Path)) else [Path(d) for d in data_dirs]
    folders, train_s, val_s = [], [], []
    val_by_scene: dict[str, list[Sample]] = {}  # each validation episode is of one scenario
    for d in dirs:
        meta, by_seed = load_dir(d, label, c.init)
        if meta.get("fingerprint") != fingerprint():
            raise SwarmError(f"{d} was made by other feature code (fingerprint "
                             f"{meta.get('fingerprint')}, now {fingerprint()}): run swarm nac "
                             f"data again")
        if len(dirs) > 1 and len(by_seed) == 1:
            train_seeds, val_seeds = sorted(by_seed), list[int]()
        else:
            train_seeds, val_seeds = split_seeds(sorted(by_seed), c.val_share)
        tr_d = [s for sd in train_seeds for s in by_seed[sd]]
        va_d = [s for sd in val_seeds for s in by_seed[sd]]
        train_s += tr_d
        val_s += va_d
        val_by_scene.setdefault(meta["scenario"], []).extend(va_d)
        folders.append({"dir": str(d), "scenario": meta["scenario"], "steps": meta.get("steps"),
                        "train_seeds": train_seeds, "val_seeds": val_seeds,
                        "train_graphs": len(tr_d), "val_graphs": len(va_d),
                        "data_command": meta.get("command", ""), "k_label": label,
                        "init_label": c.init})
    if not train_s or not val_s:
        raise SwarmError(f"{', '.join(map(str, dirs))}: no samples in the training or "
                         f"validation episodes")
    counts = np.bincount(np.concatenate([s.k for s in train_s]) - K_LEVELS[0],
                         minlength=len(K_LEVELS)).astype(float)
    weights = torch.as_tensor(counts.sum() / (len(K_LEVELS) * np.maximum(counts, 1.0)),
                              dtype=torch.float32)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net = NacNet(hidden=hidden, heads=heads, seed=seed)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    plateau = torch.optim.lr_scheduler.ReduceLROnPlateau(
        opt, factor=0.5, patience=max(c.lr_patience - 1, 0), threshold=1e-6,
        threshold_mode="abs") if c.lr_patience else None
    train_d, val_d = _tensors(train_s), _tensors(val_s)
    curve: list[dict[str, float]] = []
    best, best_state, best_epoch, since = float("inf"), copy.deepcopy(net.state_dict()), 0, 0
    start = time.perf_counter()
    bar = progress(epochs, "epochs", unit="epoch")
    try:
        for epoch in range(1, epochs + 1):
            tr = _epoch(net, train_d, weights, batch, opt, rng)
            va = _epoch(net, val_d, weights, batch, None, None)
            curve.append({"epoch": epoch, "train_k": tr["k"], "train_init": tr["init"],
                          "val_k": va["k"], "val_init": va["init"],
                          "lr": opt.param_groups[0]["lr"]})
            if bar is not None:
                bar.set_postfix(val_k=f"{va['k']:.3f}", val_init=f"{va['init']:.3f}")
                bar.update(1)
            total = va["k"] + va["init"]
            if plateau is not None:
                plateau.step(total)
            if total < best - 1e-6:
                best, best_state, best_epoch, since = total, copy.deepcopy(net.state_dict()), epoch, 0
            else:
                since += 1
                if since >= patience:
                    break
    finally:
        if bar is not None:
            bar.close()
    net.load_state_dict(best_state)
    wall = time.perf_counter() - start
    report: dict[str, Any] = {
        # the first folder's figures (the scene the thresholds are tuned on), then all of them
        "data": {**folders[0], "train_graphs_all": len(train_s), "val_graphs_all": len(val_s),
                 "folders": folders},
        "training": {"epochs_run": len(curve), "best_epoch": best_epoch, "seed": seed,
                     "hidden": hidden, "heads": heads, "batch": batch, "lr": lr,
                     "lr_patience": c.lr_patience,
                     "patience": patience, "k_weights": weights.tolist(), "wall_s": wall,
                     "threads": torch.get_num_threads(), "command": c.command},
        "fingerprint": fingerprint(), "curve": curve,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    model = NacModel(*to_numpy(net), report)  # the numpy forward pass the agents run
    if tune_cfg is not None and c.tune_triggers > 0:
        tuned = tune_thresholds(model, tune_cfg, c.tune_seeds, c.tune_triggers)
        report["tuning"] = tuned
        report["k_thresholds"] = tuned["k_thresholds"]
    report["metrics"] = {"train": metrics(model, train_s), "validation": metrics(model, val_s)}
    if len(folders) > 1:
        report["validation_by_scenario"] = {
            name: metrics(model, samples) for name, samples in val_by_scene.items() if samples}
    export_npz(net, out, report)
    # the reference episodes (swarm.bench.processors) with this model as NAC's: the figures
    # a results file made with it carries, so a table is stale exactly when its model is not
    report["machine"] = _machine_with(out)
    export_npz(net, out, report)
    report["curve_png"] = str(_plot(curve, best_epoch, out.with_suffix(".png")))
    out.with_suffix(".json").write_text(json.dumps(report, indent=1) + "\n")
    return report


def _machine_with(model: Path) -> dict[str, Any]:
    """`machine()` with the model at `model` as the one NAC's reference episode runs."""
    from swarm.nac.algorithms import MODEL_ENV

    before = os.environ.get(MODEL_ENV)
    os.environ[MODEL_ENV] = str(model)
    try:
        return machine()
    finally:
        if before is None:
            del os.environ[MODEL_ENV]
        else:
            os.environ[MODEL_ENV] = before


def _plot(curve: list[dict[str, float]], best_epoch: int, path: Path) -> Path:
    """The paper's Fig. 7 (left and middle): training and validation loss of both heads."""
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    ep = [c["epoch"] for c in curve]
    for axis, head, title in ((ax[0], "k", "HGAN-K (weighted ordinal loss)"),
                              (ax[1], "init", "HGAN-Init (cross entropy)")):
        axis.plot(ep, [c[f"train_{head}"] for c in curve], label="training")
        axis.plot(ep, [c[f"val_{head}"] for c in curve], label="validation")
        axis.axvline(best_epoch, color="grey", linestyle=":", label=f"best epoch {best_epoch}")
        axis.set(title=title, xlabel="epoch", ylabel="loss")
        axis.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

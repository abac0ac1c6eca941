"""`swarm nac data|train|eval`: NAC's training data, training and held-out metrics
(docs/nac.md). Training needs the `nac` extra (torch, torch-geometric); nothing else does."""
from __future__ import annotations

import argparse
import json
import os
import shlex
from pathlib import Path
from typing import Any

from swarm.argtypes import nonneg, positive
from swarm.coalition.klabel import DEFAULT_LABEL, LABELS
from swarm.commands import add_parser
from swarm.commands.sim_cmd import parse_seeds
from swarm.errors import SwarmError
from swarm.learn.data import DEFAULT_INIT, INIT_LABELS, LEVEL
from swarm.learn.tune import SEEDS as TUNE_SEEDS
from swarm.learn.tune import TRIGGERS as TUNE_TRIGGERS

NAC_EXTRA = 'swarm nac train needs the nac extra: pip install -e ".[nac]"'


def register(sub: Any) -> dict[str, Any]:
    n = add_parser(sub, "nac")
    kinds = n.add_subparsers(dest="nac", metavar="STEP", required=True)
    d = kinds.add_parser("data", help="labelled snapshots of KS4 episodes")
    d.add_argument("--scenario", default="default", help="a shipped scenario or a TOML file")
    d.add_argument("--episodes", type=positive, default=None,
                   help="episodes with seeds 0..E-1 (or give --seeds)")
    d.add_argument("--seeds", type=parse_seeds, default=None,
                   help="episode seeds, e.g. 100-109 or 1,4,9")
    d.add_argument("--steps", type=positive, default=None,
                   help="steps per episode (default: the scenario's)")
    d.add_argument("--jobs", type=positive, default=None,
                   help=f"worker processes (default: one per CPU, {os.cpu_count() or 1} here)")
    d.add_argument("--quick", action="store_true", help="the scenario scaled down (tests)")
    d.add_argument("--out", required=True, help="output folder")
    t = kinds.add_parser("train", help="train HGAN-K and HGAN-Init on data folders")
    t.add_argument("data", nargs="+",
                   help="folders `swarm nac data` wrote (the first one's scenario tunes the "
                        "K thresholds), e.g. the default scene and the novel cases")
    t.add_argument("-o", "--output", required=True, help="the model file (.npz)")
    t.add_argument("--epochs", type=positive, default=60, help="at most this many")
    t.add_argument("--patience", type=positive, default=8,
                   help="epochs without a better validation loss before stopping")
    t.add_argument("--hidden", type=positive, default=32, help="the layers' width")
    t.add_argument("--heads", type=positive, default=2, help="attention heads (divides --hidden)")
    t.add_argument("--batch", type=positive, default=16, help="graphs per batch")
    t.add_argument("--lr", type=float, default=3e-3, help="Adam's learning rate")
    t.add_argument("--lr-patience", type=nonneg, default=3,
                   help="epochs without a better validation loss before the learning rate is "
                        "halved (0: never; default %(default)s)")
    t.add_argument("--val", type=float, default=0.2, help="share of episode seeds held out")
    t.add_argument("--seed", type=int, default=0,
                   help="the initial weights and the batch order")
    t.add_argument("--threads", type=positive, default=None, help="torch threads")
    t.add_argument("--label", choices=LABELS, default=DEFAULT_LABEL,
                   help="the K label HGAN-K learns (docs/nac.md; default %(default)s)")
    t.add_argument("--init-label", choices=INIT_LABELS, default=DEFAULT_INIT,
                   help="the Init label HGAN-Init learns: best, the best known of a trigger's "
                        f"two KS4 solves; level, a graph's own start's solve where it is "
                        f"within {100 * LEVEL:g}%% of the best known (docs/nac.md; default "
                        "%(default)s)")
    t.add_argument("--tune-seeds", type=parse_seeds, default=list(TUNE_SEEDS),
                   help="held-out episodes whose triggers pick the K thresholds "
                        f"(default {','.join(map(str, TUNE_SEEDS))})")
    t.add_argument("--tune-triggers", type=nonneg, default=TUNE_TRIGGERS,
                   help="triggers per tuning episode (0: no tuning, k rounded; "
                        "default %(default)s)")
    e = kinds.add_parser("eval", help="K and Init metrics of a model on data folders")
    e.add_argument("model", help="a model file (.npz) `swarm nac train` wrote")
    e.add_argument("data", nargs="+", help="folders `swarm nac data` wrote")
    e.add_argument("--held-out", action="store_true",
                   help="only the episodes of each folder the model was validated on")
    e.add_argument("--json", action="store_true", help="every metric as one JSON object")
    e.add_argument("-o", "--output", default=None,
                   help="write the metrics of every folder, with the command and the "
                        "machine, to this JSON file")
    return {"nac": cmd_nac}


def cmd_nac(args: argparse.Namespace) -> int:
    command = "swarm " + " ".join(shlex.quote(a) for a in args.argv)
    if args.nac == "data":
        return _data(args, command)
    if args.nac == "train":
        try:
            from swarm.learn import train
        except ImportError as e:
            raise SwarmError(f"{NAC_EXTRA} ({e})") from None
        from swarm.learn.data import data_scenario

        config = train.TrainConfig(epochs=args.epochs, patience=args.patience,
                                   hidden=args.hidden, heads=args.heads, batch=args.batch,
                                   lr=args.lr, lr_patience=args.lr_patience, val_share=args.val,
                                   seed=args.seed,
                                   threads=args.threads, label=args.label, init=args.init_label,
                                   tune_seeds=args.tune_seeds, tune_triggers=args.tune_triggers,
                                   command=command)
        dirs = [Path(d) for d in args.data]
        report = train.train_model(dirs, Path(args.output), config, data_scenario(dirs[0]))
        print(f"wrote {args.output} and {report['curve_png']}: "
              + _metrics_line(report["metrics"]["validation"]))
        return 0
    from swarm.learn.evaluate import evaluate, held_out
    from swarm.nac.infer import NacModel

    model = NacModel.load(Path(args.model))
    dirs = [Path(d) for d in args.data]
    each = [evaluate(model, d, held_out(model, d) if args.held_out else None) for d in dirs]
    folders = [{"dir": str(d), **m} for d, m in zip(dirs, each, strict=True)]
    if args.output:
        from swarm.bench.harness import machine

        doc = {"command": command, "machine": machine(), "model": args.model,
               "fingerprint": model.meta.get("fingerprint") if isinstance(model.meta, dict)
               else None, "held_out": args.held_out, "folders": folders}
        Path(args.output).write_text(json.dumps(doc, indent=1) + "\n")
    if args.json:  # one folder's object, or a list of them, each naming its folder
        print(json.dumps(each[0] if len(dirs) == 1 else folders, indent=1))
        return 0
    for d, m in zip(dirs, each, strict=True):
        print(("" if len(dirs) == 1 else f"{d}: ") + _metrics_line(m))
    return 0


def _data(args: argparse.Namespace, command: str) -> int:
    from swarm.bench.harness import progress
    from swarm.learn.data import make_data, scenario

    if args.seeds is None and args.episodes is None:
        raise SwarmError("give --episodes E or --seeds LIST")
    seeds = args.seeds if args.seeds is not None else list(range(args.episodes))
    cfg = scenario(args.scenario, args.quick)
    bar = progress(len(seeds), "episodes")
    try:
        meta = make_data(cfg, seeds, args.steps, Path(args.out), args.jobs or os.cpu_count() or 1,
                         command, bar, args.quick)
    finally:
        if bar is not None:
            bar.close()
    print(f"wrote {sum(meta['samples'].values())} samples of {len(seeds)} episodes to {args.out}")
    return 0


def _metrics_line(m: dict[str, Any]) -> str:
    return (f"K accuracy {m['k_accuracy']:.3f}  K MSE {m['k_mse']:.3f}  "
            f"Init top-1 {m['init_top1']:.3f}  ({m['samples']} graphs, {m['robots']} robots)")

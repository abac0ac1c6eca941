"""Shared pieces of the experiment harness: machine facts, output files, tables, plots."""
from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Hashable, Iterable, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from swarm.errors import SwarmError

RESULTS = Path("results")
BOOTSTRAP = 2000  # resamples of a bootstrap interval


def machine(quick: bool = False) -> dict[str, Any]:
    """What a figure was measured on (every results file carries it), with the reference
    episode's figures (`swarm.bench.processors`; the quick one for a `--quick` run), by
    which `merge_owners` knows that two machines' runs are comparable."""
    info: dict[str, Any] = {"platform": platform.platform(), "python": sys.version.split()[0],
                            "numpy": np.__version__, "cpus": os.cpu_count(),
                            "when": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
                            # the world's results depend on it (k-d trees, assignments)
                            "libraries": _versions(("scipy",))}
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=5, check=False)
        if out.returncode == 0:
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                   capture_output=True, text=True, timeout=5, check=False)
            info["commit"] = out.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu"] = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info["reference"] = _reference(quick)
    return info


@functools.lru_cache(maxsize=2)
def _reference(quick: bool) -> dict[str, Any]:
    from swarm.bench.processors import reference_episode

    return reference_episode(quick)


def _versions(names: Sequence[str]) -> dict[str, str]:
    from importlib import metadata

    out = {}
    for n in names:
        try:
            out[n] = metadata.version(n)
        except metadata.PackageNotFoundError:
            out[n] = "absent"
    return out


def source_digest(root: Path | None = None) -> str:
    """12 hex digits over the Python files of the `swarm` package (or `root`) as they are on disk
    now: two processes that computed it when they imported the same code agree."""
    root = root or Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(p.relative_to(root).as_posix().encode() + b"\0" + p.read_bytes())
    return h.hexdigest()[:12]


def progress(total: int, desc: str, unit: str = "episode", lines: bool = True) -> Any:
    """A tqdm bar on stderr when it is a terminal (as `swarm sim` shows). Off a terminal (a
    run in the background, its stderr a file) a `LineProgress` that writes a line at each
    tenth of the way, or None with `lines=False` (a caller that writes its own lines); None
    too on a terminal where tqdm is not installed (the core install, without `bench`)."""
    if not sys.stderr.isatty():
        return LineProgress(total, desc, unit) if lines else None
    try:
        from tqdm import tqdm
    except ImportError:
        return None

    return tqdm(total=total, desc=desc, unit=unit, leave=False)


class LineProgress:
    """tqdm's `update` / `set_postfix` / `close` as plain lines on stderr: `desc: n/total
    unit, elapsed s, postfix`, at each tenth of `total` (every update when it is at most 10)
    and at the end, so a log file says how far a long run is."""

    def __init__(self, total: int, desc: str, unit: str) -> None:
        self.total, self.desc, self.unit = max(int(total), 0), desc, unit
        self.n, self._shown, self._postfix = 0, 0, ""
        self._start = time.perf_counter()

    def set_postfix(self, **fields: Any) -> None:
        self._postfix = ", ".join(f"{k}={v}" for k, v in fields.items())

    def update(self, n: int = 1) -> None:
        self.n += n
        step = max(self.total // 10, 1)
        if self.n >= self.total or self.n - self._shown >= step:
            self._write()

    def close(self) -> None:
        if self.n != self._shown:
            self._write()

    def _write(self) -> None:
        self._shown = self.n
        tail = f", {self._postfix}" if self._postfix else ""
        try:
            print(f"{self.desc}: {self.n}/{self.total} {self.unit}s, "
                  f"{time.perf_counter() - self._start:.0f} s{tail}", file=sys.stderr, flush=True)
        except (OSError, ValueError):  # a closed or broken stderr: progress is not worth a crash
            pass


def cluster_facts(address: str, info: dict[str, Any], code: str) -> dict[str, Any]:
    """Where a `--scheduler` sweep ran, from `Client.scheduler_info()`: the scheduler, the
    workers' hosts and threads when the sweep started (`machine()` describes the head only),
    and the `source_digest` they all ran."""
    workers = info.get("workers", {})
    hosts = sorted({str(w.get("host") or addr.split("://")[-1].rsplit(":", 1)[0])
                    for addr, w in workers.items()})
    return {"scheduler": address, "workers": len(workers),
            "threads": sum(int(w.get("nthreads", 0)) for w in workers.values()),
            "hosts": hosts, "code": code}


def write_outputs(name: str, data: dict[str, Any], table: str, out_dir: Path,
                  plot: Any = None) -> list[Path]:
    """results/NAME.json, NAME.md and (if a figure is given) NAME.png."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{name}.json", out_dir / f"{name}.md"]
    paths[0].write_text(json.dumps(data, indent=1) + "\n")
    paths[1].write_text(table + "\n")
    if plot is not None:
        png = out_dir / f"{name}.png"
        plot.savefig(png, dpi=110, bbox_inches="tight")
        pyplot().close(plot)  # pyplot keeps every figure it made until it is closed
        paths.append(png)
    return paths


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    def cell(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def pyplot() -> Any:
    """matplotlib's pyplot on the Agg backend; SwarmError where it is not installed."""
    try:
        import matplotlib
    except ImportError:
        raise SwarmError("plots need matplotlib, which the core install leaves out: "
                         "pip install 'swarm-kscoal[bench]'") from None

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def slanted_labels(axis: Any) -> None:
    """Method names under a bar chart, slanted and ending at their bar, so long ones do not
    run into their neighbours."""
    axis.tick_params(axis="x", rotation=60)
    for label in axis.get_xticklabels():
        label.set_horizontalalignment("right")
        label.set_rotation_mode("anchor")


def method_colour(j: int) -> Any:
    """The j-th method's colour in a bench figure: tab20's dark shades first, then its
    light ones, so 20 methods get 20 colours and neighbours in a legend differ."""
    return pyplot().get_cmap("tab20").colors[(2 * j) % 20 + (2 * j) // 20 % 2]


def bootstrap(diff: np.ndarray, stat: Any = np.mean, reps: int = BOOTSTRAP,
               seed: int = 0) -> list[float]:
    """[statistic, 2.5% and 97.5% bootstrap quantiles] of `diff` over its rows (paired
    differences: one row per trigger, seed or snapshot), resampled with a fixed seed."""
    if len(diff) == 0:
        return [float("nan")] * 3
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(diff), size=(reps, len(diff)))
    boot = stat(diff[idx], axis=1)
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return [float(stat(diff)), float(lo), float(hi)]


def seed_span(seeds: Sequence[int]) -> str:
    """Seeds as a range where they are one (100-129), else listed; "none" for none."""
    seeds = list(seeds)
    if not seeds:
        return "none"
    if seeds == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f"{seeds[0]}-{seeds[-1]}"
    return ",".join(map(str, seeds))


def format_ci(v: Sequence[float], fmt: str = ".1f") -> str:
    """`bootstrap`'s [statistic, low, high] as "+s [+low, +high]"."""
    s, lo, hi = v
    return f"{s:+{fmt}} [{lo:+{fmt}}, {hi:+{fmt}}]"


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    arr = np.asarray(values, dtype=float)
    return (float(arr.mean()), float(arr.std())) if len(arr) else (float("nan"), float("nan"))


Cell = TypeVar("Cell", bound=Hashable)


def merge_owners(runs: Sequence[dict[str, Any]],
                 cells: Callable[[dict[str, Any]], Iterable[tuple[Cell, str]]],
                 replace: bool) -> tuple[dict[Cell, int], list[dict[str, Any]]]:
    """Which of `runs` gives each table cell, and the merged history (`swarm bench merge`).

    `cells(run)` names the cells a run holds, as (key, label). A cell held by two runs is
    an error (SwarmError naming its label), unless `replace`, where the later run's wins and
    the history entries of the earlier run list the label under `replaced`. The history is
    each run's own `runs` (or its command and machine), in order."""
    from swarm.errors import SwarmError

    histories = [[dict(h) for h in r.get("runs", [{"command": r.get("command", ""),
                                                   "machine": r.get("machine", {})}])]
                 for r in runs]
    # Runs are comparable when their reference episodes gave the same figures: the same
    # numerics, whatever the processor (docs/determinism.md). A run recorded before the
    # reference existed ran the processor-dependent numerics of that time: comparable only
    # with other such runs, on one kind of processor.
    machines = [h["machine"] for hs in histories for h in hs if isinstance(h.get("machine"), dict)]
    refs = {str(m["reference"].get("digest")) for m in machines
            if isinstance(m.get("reference"), dict)}
    if len(refs) > 1:
        raise SwarmError(f"the runs' reference episodes differ ({', '.join(sorted(refs))}): "
                         f"they ran different code or numerics; run them again at one commit")
    older = sum(not isinstance(m.get("reference"), dict) for m in machines)
    if refs and older:
        raise SwarmError(f"{older} of the runs carry no reference episode (recorded before the "
                         f"processor-independent numerics): run them again")
    cpus = {m["cpu"] for m in machines if "cpu" in m}
    if len(cpus) > 1 and not refs:
        raise SwarmError(f"the runs were made on different processors ({', '.join(sorted(cpus))})"
                         f" and carry no reference episode: run them again on one")
    owner: dict[Cell, int] = {}
    for n, r in enumerate(runs):
        for key, label in cells(r):
            if key in owner:
                if not replace:
                    raise SwarmError(f"{label} is in two of the runs (--replace: the later "
                                     f"one's)")
                for h in histories[owner[key]]:
                    h.setdefault("replaced", []).append(label)
            owner[key] = n
    return owner, [h for hs in histories for h in hs]

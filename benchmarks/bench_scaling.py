"""The cost of a `swarm up` step against the team's size: `bench_up.py` (lockstep) at
40, 80, 120 and 170 robots, in the fixed 100 m territory and at constant density (the
territory's area scaled with the team, `--density constant`), on this machine.

Writes docs/results/scaling.json and scaling.png: wall seconds per step and agent CPU
seconds per step against N on log-log axes, with the exponent b of a least-squares fit
wall = a N^b per density. Each point is one run; the machine must be otherwise idle.

    python benchmarks/bench_scaling.py [--robots 40,80,120,170] [--steps 50]
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from swarm.bench.harness import machine
from swarm.config import DENSITIES


def fit(ns: list[int], ys: list[float]) -> tuple[float, float]:
    """(a, b) of the least-squares line log y = log a + b log n."""
    xs, ls = [math.log(n) for n in ns], [math.log(y) for y in ys]
    mx, my = sum(xs) / len(xs), sum(ls) / len(ls)
    b = sum((x - mx) * (y - my) for x, y in zip(xs, ls)) / sum((x - mx) ** 2 for x in xs)
    return math.exp(my - b * mx), b


def run_one(robots: int, density: str, steps: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "up.json"
        proc = subprocess.run([sys.executable, str(HERE / "bench_up.py"), "--robots",
                               str(robots), "--density", density, "--steps", str(steps),
                               "-o", str(out)], capture_output=True, text=True, check=False)
        if proc.returncode != 0 or not out.is_file():
            raise SystemExit(f"bench_up.py --robots {robots} --density {density} failed:\n"
                             f"{proc.stderr[-2000:]}")
        r = json.loads(out.read_text())
    return {"robots": robots, "density": density, "steps": steps,
            "steps_per_s": r["steps_per_s"], "wall_per_step_s": 1.0 / r["steps_per_s"],
            "agent_cpu_per_step_s": r["agent_cpu_s"] / steps,
            "deliveries_per_step": r["deliveries"] / steps, "rounds": r["coordination_rounds"],
            "triggers": r["triggers"], "peak_pss_bytes": r["peak_pss_bytes"],
            "live_after_s": r["live_after_s"], "equals_sim": r["equals_sim"]}


def plot(points: list[dict], fits: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key, title in ((axes[0], "wall_per_step_s", "wall seconds per step"),
                           (axes[1], "agent_cpu_per_step_s", "agent CPU seconds per step")):
        for density, marker in zip(DENSITIES, "os"):
            pts = [p for p in points if p["density"] == density]
            ns = [p["robots"] for p in pts]
            label = density
            if key == "wall_per_step_s":
                label += f" (N^{fits[density]['exponent']:.2f})"
            ax.loglog(ns, [p[key] for p in pts], marker=marker, label=label)
        sizes = sorted({p["robots"] for p in points})
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.yaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        # label the minor ticks at 2 and 5 of each decade only: all of them overlap
        ax.yaxis.set_minor_formatter(matplotlib.ticker.FuncFormatter(
            lambda v, _: f"{v:g}" if v > 0 and round(v / 10 ** math.floor(math.log10(v)))
            in (2, 5) else ""))
        ax.set_xlabel("robots N")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle("swarm up, lockstep: the cost of a step against the team's size")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", default="40,80,120,170")
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("-o", "--output", default="docs/results/scaling.json")
    args = ap.parse_args()
    sizes = [int(n) for n in args.robots.split(",")]
    points = []
    for density in DENSITIES:
        for n in sizes:
            p = run_one(n, density, args.steps)
            print(f"{density:8s} N={n:4d}: {p['steps_per_s']:.2f} steps/s, "
                  f"{p['agent_cpu_per_step_s']:.2f} agent CPU s a step, "
                  f"{p['deliveries_per_step']:.0f} deliveries a step, "
                  f"equals sim {p['equals_sim']}", flush=True)
            points.append(p)
    fits = {}
    for density in DENSITIES:
        pts = [p for p in points if p["density"] == density]
        a, b = fit([p["robots"] for p in pts], [p["wall_per_step_s"] for p in pts])
        _, bc = fit([p["robots"] for p in pts], [p["agent_cpu_per_step_s"] for p in pts])
        fits[density] = {"exponent": b, "a": a, "cpu_exponent": bc}
        print(f"{density}: wall per step ~ N^{b:.2f}, agent CPU per step ~ N^{bc:.2f}")
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"machine": machine(), "command": "python benchmarks/"
                               "bench_scaling.py " + " ".join(sys.argv[1:]),
                               "points": points, "fits": fits}, indent=1) + "\n")
    plot(points, fits, out.with_suffix(".png"))
    print(f"wrote {out} and {out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

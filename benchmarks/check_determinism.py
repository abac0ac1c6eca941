"""Does a seeded episode give the same figures on every processor this machine can emulate?

    .venv/bin/python benchmarks/check_determinism.py [--algos ks2,nac,greedy_ne]
        [--seeds 0,1,2] [--steps 200] [--settings native,sse4+sandybridge,prescott]
        [--jobs 2] [--out docs/results/determinism.json]

Runs `swarm sim --algo A --seeds S --steps N --json` for each algorithm and seed under each
emulated processor (`swarm.bench.processors.EMULATED`: numpy's dispatch level and
OpenBLAS's core type, set in the child's environment only), and under `aarch64`: Debian's
arm64 Python under qemu-user with the core install of aarch64 wheels (`swarm.bench.aarch64`,
about 7 times slower), and compares each episode's
figures, wall times left out, with the native run's byte for byte. Prints one row per
(algorithm, seed) and writes every run's figures; exits 1 if any differ. It is the long
form of tests/integration/test_determinism.py (docs/determinism.md).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from swarm.bench.aarch64 import Aarch64, default_cache, prepare
from swarm.bench.harness import machine
from swarm.bench.processors import EMULATED, episode_figures

ROOT = Path(__file__).resolve().parents[1]
AARCH64 = "aarch64"


def run(algo: str, seed: int, steps: int, setting: str,
        arm: Aarch64 | None = None) -> dict[str, Any]:
    args = ["-m", "swarm", "sim", "--algo", algo, "--seeds", str(seed), "--steps", str(steps),
            "--json"]
    if setting == AARCH64:
        assert arm is not None
        # outside the checkout, so that it imports the core install only
        cmd, env, cwd = [*arm.python(), *args], arm.env(), arm.site
    else:
        cmd, env, cwd = [sys.executable, *args], {**os.environ, **EMULATED[setting]}, ROOT
    t0 = time.perf_counter()
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False, cwd=cwd)
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} under {setting} failed: {out.stderr.strip()[-400:]}")
    episode = json.loads(out.stdout)["episodes"][0]
    return {"algo": algo, "seed": seed, "setting": setting, "wall_s": time.perf_counter() - t0,
            "figures": episode_figures(episode)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--algos", default="ks2,nac,greedy_ne")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--settings", default="native,sse4+sandybridge,avx2,prescott,aarch64",
                    help=f"comma-separated, of {', '.join([*EMULATED, AARCH64])}")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "docs/results/determinism.json"))
    args = ap.parse_args(argv)
    algos, settings = args.algos.split(","), args.settings.split(",")
    seeds = [int(s) for s in args.seeds.split(",")]
    unknown = [s for s in settings if s not in EMULATED and s != AARCH64]
    if unknown:
        ap.error(f"unknown setting {unknown[0]!r} (one of {', '.join([*EMULATED, AARCH64])})")
    arm = prepare(default_cache()) if AARCH64 in settings else None
    jobs = [(a, s, args.steps, e) for a in algos for s in seeds for e in settings]
    jobs.sort(key=lambda j: j[3] != AARCH64)  # the slow ones first, so both workers end together
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        runs = list(pool.map(lambda j: run(j[0], j[1], j[2], j[3], arm), jobs))
    same = True
    print(f"{'algo':<10} {'seed':>4} {'captures':>8} {'utility':>20}  settings that match")
    for a in algos:
        for s in seeds:
            rows = {r["setting"]: r["figures"] for r in runs if r["algo"] == a and r["seed"] == s}
            ref = rows[settings[0]]
            match = [e for e in settings if rows[e] == ref]
            same &= len(match) == len(settings)
            print(f"{a:<10} {s:>4} {ref['captures']:>8} {ref['utility']!r:>20}  "
                  f"{len(match)}/{len(settings)}" + ("" if len(match) == len(settings)
                                                     else f" (differ: {sorted(set(settings) - set(match))})"))
    described = {e: EMULATED[e] if e != AARCH64 else
                 {"interpreter": "Debian bookworm's python3.11:arm64 under qemu-user",
                  "core_install": list(arm.packages) if arm else []} for e in settings}
    data = {"kind": "determinism", "machine": machine(), "command": " ".join(sys.argv),
            "steps": args.steps, "settings": described,
            "identical": same, "wall_s": time.perf_counter() - t0, "runs": runs}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(data, indent=1) + "\n")
    print(f"{'identical' if same else 'DIFFERENT'} across {', '.join(settings)}; wrote {args.out}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())

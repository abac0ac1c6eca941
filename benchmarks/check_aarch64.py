"""Does an aarch64 onboard computer give this machine's answers? CI's aarch64 stage.

    .venv/bin/python benchmarks/check_aarch64.py [--cache DIR] [--out results/aarch64.json]
        [--jobs 2]

Builds, or finds in the cache, Debian's arm64 Python under qemu-user with the core install
of aarch64 wheels (`swarm.bench.aarch64`), then runs each check there and natively and
compares the figures byte for byte, wall times left out:

- `swarm sim --json`: short episodes of ks2, nac and greedy_ne;
- `swarm snapshot` (the problem file, byte for byte), then `swarm solve --json` of that
  file with ks2 and nac;
- a lockstep run of 40 robots over Zenoh with every second agent on aarch64
  (`examples/by_hand.py --mixed aarch64`), against `swarm sim` natively.

Every aarch64 process starts outside the checkout, so it imports the core install only.
Prints one line per check; writes every figure to `--out`. Exits 0 when every check
matches, 1 when one differs or fails, and 77 (skipped, never passed) when this machine
cannot run aarch64 code, saying what it lacks.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from swarm.bench.aarch64 import Aarch64, Unavailable, default_cache, prepare
from swarm.bench.harness import machine
from swarm.bench.processors import without_clocks
from swarm.errors import SwarmError

ROOT = Path(__file__).resolve().parents[1]
SKIPPED = 77
# (algorithm, seed, steps): short episodes that coordinate, capture and send messages
EPISODES = (("ks2", 0, 12), ("nac", 3, 15), ("greedy_ne", 3, 15))
# the snapshot's episode driven by GreedyNE up to its step, the cheapest driver: the file and
# the solves on it are what is checked
SNAPSHOT = ("--seed", "2", "--step", "20", "--algo", "greedy_ne")
SOLVERS = ("ks2", "nac")
MIXED = {"robots": 40, "steps": 30, "seed": 3}  # its algorithm: the world server's default


class Sides:
    """`swarm` commands run natively (the venv, in the checkout) and on aarch64 (qemu, the
    core install, in a folder of its own)."""

    def __init__(self, arm: Aarch64, work: Path) -> None:
        self.arm, self.work = arm, work
        self.native_env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}

    def swarm(self, side: str, *args: str, timeout: float = 170.0) -> str:
        if side == "native":
            argv, env, cwd = [sys.executable, "-m", "swarm", *args], self.native_env, ROOT
        else:
            argv, env, cwd = [*self.arm.python(), "-m", "swarm", *args], self.arm.env(), self.work
        try:
            out = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True,
                                 timeout=timeout, check=False)
        except subprocess.TimeoutExpired:
            raise SwarmError(f"swarm {' '.join(args)} on {side}: no answer in {timeout:g} s") from None
        if out.returncode != 0:
            raise SwarmError(f"swarm {' '.join(args)} on {side} exited {out.returncode}: "
                             f"{out.stderr.strip()[-600:]}")
        return out.stdout


def check_episode(sides: Sides, algo: str, seed: int, steps: int) -> dict[str, Any]:
    args = ("sim", "--algo", algo, "--seeds", str(seed), "--steps", str(steps), "--json")
    got = {side: without_clocks(json.loads(sides.swarm(side, *args))["episodes"][0])
           for side in ("native", "aarch64")}
    return {"check": f"swarm sim --algo {algo} --seeds {seed} --steps {steps}",
            "same": got["native"] == got["aarch64"], **got}


def check_snapshot_and_solve(sides: Sides) -> dict[str, Any]:
    files = {}
    for side in ("native", "aarch64"):
        files[side] = sides.work / f"snapshot-{side}.json"
        sides.swarm(side, "snapshot", *SNAPSHOT, "-o", str(files[side]))
    same_file = files["native"].read_bytes() == files["aarch64"].read_bytes()
    answers: dict[str, Any] = {}
    for algo in SOLVERS:
        args = ("solve", str(files["native"]), "--algo", algo, "--rounds", "10", "--json")
        answers[algo] = {side: without_clocks(json.loads(sides.swarm(side, *args)))
                         for side in ("native", "aarch64")}
    same = same_file and all(a["native"] == a["aarch64"] for a in answers.values())
    return {"check": f"swarm snapshot {' '.join(SNAPSHOT)}, then swarm solve "
                     f"--algo {'|'.join(SOLVERS)} --rounds 10",
            "same": same, "same_file": same_file, "solve": answers}


def check_mixed(sides: Sides, cache: Path) -> dict[str, Any]:
    """The lockstep run with the odd agents on aarch64, against `swarm sim` natively."""
    n, steps, seed = MIXED["robots"], MIXED["steps"], MIXED["seed"]
    logs = sides.work / "mixed"
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples/by_hand.py"), "-n", str(n), "-t", str(steps),
         "-s", str(seed), "--mixed", "aarch64", "--deadline", "60", "--log-dir", str(logs),
         "--timeout", "160"],
        env={**os.environ, "SWARM_AARCH64_CACHE": str(cache)}, cwd=ROOT,
        capture_output=True, text=True, timeout=175, check=False)
    if out.returncode != 0:
        raise SwarmError(f"the mixed run failed (exit {out.returncode}): {out.stdout[-800:]}")
    got = json.loads((logs / "summary.json").read_text())["episode"]
    sim = json.loads(sides.swarm("native", "sim", "--algo", got["algo"], "--robots", str(n),
                                 "--seeds", str(seed), "--steps", str(steps), "--json"))
    want = without_clocks(sim["episodes"][0])
    arm_agents = sorted(int(p.stem.split("-")[1]) for p in logs.glob("agent-*.log")
                        if int(p.stem.split("-")[1]) % 2 == 1)
    seen = {k: got.get(k) for k in want}
    return {"check": f"lockstep run of {n} robots, {steps} steps, seed {seed}, agents "
                     f"{arm_agents[0]}, {arm_agents[1]}, ... {arm_agents[-1]} "
                     f"({len(arm_agents)}) on aarch64, against swarm sim",
            "same": seen == want, "aarch64_agents": arm_agents, "native": want,
            "mixed": seen}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cache", default=None,
                    help="where the interpreter and wheels are kept (default: "
                         "$SWARM_AARCH64_CACHE, else ~/.cache/swarm/aarch64)")
    ap.add_argument("--out", default=str(ROOT / "results/aarch64.json"))
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    cache = Path(args.cache) if args.cache else default_cache()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="swarm-aarch64-") as tmp:
        work = Path(tmp)
        log: list[str] = []
        try:
            arm = prepare(cache, log)
        except Unavailable as e:
            print(f"aarch64 check SKIPPED (not passed): {e}")
            return SKIPPED
        prepared_s = time.perf_counter() - t0
        for line in log:
            print(f"aarch64: {line}")
        print(f"aarch64: ready in {prepared_s:.1f} s", flush=True)
        sides = Sides(arm, work)
        # the longest first, so that the two workers end together
        jobs: list[Callable[[], dict[str, Any]]] = [
            lambda: check_snapshot_and_solve(sides),
            *(lambda e=e: check_episode(sides, *e) for e in EPISODES)]
        results: list[dict[str, Any]] = []
        failed: list[str] = []

        def record(job: Callable[[], dict[str, Any]]) -> None:
            t = time.perf_counter()
            try:
                r = job()
            except SwarmError as e:
                failed.append(str(e))
                print(f"FAILED  {e}", flush=True)
                return
            r["wall_s"] = time.perf_counter() - t
            results.append(r)
            print(f"{'same   ' if r['same'] else 'DIFFER '} {r['check']} ({r['wall_s']:.0f} s)",
                  flush=True)

        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            list(pool.map(record, jobs))
        record(lambda: check_mixed(sides, cache))  # many processes: alone
    ok = not failed and all(r["same"] for r in results)
    data = {"kind": "aarch64", "machine": machine(quick=True), "command": " ".join(sys.argv),
            "interpreter": arm.python()[-1], "core_install": list(arm.packages),
            "prepared_s": prepared_s, "identical": ok, "failed": failed,
            "wall_s": time.perf_counter() - t0, "checks": results}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(data, indent=1) + "\n")
    print(f"aarch64: {'every check gives the native answer' if ok else 'MISMATCH or FAILURE'} "
          f"({len(results)} checks, {data['wall_s']:.0f} s); wrote {args.out}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

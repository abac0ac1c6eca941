"""Solve a coalition-problem file from Python with several algorithms and compare them.

Shows: `swarm.load_problem` (a "coalition-problem/1" JSON file, docs/ks_coal.md),
`swarm.solve` with an algorithm by name (`swarm.ALGORITHMS`), the `SolveResult` figures
(utility rho, messages, rounds, converged, the assignment robot id -> task id), and
`swarm.is_kss`, the independent check that KS-COAL's answer is K-serial stable.

Run it on the shipped three-robot problem, or on a file of your own:

    .venv/bin/python examples/solve_problem.py
    .venv/bin/python examples/solve_problem.py examples/problems/three_robots.json -a ks2,exact
    .venv/bin/swarm snapshot --scenario default --seed 1 --step 30 -o snap.json
    .venv/bin/python examples/solve_problem.py snap.json -a ks2,greedy_ne,fast_max_sum

(`exact` refuses problems with too many assignments to enumerate; the K-serial stability
check is exponential in k, so keep `-k` small on big problems, or skip it with `-k 0`.)
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import swarm

HERE = Path(__file__).resolve().parent
DEFAULT_PROBLEM = HERE / "problems" / "three_robots.json"
DEFAULT_ALGOS = "ks2,greedy_ne,fast_max_sum,exact"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description="solve a coalition-problem file with several "
                                            "algorithms")
    p.add_argument("path", nargs="?", default=str(DEFAULT_PROBLEM),
                   help="a coalition-problem/1 JSON file (default: %(default)s)")
    p.add_argument("-a", "--algos", default=DEFAULT_ALGOS,
                   help=f"comma-separated algorithms, of: {', '.join(swarm.ALGORITHMS)} "
                        f"(default: %(default)s)")
    p.add_argument("-r", "--rounds", type=int, default=100,
                   help="communication rounds at most (default: %(default)s)")
    p.add_argument("-s", "--seed", type=int, default=0, help="seed (default: %(default)s)")
    p.add_argument("-k", type=int, default=2,
                   help="check that the ks2 answer is k-serial stable for this k "
                        "(0: skip the check; default: %(default)s)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    unknown = [a for a in algos if a not in swarm.ALGORITHMS]
    if unknown:
        print(f"error: unknown algorithm {unknown[0]!r} (known: {', '.join(swarm.ALGORITHMS)})")
        return 2
    try:
        problem = swarm.load_problem(args.path)
    except swarm.SwarmError as e:  # a bad file: the message names the field
        print(f"error: {args.path}: {e}")
        return 2
    print(f"problem {args.path}: {problem.n_robots} robots, {problem.n_tasks} tasks, "
          f"{'complete' if problem.complete else f'{len(problem.edges())}-edge'} "
          f"communication graph")
    print(f"{'algo':<14}{'utility':>9}{'messages':>10}{'rounds':>8}  converged  assignment")
    results: dict[str, swarm.SolveResult] = {}
    for algo in algos:
        try:
            res = swarm.solve(problem, algo, rounds=args.rounds, seed=args.seed)
        except swarm.SwarmError as e:  # e.g. exact on a problem too big to enumerate
            print(f"{algo:<14}refused: {e}")
            continue
        results[algo] = res
        tasks = problem.assignment_to_ids(res.assignment)  # robot id -> task id (-1 idle)
        shown = " ".join(f"{r}->{t}" for r, t in list(tasks.items())[:8])
        more = " ..." if len(tasks) > 8 else ""
        print(f"{algo:<14}{res.utility:>9.4f}{res.messages:>10}{res.rounds:>8}  "
              f"{'yes' if res.converged else 'no':<9}  {shown}{more}")

    if args.k > 0 and "ks2" in results:
        ks = np.full(problem.n_robots, args.k, dtype=np.int64)  # every robot's chain budget
        stable = swarm.is_kss(problem, results["ks2"].assignment, ks)
        print(f"ks2 result is {args.k}-serial stable: {'yes' if stable else 'NO'}")
        if not stable:
            return 1
    if "exact" in results and "ks2" in results:
        gap = results["exact"].utility - results["ks2"].utility
        print(f"optimum - ks2 utility: {gap:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""`swarm solve`, `swarm check`, `swarm scenarios`: commands on problem and scenario files."""
from __future__ import annotations

import argparse
import json
from collections import Counter
from typing import Any

import numpy as np

from swarm.coalition.algorithms import algorithm_help, names, solve
from swarm.commands import add_parser
from swarm.commands.common import MODEL_HELP, POLICY_HELP, nonneg, positive
from swarm.config import load_scenario, scenario_names
from swarm.errors import SwarmError
from swarm.model.problem import IDLE, CoalitionProblem
from swarm.model.team import TeamUtility
from swarm.tasks import load_problem


def register(sub: Any) -> dict[str, Any]:
    p = add_parser(sub, "solve")
    p.add_argument("file", help="a coalition-problem/1 JSON file (docs/architecture.md)")
    p.add_argument("--algo", choices=names(), default="ks", metavar="ALGO",
                   help=f"the coalition algorithm (default ks). {algorithm_help()}")
    p.add_argument("--k", type=positive, default=None, help="chain budget for every robot")
    p.add_argument("--rounds", type=positive, default=200, help="communication rounds at most")
    p.add_argument("--seed", type=nonneg, default=0,
                   help="seeds what the algorithm draws (Random-K's k_i, tie-breaks)")
    p.add_argument("--per-round", "--budget", dest="budget", metavar="B", type=nonneg,
                   default=0,
                   help="KS-COAL: received chains a robot extends per round, first in first "
                        "out (0 = all)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--model", default=None, help=MODEL_HELP)
    p.add_argument("--policy", default=None, help=POLICY_HELP)
    c = add_parser(sub, "check")
    c.add_argument("file", help="a coalition-problem/1 JSON file")
    s = add_parser(sub, "scenarios")
    s.add_argument("--json", action="store_true", help="one JSON object instead of text")
    return {"solve": cmd_solve, "check": cmd_check, "scenarios": cmd_scenarios}


def cmd_solve(args: argparse.Namespace) -> int:
    problem = load_problem(args.file)
    res = solve(problem, args.algo, k=args.k, rounds=args.rounds, seed=args.seed,
                budget=args.budget, model=args.model, policy=args.policy)
    out = res.to_json(problem)
    if args.json:
        print(json.dumps(out))
        return 0
    n_idle = int((res.assignment == IDLE).sum())
    print(f"{args.algo}: utility {res.utility:.6g} executed, {res.best_held:.6g} best held  "
          f"rounds {res.rounds}  converged {res.converged}  consensus {res.consensus}")
    print(f"  messages {res.messages}  packets {res.packets}  wall {res.wall_s:.3f} s")
    print(f"  {problem.n_robots} robots: {problem.n_robots - n_idle} assigned, {n_idle} idle")
    for line in assignment_lines(problem, res.assignment):
        print("  " + line)
    return 0


def assignment_lines(problem: CoalitionProblem, assign: np.ndarray) -> list[str]:
    """The answer, one line per coalition: `task 10 (capture_time): robots 1, 4` (robot and
    task ids as in the file), then the idle robots."""
    team = TeamUtility(problem)
    by_task: dict[int, list[int]] = {}
    for i, j in enumerate(assign.tolist()):
        by_task.setdefault(int(j), []).append(problem.robots[i].id)
    lines = []
    for j, t in enumerate(problem.tasks):
        if j in by_task:
            members = tuple(int(i) for i in np.flatnonzero(assign == j))
            lines.append(f"task {t.id} ({t.kind}, f = {team.f(j, members):.4g}): robots "
                         + ", ".join(str(r) for r in by_task[j]))
    if IDLE in by_task:
        lines.append("idle: robots " + ", ".join(str(r) for r in by_task[IDLE]))
    return lines


def summary(problem: CoalitionProblem) -> list[str]:
    team = TeamUtility(problem)
    teams = Counter(r.team or "-" for r in problem.robots)
    kinds = Counter(t.kind for t in problem.tasks)
    degrees = [len(n) for n in problem.neighbours]
    caps = [len(r.tasks) for r in problem.robots]
    n_init = int((problem.initial != IDLE).sum())
    lines = [
        f"robots      {problem.n_robots}" + (
            f"  ({', '.join(f'{k} {v}' for k, v in sorted(teams.items()))})" if teams else ""),
        f"tasks       {problem.n_tasks}  ({', '.join(f'{k} {v}' for k, v in sorted(kinds.items()))})",
        f"capable     {min(caps, default=0)}..{max(caps, default=0)} tasks per robot",
        "comm        " + ("complete graph" if problem.complete else
                          f"{len(problem.edges())} edges") +
        f", degree {min(degrees, default=0)}..{max(degrees, default=0)}",
        f"initial     {n_init} robots assigned, utility rho = {team.rho(problem.initial):.6g}",
    ]
    if problem.meta:
        lines.append("meta        " + ", ".join(f"{k}={v}" for k, v in problem.meta.items()))
    return lines


def cmd_check(args: argparse.Namespace) -> int:
    problem = load_problem(args.file)
    print(f"{args.file}: valid coalition-problem/1")
    for line in summary(problem):
        print("  " + line)
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    rows: list[dict[str, Any]] = []
    for name in scenario_names():
        try:
            cfg = load_scenario(name)
        except SwarmError as e:
            rows.append({"name": name, "error": str(e)})
            continue
        rows.append({"name": name, "swat": cfg.swat.count, "scout": cfg.scout.count,
                     "target": cfg.target.count, "steps": cfg.world.steps,
                     "description": cfg.description})
    if args.json:
        print(json.dumps(rows))
        return 0
    for r in rows:
        if "error" in r:
            print(f"{r['name']:<10} error: {r['error']}")
        else:
            print(f"{r['name']:<10} SWAT {r['swat']:>4}  SCOUT {r['scout']:>3}  "
                  f"TARGET {r['target']:>4}  steps {r['steps']}  {r['description']}")
    return 0

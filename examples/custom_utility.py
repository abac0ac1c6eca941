"""Define a utility kind of your own and solve a problem that uses it.

Shows: a task utility f(C) as a frozen dataclass (`kind`, `value(members)`, `to_json`),
the parser that reads it from a problem file, registered with
`@swarm.register_utility("best_skill")`, the field readers of swarm/model/validate.py that
refuse a bad spec with an error naming the field, and a problem built as a JSON dict in
code, parsed, solved with ks2 and exact, and written back to a file with
`swarm.save_problem` (the new kind round-trips through `to_json`). Only a program that
has registered the kind can read such a file back: `swarm check` refuses it.

The new kind, "best_skill": f(C) = value * max_{i in C} skill_i, zero for the empty
coalition; a robot missing from `skill` has 0. Only the best member counts, so a
second robot on the task adds nothing: it had better work elsewhere.

    .venv/bin/python examples/custom_utility.py
    .venv/bin/python examples/custom_utility.py -n 6 -s 4 -o /tmp/best_skill.json
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

import swarm
from swarm.errors import ProblemError
from swarm.model.problem import problem_from_json
from swarm.model.validate import as_float, need, reject_unknown


@dataclass(frozen=True, eq=False)  # eq=False: a dataclass holding an array cannot compare
class BestSkill:
    """f(C) = value * max_{i in C} skill_i (members: robot *indices* of the problem)."""

    kind: ClassVar[str] = "best_skill"
    v: float
    skill: np.ndarray  # (N,) one entry per robot index, in [0, 1]

    def value(self, members: np.ndarray) -> float:
        if len(members) == 0:
            return 0.0  # f(empty) = 0: every utility must hold this
        return self.v * float(self.skill[members].max())

    def to_json(self, robots: swarm.RobotTable) -> dict[str, Any]:
        """The file form: robot ids (not indices) as keys, as the parser reads it."""
        skill = {str(int(robots.ids[i])): float(s) for i, s in enumerate(self.skill) if s}
        return {"kind": self.kind, "value": self.v, "skill": skill}


@swarm.register_utility(BestSkill.kind)
def parse_best_skill(spec: dict[str, Any], robots: swarm.RobotTable,
                     where: str) -> swarm.Utility:
    """Read {"kind": "best_skill", "value": v, "skill": {"<robot id>": s, ...}}.

    `where` is the spec's place in the file ("tasks[2].utility"): every error names it."""
    reject_unknown(spec, {"kind", "value", "skill"}, where)
    v = as_float(need(spec, "value", where), f"{where}.value", minimum=0.0)
    skill = np.zeros(len(robots.ids))
    # indices_for maps the robot-id keys to robot indices, refusing unknown ids
    for i, s in robots.indices_for(need(spec, "skill", where), f"{where}.skill").items():
        f = as_float(s, f"{where}.skill.{int(robots.ids[i])}", minimum=0.0)
        if f > 1.0:
            raise ProblemError(f"{where}.skill.{int(robots.ids[i])}", f"must be <= 1, got {f}")
        skill[i] = f
    return BestSkill(v, skill)


def make_problem(n: int, seed: int) -> dict[str, Any]:
    """n robots (ids 1..n), n // 2 + 1 best_skill tasks and one size_table task, every
    robot capable of every task, a complete communication graph."""
    rng = np.random.default_rng(seed)
    skill_tasks = n // 2 + 1
    tasks: list[dict[str, Any]] = []
    for m in range(skill_tasks):
        skills = {str(r): round(float(rng.uniform(0.1, 1.0)), 2) for r in range(1, n + 1)}
        tasks.append({"id": 100 + m,
                      "utility": {"kind": "best_skill", "value": 1.0, "skill": skills}})
    tasks.append({"id": 200, "utility": {"kind": "size_table", "table": [0.0, 0.3, 0.5]}})
    ids = [t["id"] for t in tasks]
    robots = [{"id": r, "tasks": ids} for r in range(1, n + 1)]
    return {"format": "coalition-problem/1", "robots": robots, "tasks": tasks,
            "meta": {"made_by": "examples/custom_utility.py", "seed": seed}}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="a utility kind of your own, solved")
    p.add_argument("-n", "--robots", type=int, default=5,
                   help="robots in the problem (exact enumerates all assignments: keep it "
                        "small; default: %(default)s)")
    p.add_argument("-s", "--seed", type=int, default=1, help="draws the skills (default: 1)")
    p.add_argument("-o", "--output", default=None,
                   help="also write the problem (with the ks2 answer as `initial`) here")
    args = p.parse_args(argv)
    if args.robots < 1:
        print("error: --robots must be >= 1")
        return 2

    problem = problem_from_json(make_problem(args.robots, args.seed))
    kinds = sorted({t.kind for t in problem.tasks})
    print(f"problem: {problem.n_robots} robots, {problem.n_tasks} tasks of kinds "
          f"{', '.join(kinds)}")
    print(f"{'algo':<8}{'utility':>9}{'messages':>10}{'rounds':>8}  assignment (robot->task)")
    results = {}
    for algo in ("ks2", "exact"):
        try:
            res = swarm.solve(problem, algo, seed=args.seed)
        except swarm.SwarmError as e:
            print(f"{algo:<8}refused: {e}")  # exact enumerates every assignment
            continue
        results[algo] = res
        tasks = problem.assignment_to_ids(res.assignment)
        shown = " ".join(f"{r}->{t}" for r, t in tasks.items())
        print(f"{algo:<8}{res.utility:>9.4f}{res.messages:>10}{res.rounds:>8}  {shown}")
    if "exact" in results and results["exact"].utility > 0:
        print(f"ks2 reaches {results['ks2'].utility / results['exact'].utility:.1%} "
              f"of the optimum")
    if args.output:
        swarm.save_problem(problem, args.output, results["ks2"].assignment)
        print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""One answer on every processor: the emulated processors, and the reference episode that
lets `swarm bench merge` join tables measured on different machines (docs/determinism.md).

An x86 machine can stand in for an older one by holding numpy's kernels to a lower dispatch
level and OpenBLAS to an older core type, per process (`EMULATED`, set in a child's
environment, never in the test suite's own). `reference_episode()` runs a short seeded
episode in process; two machines that give the same figures run the same numerics, so
their episodes, and so their tables, are comparable.
"""
from __future__ import annotations

import hashlib
import json
from typing import Any

# name -> environment of a child process; "native" is this machine as it is
EMULATED: dict[str, dict[str, str]] = {
    "native": {},
    "sse4+sandybridge": {"NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
                         "OPENBLAS_CORETYPE": "Sandybridge"},
    "avx2": {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"},
    "prescott": {"OPENBLAS_CORETYPE": "Prescott"},
}

# the episode fields a clock measures: they differ from run to run
CLOCKED = ("coord_wall_s", "wall_s", "inference_s")

# one short episode per algorithm whose numbers the tables report: KS-COAL (ks2), the
# network (nac: a new model or feature code changes it) and the baseline (greedy_ne), so
# a table whose method's reference differs from the code's is of other code
REFERENCE: dict[str, Any] = {"scenario": "default", "algos": ["ks2", "nac", "greedy_ne"],
                             "seed": 0, "steps": 12}
# what a `--quick` run (the test suite's size) carries instead: the same episode on the
# scene scaled to 24 robots, a few hundred milliseconds; its digest differs from the full
# one, so a quick run never merges with a full-size one
QUICK_REFERENCE: dict[str, Any] = {**REFERENCE, "robots": 24}


def episode_figures(episode: dict[str, Any]) -> dict[str, Any]:
    """An episode's JSON without the fields a clock measures."""
    return {k: v for k, v in episode.items() if k not in CLOCKED}


def without_clocks(obj: Any) -> Any:
    """A command's JSON output without the fields a clock measures, at any depth."""
    if isinstance(obj, dict):
        return {k: without_clocks(v) for k, v in obj.items()
                if k not in CLOCKED and not k.endswith("wall_s")}
    if isinstance(obj, list):
        return [without_clocks(v) for v in obj]
    return obj


def digest(figures: object) -> str:
    """16 hex digits of figures (JSON, keys sorted): two machines that print the same digest
    computed the same figures."""
    return hashlib.sha256(json.dumps(figures, sort_keys=True).encode()).hexdigest()[:16]


def reference_episode(quick: bool = False) -> dict[str, Any]:
    """The figures of the REFERENCE episodes (seconds; QUICK_REFERENCE's with `quick`): per
    algorithm its figures and a 16-hex digest of them (`digests`), and one digest of all
    (`digest`: two runs are comparable when it agrees)."""
    from swarm.config import load_scenario
    from swarm.episode import run_episode

    r = QUICK_REFERENCE if quick else REFERENCE
    cfg = load_scenario(r["scenario"])
    if "robots" in r:
        cfg = cfg.scaled(r["robots"])
    figures = {a: episode_figures(run_episode(cfg, a, r["seed"], r["steps"]).as_dict())
               for a in r["algos"]}
    return {**r, "figures": figures, "digests": {a: digest(f) for a, f in figures.items()},
            "digest": digest(figures)}


def stale_methods(reference: dict[str, Any], now: dict[str, Any]) -> list[str] | None:
    """The algorithms whose reference episode in `reference` (a results file's) differs from
    `now` (this code's, of the same size); None when `reference` is of an older kind (one
    episode, or none), whose figures cannot be told apart by method."""
    digests = reference.get("digests") if isinstance(reference, dict) else None
    if not isinstance(digests, dict):
        return None
    return [a for a in now["digests"] if digests.get(a) != now["digests"][a]]


__all__ = ["CLOCKED", "EMULATED", "QUICK_REFERENCE", "REFERENCE", "digest", "episode_figures",
           "reference_episode", "stale_methods", "without_clocks"]

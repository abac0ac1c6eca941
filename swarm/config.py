"""Scenario configuration: frozen dataclasses loaded from TOML (docs/world.md, docs/conventions.md).

Unknown keys and ill-typed values are refused with the key's dotted name. Scenarios ship
as TOML files in `swarm/scenarios/`; `--scenario` takes such a name or a path.
"""
from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, get_type_hints

from swarm.errors import ConfigError

SCENARIO_DIR = Path(__file__).parent / "scenarios"


@dataclass(frozen=True)
class WorldCfg:
    size: float = 100.0  # side of the square workspace, metres
    regions: int = 3  # regions per side for exploration (3 x 3)
    cell: float = 5.0  # coverage-map cell side, metres
    dt: float = 1.0  # one time step, seconds
    physics_hz: int = 10  # integration steps per time step
    steps: int = 200  # steps per episode


@dataclass(frozen=True)
class TeamCfg:
    count: int
    speed: float  # reference linear speed, m/s
    sensing: float  # sensing radius, metres
    turn_rate: float = 2.0  # max angular speed, rad/s
    comm_range: float = 0.0  # radio range in metres; 0 = team-wide


@dataclass(frozen=True)
class RangesCfg:
    capture: float = 3.0  # a SWAT captures a TARGET within this distance, metres
    take: float = 2.0  # a TARGET takes a resource within this distance, metres
    threat: float = 7.5  # a TARGET evades only SWATs within this distance that chase it, metres


@dataclass(frozen=True)
class ResourcesCfg:
    period: float = 5.0  # seconds between two resources
    clusters: int = 3
    std: float = 0.75  # per-axis standard deviation of a cluster, metres
    margin: float = 15.0  # cluster means lie this far from the border, metres


BETWEEN = ("anytime", "hold")  # `CoordinationCfg.between`


@dataclass(frozen=True)
class CoordinationCfg:
    period: int = 5  # steps between two coordination triggers (also on each capture)
    rounds: int = 20  # communication rounds per trigger
    chains_per_round: int = 0  # KS-COAL chains a robot extends per round (0 = all); see ks_coal
    # realtime clock: what a robot executes while a trigger's rounds run: "anytime" (its best
    # so far, after every round) or "hold" (what it executed, until its rounds settle)
    between: str = "anytime"


@dataclass(frozen=True)
class TasksCfg:
    max_explore: int = 3  # regions in a SCOUT's capable set (nearest first)
    max_capture: int = 3  # known targets in a SWAT's capable set (nearest first)
    max_defend: int = 2  # estimated clusters in a SWAT's capable set (nearest first)
    capture_reach: float = 40.0  # a SWAT considers targets within this distance, metres
    defend_reach: float = 60.0  # a SWAT considers clusters within this distance, metres
    stale: float = 30.0  # a coverage cell is uncertain once unseen this long, seconds
    horizon: float = 20.0  # travel-time discount horizon, seconds
    # the capture utility: "time" (the time to capture, docs/tasks.md) or "safe_region"
    capture_utility: str = "time"


@dataclass(frozen=True)
class ScenarioCfg:
    name: str
    swat: TeamCfg
    scout: TeamCfg
    target: TeamCfg
    description: str = ""
    world: WorldCfg = field(default_factory=WorldCfg)
    ranges: RangesCfg = field(default_factory=RangesCfg)
    resources: ResourcesCfg = field(default_factory=ResourcesCfg)
    coordination: CoordinationCfg = field(default_factory=CoordinationCfg)
    tasks: TasksCfg = field(default_factory=TasksCfg)

    def with_counts(self, swat: int, scout: int, target: int) -> ScenarioCfg:
        return dataclasses.replace(
            self, swat=dataclasses.replace(self.swat, count=swat),
            scout=dataclasses.replace(self.scout, count=scout),
            target=dataclasses.replace(self.target, count=target))

    def scaled(self, robots: int, density: str = "fixed") -> ScenarioCfg:
        """The same team mix with `robots` SWAT + SCOUT + TARGET in total (each >= 1).

        `density` "fixed" keeps the territory; "constant" scales its area with the team
        (side and cluster margin by sqrt(robots / total)), and with it what lives in it:
        the resource clusters (count) and their arrival rate, and the exploration regions
        (per side), so that robots, targets, tasks and resources per square metre stay
        as they are."""
        if density not in DENSITIES:
            raise ConfigError(f"density must be one of {', '.join(DENSITIES)}, got {density!r}")
        total = self.swat.count + self.scout.count + self.target.count
        scout = max(1, round(robots * self.scout.count / total))
        target = max(1, round(robots * self.target.count / total))
        swat = robots - scout - target
        if swat < 1:
            raise ConfigError(f"--robots {robots}: too few robots for three teams (need >= 3)")
        cfg = self.with_counts(swat, scout, target)
        if density == "fixed":
            return cfg
        ratio = robots / total
        side = math.sqrt(ratio)
        w, res = cfg.world, cfg.resources
        return dataclasses.replace(
            cfg, world=dataclasses.replace(w, size=w.size * side,
                                           regions=max(1, round(w.regions * side))),
            resources=dataclasses.replace(res, clusters=max(1, round(res.clusters * ratio)),
                                          period=res.period / ratio,
                                          margin=res.margin * side))


DENSITIES = ("fixed", "constant")  # what `ScenarioCfg.scaled` keeps as the team grows
DENSITY_HELP = ("with --robots: fixed keeps the territory; constant scales its area with the "
                "team, and the resource clusters, their rate and the regions with it")


def _coerce(value: Any, typ: Any, key: str) -> Any:
    if dataclasses.is_dataclass(typ):
        return _build(typ, value, key)
    if typ is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if typ is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if typ is str and isinstance(value, str):
        return value
    raise ConfigError(f"{key}: expected {typ.__name__}, got {value!r}")


# keys that take one of a few words
CHOICES = {"tasks.capture_utility": ("time", "safe_region"),
           "coordination.between": BETWEEN}
# keys of older scenario files, and their names now
RENAMED = {"coordination.chain_budget": "coordination.chains_per_round"}


def _build(cls: Any, data: Any, prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix or 'scenario'}: expected a table, got {data!r}")
    hints = get_type_hints(cls)
    names = {f.name for f in fields(cls)}
    for key in data:
        if key not in names:
            where = f"{prefix + '.' if prefix else ''}{key}"
            hint = f" (renamed {RENAMED[where]})" if where in RENAMED else ""
            raise ConfigError(f"{where}: unknown key{hint}")
    kwargs = {}
    for f in fields(cls):
        key = f"{prefix + '.' if prefix else ''}{f.name}"
        if f.name in data:
            kwargs[f.name] = _coerce(data[f.name], hints[f.name], key)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{key}: missing required key")
    cfg = cls(**kwargs)
    _check_positive(cfg, prefix)
    for f in fields(cls):
        key = f"{prefix + '.' if prefix else ''}{f.name}"
        if key in CHOICES and getattr(cfg, f.name) not in CHOICES[key]:
            raise ConfigError(f"{key}: must be one of {', '.join(CHOICES[key])}, "
                              f"got {getattr(cfg, f.name)!r}")
    return cfg


def _check_positive(cfg: Any, prefix: str) -> None:
    for f in fields(cfg):
        v = getattr(cfg, f.name)
        ok_zero = f.name in ("comm_range", "margin", "max_explore", "max_capture", "max_defend",
                             "chains_per_round")
        if isinstance(v, (int, float)) and not isinstance(v, bool) and (v < 0 or (v == 0 and not ok_zero)):
            raise ConfigError(f"{prefix + '.' if prefix else ''}{f.name}: must be positive, got {v}")


def scenario_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load_scenario(name_or_path: str) -> ScenarioCfg:
    """A shipped scenario by name, or a TOML file by path."""
    path = Path(name_or_path)
    if not path.suffix and not path.is_file():  # a name (a directory of that name is not it)
        path = SCENARIO_DIR / f"{name_or_path}.toml"
        if not path.exists():
            raise ConfigError(f"unknown scenario {name_or_path!r} (known: "
                              f"{', '.join(scenario_names())}; or give a path to a .toml file)")
    try:
        data = tomllib.loads(path.read_text())
    except OSError as e:
        raise ConfigError(f"{path}: cannot read ({e.strerror})") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML ({e})") from None
    return _build(ScenarioCfg, data, "")


def load_inventory(path: str | Path) -> dict[str, Any]:
    """A deployment's inventory (deploy/inventory.toml's format) as a dict; its tables are
    checked by their readers (the ROS 2 tables: swarm.protocol.ros2.ros_robots)."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text())
    except OSError as e:
        raise ConfigError(f"{p}: cannot read the inventory ({e.strerror})") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: not valid TOML ({e})") from None


def scenario_to_json(cfg: ScenarioCfg) -> str:
    """The whole scenario as JSON (what a world server tells agents on other hosts)."""
    return json.dumps(dataclasses.asdict(cfg), sort_keys=True)


def scenario_from_json(text: str) -> ScenarioCfg:
    """The scenario `scenario_to_json` wrote, checked as a TOML file is."""
    try:
        data = json.loads(text)
    except ValueError as e:
        raise ConfigError(f"scenario JSON is not valid ({e})") from None
    return _build(ScenarioCfg, data, "")

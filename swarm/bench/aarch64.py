"""An aarch64 onboard computer on this x86 machine: Debian's arm64 Python 3.11 under
qemu-user, running the project's core install (`pip install swarm-kscoal`, no extras) made
of aarch64 wheels (docs/determinism.md, docs/deploy.md).

`prepare(cache)` builds what is missing and returns an `Aarch64`, whose `python()`
is the command line of that interpreter:

- the interpreter: Debian's `python3.11:arm64` and the libraries it needs, fetched with
  `apt-get download` and unpacked with `dpkg -x` into a sysroot that qemu's `-L` reads;
- the dependencies: aarch64 wheels of the core install's dependencies, each pinned to the
  version installed here (so both sides run the same numpy and scipy), installed into a
  folder of their own;
- the core install: the project's wheel, built from this checkout. pip resolves it with
  its declared dependencies, offline, against those wheels alone (a dependency beyond them,
  or one an agent does not need, is an error), and the project goes into a folder of its
  own.

All three are kept in `cache`: the sysroot and the dependencies one folder per version set,
the project one per state of its sources. None is built again while it is there.
`Unavailable` says what is missing where qemu, dpkg's arm64 architecture or the wheels
cannot be had.
"""
from __future__ import annotations

import hashlib
import importlib.metadata
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from swarm.errors import SwarmError

ROOT = Path(__file__).resolve().parents[2]
QEMU = ("qemu-aarch64-static", "qemu-aarch64")
INTERPRETER = "python3.11"
ROOTS = (f"{INTERPRETER}:arm64", "libstdc++6:arm64", "libgcc-s1:arm64")  # numpy's C++ runtime
PLATFORMS = ("manylinux2014_aarch64", "manylinux_2_17_aarch64", "manylinux_2_28_aarch64")
PYTHON_VERSION = "311"
# what an onboard install must not carry (the agents and TARGETs never import them)
NOT_ONBOARD = ("torch", "torch_geometric", "rerun", "matplotlib", "tqdm")
SOURCES = ("swarm", "agent", "world_server", "pyproject.toml", "README.md")
COMPLETE = ".complete"  # written last: a folder without it is rebuilt
KEEP = 4  # project installs kept in the cache


class Unavailable(SwarmError):
    """What this machine lacks to run aarch64 code (the check is skipped, never passed)."""


@dataclass(frozen=True)
class Aarch64:
    qemu: Path
    sysroot: Path
    site: Path  # the project, from its wheel
    deps: Path  # its dependencies, from aarch64 wheels
    packages: tuple[str, ...]  # the distributions installed in `site`, name==version

    def python(self) -> list[str]:
        """The command line of the aarch64 interpreter."""
        return [str(self.qemu), "-L", str(self.sysroot),
                str(self.sysroot / "usr" / "bin" / INTERPRETER)]

    def env_vars(self) -> dict[str, str]:
        """What a child's environment sets: the core install, and nothing else, on its path.
        Start the child outside the checkout: `python -m` puts its folder first on the path."""
        return {"PYTHONPATH": f"{self.site}{os.pathsep}{self.deps}", "PYTHONNOUSERSITE": "1",
                "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}

    def env(self, base: dict[str, str] | None = None) -> dict[str, str]:
        """`base` (default: this process's environment) without what would point the child
        at another Python, with `env_vars()`."""
        env = {k: v for k, v in (base if base is not None else os.environ).items()
               if k not in ("PYTHONHOME", "VIRTUAL_ENV", "PYTHONDONTWRITEBYTECODE")}
        return {**env, **self.env_vars()}


def default_cache() -> Path:
    """$SWARM_AARCH64_CACHE, else ~/.cache/swarm/aarch64."""
    where = os.environ.get("SWARM_AARCH64_CACHE")
    return Path(where) if where else Path.home() / ".cache" / "swarm" / "aarch64"


def core_pins() -> list[str]:
    """The core install's dependencies (pyproject's `[project].dependencies`), each pinned to
    the version installed in this interpreter."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    pins = []
    for spec in project["dependencies"]:
        name = re.split(r"[\s<>=!~;\[]", spec, maxsplit=1)[0]
        try:
            pins.append(f"{name}=={importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            raise Unavailable(f"{name} is not installed here, so no version to pin the "
                              f"aarch64 wheel to") from None
    return sorted(pins)


def _run(argv: Sequence[str], what: str, cwd: Path | None = None) -> str:
    try:
        out = subprocess.run(list(argv), capture_output=True, text=True, cwd=cwd, check=False,
                             timeout=600)
    except FileNotFoundError:
        raise Unavailable(f"{what}: {argv[0]} not found") from None
    if out.returncode != 0:
        tail = " ".join((out.stderr or out.stdout).split())[-300:]
        raise Unavailable(f"{what} failed ({' '.join(argv[:3])} ...): {tail}")
    return out.stdout


def find_qemu() -> Path:
    for name in QEMU:
        found = shutil.which(name)
        if found:
            return Path(found)
    raise Unavailable("no qemu-user for aarch64 (apt-get install qemu-user-static)")


def _debian_packages() -> list[str]:
    """The arm64 packages the interpreter needs, with their dependencies."""
    if "arm64" not in _run(["dpkg", "--print-foreign-architectures"], "dpkg").split():
        raise Unavailable("dpkg has no arm64 architecture (as root: dpkg --add-architecture "
                          "arm64 && apt-get update)")
    out = _run(["apt-cache", "depends", "--recurse", "--no-recommends", "--no-suggests",
                "--no-conflicts", "--no-breaks", "--no-replaces", "--no-enhances",
                "--no-pre-depends", *ROOTS], "apt-cache depends")
    names = {line.strip() for line in out.splitlines()
             if line and not line.startswith(" ") and line.strip().endswith(":arm64")}
    if f"{INTERPRETER}:arm64" not in names:
        raise Unavailable(f"apt knows no {INTERPRETER}:arm64 (apt-get update after adding "
                          "the arm64 architecture)")
    return sorted(names)


def _interpreter_version() -> str:
    out = _run(["apt-cache", "show", "--no-all-versions", f"{INTERPRETER}:arm64"],
               "apt-cache show")
    found = re.search(r"^Version:\s*(\S+)", out, re.MULTILINE)
    if not found:
        raise Unavailable(f"apt-cache gives no version of {INTERPRETER}:arm64")
    return found.group(1)


def _sysroot(cache: Path, log: list[str]) -> Path:
    packages = _debian_packages()
    key = hashlib.sha256("\n".join([_interpreter_version(), *packages]).encode()).hexdigest()
    root = cache / f"sysroot-{key[:12]}"
    if (root / COMPLETE).is_file():
        log.append(f"interpreter: cached {root}")
        return root
    shutil.rmtree(root, ignore_errors=True)
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        _run(["apt-get", "download", *packages], "apt-get download", cwd=Path(tmp))
        for deb in sorted(Path(tmp).glob("*.deb")):
            _run(["dpkg", "-x", str(deb), str(root)], f"dpkg -x {deb.name}")
    (root / COMPLETE).write_text("\n".join(packages) + "\n")
    log.append(f"interpreter: built {root} from {len(packages)} Debian packages")
    return root


def _pip(*args: str) -> list[str]:
    return [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q", *args]


def _platform_args() -> list[str]:
    plats = [a for p in PLATFORMS for a in ("--platform", p)]
    return [*plats, "--python-version", PYTHON_VERSION, "--implementation", "cp",
            "--only-binary=:all:"]


@dataclass(frozen=True)
class _Dependencies:
    wheels: Path  # the aarch64 wheels, as downloaded
    site: Path  # installed from them
    constraints: Path  # the pins, as pip's -c file


def _dependencies(cache: Path, pins: list[str], log: list[str]) -> _Dependencies:
    """The core install's dependencies for aarch64: their wheels downloaded, then installed
    from those wheels into a folder kept in `cache`, their bytecode compiled here (it is the
    same on every processor, and 7 times slower to make under qemu)."""
    key = hashlib.sha256("\n".join([*pins, *PLATFORMS, PYTHON_VERSION]).encode()).hexdigest()
    house, deps = cache / f"wheels-{key[:12]}", cache / f"deps-{key[:12]}"
    constraints = cache / f"pins-{key[:12]}.txt"
    constraints.write_text("\n".join(pins) + "\n")
    found = _Dependencies(house, deps, constraints)
    if (deps / COMPLETE).is_file():
        log.append(f"dependencies: cached {deps}")
        return found
    for path in (house, deps):
        shutil.rmtree(path, ignore_errors=True)
    _run(_pip("download", "-d", str(house), *_platform_args(), "-c", str(constraints),
              *pins), "pip download (aarch64 wheels)")
    _run(_pip("install", "--target", str(deps), *_platform_args(), "--no-index",
              "--find-links", str(house), "-c", str(constraints), *pins),
         "pip install (aarch64 wheels)")
    _run([sys.executable, "-m", "compileall", "-q", "-j", "0", str(deps)], "compileall")
    (deps / COMPLETE).write_text("\n".join(pins) + "\n")
    log.append(f"dependencies: {', '.join(pins)} from aarch64 wheels into {deps}")
    return found


def _project_wheel(work: Path) -> Path:
    """The project's wheel, built from a copy of this checkout's sources (setuptools leaves
    a build/ folder beside what it builds, whose stale files a later wheel would carry)."""
    src = work / "src"
    shutil.rmtree(src, ignore_errors=True)
    src.mkdir(parents=True)
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(path, src / name)
    dist = work / "dist"
    shutil.rmtree(dist, ignore_errors=True)
    _run(_pip("wheel", "--no-deps", "-w", str(dist), str(src)), "pip wheel (the project)")
    wheels = sorted(dist.glob("swarm_kscoal-*.whl"))
    if not wheels:
        raise SwarmError(f"pip wheel wrote no swarm_kscoal wheel into {dist}")
    return wheels[0]


def _source_key() -> str:
    """16 hex digits over the files the project's wheel is built from."""
    h = hashlib.sha256()
    for name in SOURCES:
        path = ROOT / name
        files = sorted(p for p in path.rglob("*") if p.is_file() and "__pycache__" not in p.parts) \
            if path.is_dir() else [path]
        for f in files:
            h.update(f.relative_to(ROOT).as_posix().encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:16]


def _core_install(cache: Path, deps: _Dependencies, pins: list[str],
                  log: list[str]) -> tuple[Path, tuple[str, ...]]:
    """`pip install swarm-kscoal` for aarch64: pip resolves the project's wheel with its
    declared dependencies, offline, against the wheels behind `deps` alone; the project goes
    into a folder of its own beside `deps`, one per state of the sources (the last few are
    kept). Returns (that folder, the resolution's name==version)."""
    site = cache / f"project-{_source_key()}"
    if (site / COMPLETE).is_file():
        log.append(f"project: cached {site}")
        return site, tuple((site / COMPLETE).read_text().split())
    shutil.rmtree(site, ignore_errors=True)
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        work = Path(tmp)
        wheel = _project_wheel(work)
        report = work / "resolution.json"
        _run(_pip("install", "--dry-run", "--ignore-installed", "--report", str(report),
                  "--target", str(work / "unused"), *_platform_args(), "--no-index",
                  "--find-links", str(deps.wheels), "-c", str(deps.constraints), str(wheel)),
             "pip install (the core install, aarch64)")
        resolved = tuple(sorted(f"{r['metadata']['name']}=={r['metadata']['version']}"
                                for r in json.loads(report.read_text())["install"]))
        carried = [r for r in resolved if r.split("==")[0].replace("-", "_") in NOT_ONBOARD]
        if carried:
            raise SwarmError(f"the core install pulls {', '.join(carried)}, which no agent needs")
        unpinned = sorted({r for r in resolved if not r.startswith("swarm-kscoal==")} - set(pins))
        if unpinned:
            raise SwarmError(f"the core install resolves {', '.join(unpinned)}, beyond the "
                             f"dependencies prepared ({', '.join(pins)})")
        _run(_pip("install", "--no-deps", "--target", str(site), str(wheel)),
             "pip install (the project)")
    _run([sys.executable, "-m", "compileall", "-q", str(site)], "compileall")
    (site / COMPLETE).write_text("\n".join(resolved) + "\n")
    for old in sorted(cache.glob("project-*"), key=lambda p: p.stat().st_mtime)[:-KEEP]:
        shutil.rmtree(old, ignore_errors=True)
    log.append(f"project: installed {wheel.name} into {site}")
    return site, resolved


def prepare(cache: Path, log: list[str] | None = None) -> Aarch64:
    """The aarch64 interpreter with this checkout's core install (module docstring)."""
    log = log if log is not None else []
    qemu = find_qemu()
    cache.mkdir(parents=True, exist_ok=True)
    sysroot = _sysroot(cache, log)
    pins = core_pins()
    deps = _dependencies(cache, pins, log)
    site, packages = _core_install(cache, deps, pins, log)
    log.append(f"core install: {', '.join(packages)}")
    return Aarch64(qemu, sysroot, site, deps.site, packages)


__all__ = ["NOT_ONBOARD", "Aarch64", "Unavailable", "core_pins", "default_cache", "find_qemu",
           "prepare"]

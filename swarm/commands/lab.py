"""A lab of hosts on one machine: network namespaces joined by veth links to a hub (`swarm
lab up`, docs/deploy.md "Rehearse on one machine").

    hub (world server, Rerun bridge, the hub's router)
     |- veth 10.231.1.1 <-> 10.231.1.2  host h1 (its router, its robots' agents)
     |- veth 10.231.2.1 <-> 10.231.2.2  host h2
     ...

Every address lives inside a namespace the lab made; the machine's own namespace gets
none. Names carry the lab's id (`swarmlab-<id>-hub`, `swarmlab-<id>-h<i>`), so `swarm lab
down` finds what a crashed lab left. The faults a test or a person applies to a host link
are blackhole routes (a silent partition) and `tbf` (a bandwidth cap); this kernel has no
`netem`.

Needs root (CAP_NET_ADMIN, CAP_SYS_ADMIN) and the `ip` and `tc` commands.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass, field

from swarm.errors import SwarmError

PREFIX = "swarmlab-"
SUBNET = "10.231"  # host i's link: SUBNET.i.0/24, the hub side .1, the host side .2
MAX_HOSTS = 250
PORT = 7447


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    out = subprocess.run(["ip", *args], capture_output=True, text=True, check=False)
    if check and out.returncode != 0:
        raise SwarmError(f"ip {' '.join(args)}: {out.stderr.strip() or out.returncode}")
    return out


def can_run() -> str | None:
    """None where a lab can be made here, else the one-line reason."""
    if os.geteuid() != 0:
        return "swarm lab needs root (network namespaces): run it with sudo"
    for tool in ("ip", "tc", "ss"):
        if shutil.which(tool) is None:
            return f"swarm lab needs the `{tool}` command (iproute2)"
    return None


@dataclass
class Lab:
    """`hosts` namespaces linked to a hub; `up()` makes them, `down()` removes them."""

    hosts: int
    lab_id: str = field(default_factory=lambda: os.urandom(2).hex())
    made: list[str] = field(default_factory=list)
    scheme: str = "tcp"  # the routers' endpoints: tcp, or tls (swarm lab up --secure)

    def __post_init__(self) -> None:
        if not 1 <= self.hosts <= MAX_HOSTS:
            raise SwarmError(f"--hosts must be in 1..{MAX_HOSTS}, got {self.hosts}")

    # ------------------------------------------------------------ names and addresses
    @property
    def hub(self) -> str:
        return f"{PREFIX}{self.lab_id}-hub"

    def host(self, i: int) -> str:
        """Host i's namespace, i = 1..hosts."""
        return f"{PREFIX}{self.lab_id}-h{i}"

    def host_address(self, i: int) -> str:
        return f"{SUBNET}.{i}.2"

    def hub_address(self, i: int) -> str:
        """The hub's address on host i's link."""
        return f"{SUBNET}.{i}.1"

    def addresses(self) -> tuple[str, ...]:
        """Every address of the lab (the routers' certificate names them)."""
        return tuple(a for i in range(1, self.hosts + 1)
                     for a in (self.hub_address(i), self.host_address(i)))

    def host_endpoint(self, i: int) -> str:
        return f"{self.scheme}/{self.host_address(i)}:{PORT}"

    def hub_endpoint(self, i: int = 1) -> str:
        return f"{self.scheme}/{self.hub_address(i)}:{PORT}"

    def _veth(self, i: int) -> tuple[str, str]:
        """(host side, hub side) interface names (at most 15 characters)."""
        return f"sl{self.lab_id}h{i}", f"sl{self.lab_id}p{i}"

    # ------------------------------------------------------------ life
    def up(self) -> None:
        """Make the namespaces and links; on any failure remove what was made."""
        try:
            for ns in (self.hub, *(self.host(i) for i in range(1, self.hosts + 1))):
                _ip("netns", "add", ns)
                self.made.append(ns)
                _ip("-n", ns, "link", "set", "lo", "up")
            for i in range(1, self.hosts + 1):
                host_if, hub_if = self._veth(i)
                _ip("link", "add", host_if, "type", "veth", "peer", "name", hub_if)
                _ip("link", "set", host_if, "netns", self.host(i))
                _ip("link", "set", hub_if, "netns", self.hub)
                _ip("-n", self.host(i), "addr", "add", f"{self.host_address(i)}/24",
                    "dev", host_if)
                _ip("-n", self.hub, "addr", "add", f"{self.hub_address(i)}/24", "dev", hub_if)
                _ip("-n", self.host(i), "link", "set", host_if, "up")
                _ip("-n", self.hub, "link", "set", hub_if, "up")
        except BaseException:
            self.down()
            raise

    def down(self) -> None:
        """Stop every process left in the lab's namespaces and remove them (their links go
        with them)."""
        remove(self.made)
        self.made = []

    # ------------------------------------------------------------ commands and faults
    def exec_prefix(self, ns: str) -> list[str]:
        return ["ip", "netns", "exec", ns]

    def partition(self, i: int) -> None:
        """Cut host i off the hub, silently: both ends drop what they send to the other
        (blackhole routes); nothing tells either side."""
        _ip("-n", self.host(i), "route", "add", "blackhole", f"{self.hub_address(i)}/32")
        _ip("-n", self.hub, "route", "add", "blackhole", f"{self.host_address(i)}/32")

    def heal(self, i: int) -> None:
        _ip("-n", self.host(i), "route", "del", "blackhole", f"{self.hub_address(i)}/32")
        _ip("-n", self.hub, "route", "del", "blackhole", f"{self.host_address(i)}/32")

    def cap(self, i: int, rate: str = "256kbit") -> None:
        """Cap host i's link to `rate`, both directions (`tbf`)."""
        host_if, hub_if = self._veth(i)
        for ns, dev in ((self.host(i), host_if), (self.hub, hub_if)):
            _tc(ns, "qdisc", "add", "dev", dev, "root", "tbf", "rate", rate, "burst", "16kbit",
                "latency", "100ms")

    def uncap(self, i: int) -> None:
        host_if, hub_if = self._veth(i)
        for ns, dev in ((self.host(i), host_if), (self.hub, hub_if)):
            _tc(ns, "qdisc", "del", "dev", dev, "root")


def inventory(lab: Lab, placement: dict[int, int]) -> str:
    """The lab as an inventory in deploy/inventory.toml's format: the hub as `base` (router,
    world server, bridge) and each host with its address and the robots it carries."""
    lines = [f"# The inventory of lab {lab.lab_id} (swarm lab up), as deploy/inventory.toml",
             "[hosts.base]", f'address = "{lab.hub_address(1)}"',
             'runs = ["router", "world_server", "viz"]']
    for i in range(1, lab.hosts + 1):
        robots = sorted(r for r, h in placement.items() if h == i)
        lines += ["", f"[hosts.h{i}]", f'address = "{lab.host_address(i)}"',
                  'runs = ["router", "agent"]', f"robots = {robots}"]
    return "\n".join(lines) + "\n"


def _tc(ns: str, *args: str) -> None:
    out = subprocess.run(["ip", "netns", "exec", ns, "tc", *args], capture_output=True,
                         text=True, check=False)
    if out.returncode != 0:
        raise SwarmError(f"tc {' '.join(args)} in {ns}: {out.stderr.strip()}")


def leftovers(lab_id: str = "") -> list[str]:
    """The lab namespaces on this machine: any lab's, or lab `lab_id`'s."""
    out = _ip("netns", "list", check=False)
    names = [line.split()[0] for line in out.stdout.splitlines() if line.strip()]
    prefix = f"{PREFIX}{lab_id}-" if lab_id else PREFIX
    return [n for n in names if n.startswith(prefix)]


def remove(namespaces: list[str], grace: float = 3.0) -> None:
    """SIGTERM every process in `namespaces`, SIGKILL what is left after `grace` seconds,
    then delete the namespaces."""
    def pids() -> list[int]:
        found: list[int] = []
        for ns in namespaces:
            out = _ip("netns", "pids", ns, check=False)
            found += [int(p) for p in out.stdout.split() if p.isdigit()]
        return found

    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in pids():
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        end = time.monotonic() + (grace if sig == signal.SIGTERM else 1.0)
        while pids() and time.monotonic() < end:
            time.sleep(0.1)
    for ns in namespaces:
        _ip("netns", "del", ns, check=False)

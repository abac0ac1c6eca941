"""deploy/router-acl.json5 really isolates the teams: a real router with that file, real
clients authenticated as each team, multicast scouting off, a free loopback port."""
from __future__ import annotations

import socket
import time
from pathlib import Path

import pytest

from swarm.errors import TransportError
from swarm.transport.zenoh import PASSWORD_ENV, USER_ENV, Router, client_session

ROOT = Path(__file__).resolve().parents[2]
PASSWORDS = dict(line.split(":", 1) for line in
                 (ROOT / "deploy" / "users.txt").read_text().split())


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def router(monkeypatch):
    monkeypatch.chdir(ROOT)  # the file names deploy/users.txt relative to the repository
    ep = f"tcp/127.0.0.1:{_port()}"
    with Router(ep, config_file=str(ROOT / "deploy" / "router-acl.json5")):
        yield ep


def _client(monkeypatch, ep, user, password=None):
    monkeypatch.setenv(USER_ENV, user)
    monkeypatch.setenv(PASSWORD_ENV, PASSWORDS[user] if password is None else password)
    return client_session(ep)


def test_each_team_hears_only_its_own_keys(router, monkeypatch):
    world, swat, scout = (_client(monkeypatch, router, u) for u in ("world", "swat", "scout"))
    got: list[tuple[str, str]] = []
    subs = []
    try:
        for who, s, keys in (("swat", swat, ["view/swat", "coal/swat/1/1", "view/scout",
                                              "coal/scout/0/0"]),
                             ("scout", scout, ["view/scout", "coal/scout/0/0", "coal/swat/1/1"]),
                             ("world", world, ["cmd/**"])):
            for k in keys:
                subs.append(s.declare_subscriber(
                    f"swarm/r/{k}", lambda x, who=who: got.append(
                        (who, x.payload.to_bytes().decode()))))
        time.sleep(0.5)
        world.put("swarm/r/view/swat", b"world-to-swat")
        world.put("swarm/r/view/scout", b"world-to-scout")
        swat.put("swarm/r/coal/scout/0/0", b"swat-on-scout-radio")
        swat.put("swarm/r/cmd/swat/3", b"swat-command")
        swat.put("swarm/r/cmd/scout/9", b"swat-forges-scout-command")
        scout.put("swarm/r/coal/swat/1/1", b"scout-on-swat-radio")
        time.sleep(1.0)
        remote = {(who, p) for who, p in got if not p.startswith(who)}  # own puts are local
        assert remote == {("swat", "world-to-swat"), ("scout", "world-to-scout"),
                          ("world", "swat-command")}
    finally:
        for s in (world, swat, scout):
            s.close()


def test_a_wrong_password_is_one_clear_error(router, monkeypatch):
    with pytest.raises(TransportError, match="user and password"):
        _client(monkeypatch, router, "swat", "wrong")

"""`swarm credentials` makes a router config that really isolates the teams: a real
router loaded with it, real clients authenticated as each team with the generated
passwords, multicast scouting off, a free loopback port."""
from __future__ import annotations

import re
import socket
import subprocess
import time
from pathlib import Path

import pytest

from swarm.commands.credentials import USERS, write_credentials
from swarm.errors import TransportError
from swarm.transport.zenoh import PASSWORD_ENV, USER_ENV, Router, client_session

ROOT = Path(__file__).resolve().parents[2]


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def creds(tmp_path):
    return write_credentials(tmp_path / "creds", listen="tcp/127.0.0.1:0"), tmp_path / "creds"


@pytest.fixture
def router(creds):
    _, where = creds
    ep = f"tcp/127.0.0.1:{_port()}"
    with Router(ep, config_file=str(where / "router-acl.json5")):
        yield ep


def _client(monkeypatch, creds, ep, user, password=None):
    passwords, _ = creds
    monkeypatch.setenv(USER_ENV, user)
    monkeypatch.setenv(PASSWORD_ENV, passwords[user] if password is None else password)
    return client_session(ep)


def _heard(sessions: dict, subscribe: dict[str, list[str]], puts: list[tuple[str, str, bytes]]):
    """(listener, payload) of every put heard by another session (own puts are local)."""
    got: list[tuple[str, str]] = []
    subs = []
    for who, keys in subscribe.items():
        for k in keys:
            subs.append(sessions[who].declare_subscriber(
                f"swarm/r/{k}", lambda x, who=who: got.append((who, x.payload.to_bytes().decode()))))
    time.sleep(0.5)
    for who, key, payload in puts:
        sessions[who].put(f"swarm/r/{key}", payload)
    time.sleep(1.0)
    return {(who, p) for who, p in got if not p.startswith(who)}


def test_each_team_hears_only_its_own_keys(creds, router, monkeypatch):
    sessions = {u: _client(monkeypatch, creds, router, u.rstrip("2"))
                for u in ("world", "swat", "swat2", "scout", "target")}
    try:
        heard = _heard(sessions, {
            "swat": ["view/swat", "coal/swat/1/1", "view/scout", "coal/scout/0/0",
                     "sense/target/170", "cmd/target/170"],
            "scout": ["view/scout", "coal/scout/0/0", "coal/swat/1/1"],
            "target": ["sense/target/170", "view/swat", "coal/swat/1/1", "cmd/swat/3"],
            "world": ["cmd/**"],
            "swat2": ["view/swat", "go/swat"],  # another SWAT robot
        }, [
            ("swat", "view/swat", b"swat-forges-world-view"),
            ("swat", "go/swat", b"swat-forges-world-round"),
            ("world", "view/swat", b"world-to-swat"),
            ("world", "view/scout", b"world-to-scout"),
            ("world", "sense/target/170", b"world-to-target"),
            ("swat", "coal/scout/0/0", b"swat-on-scout-radio"),
            ("swat", "cmd/swat/3", b"swat-command"),
            ("swat", "cmd/scout/9", b"swat-forges-scout-command"),
            ("swat", "cmd/target/170", b"swat-forges-target-command"),
            ("swat", "sense/target/170", b"swat-forges-target-sense"),
            ("scout", "coal/swat/1/1", b"scout-on-swat-radio"),
            ("target", "cmd/target/170", b"target-command"),
            ("target", "coal/swat/1/1", b"target-on-swat-radio"),
            ("target", "view/swat", b"target-forges-view"),
        ])
        assert heard == {("swat", "world-to-swat"), ("swat2", "world-to-swat"),
                         ("scout", "world-to-scout"),
                         ("target", "world-to-target"), ("world", "swat-command"),
                         ("world", "target-command")}
    finally:
        for s in sessions.values():
            s.close()


def test_a_wrong_password_is_one_clear_error(creds, router, monkeypatch):
    with pytest.raises(TransportError, match="user and password"):
        _client(monkeypatch, creds, router, "swat", "wrong")
    with pytest.raises(TransportError, match="user and password"):
        _client(monkeypatch, creds, router, "target", creds[0]["swat"])  # another's password


def test_credentials_are_random_private_and_not_overwritten(tmp_path):
    a = write_credentials(tmp_path / "a")
    b = write_credentials(tmp_path / "b")
    assert set(a) == set(USERS) and all(len(p) >= 32 for p in a.values())
    assert all(a[u] != b[u] for u in USERS)
    for f in (tmp_path / "a").iterdir():
        assert f.stat().st_mode & 0o077 == 0, f"{f.name} is readable by others"
    from swarm.errors import SwarmError

    with pytest.raises(SwarmError, match="--force"):
        write_credentials(tmp_path / "a")
    assert write_credentials(tmp_path / "a", force=True) != a


def test_no_credential_or_private_key_is_tracked_in_git():
    tracked = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True).stdout.decode().split("\0")
    names = [Path(t).name for t in tracked if t]
    assert not [n for n in names if n in ("users.txt",) or n.endswith((".env", ".pem", ".key",
                                                                         ".p12", ".crt"))]
    pem = re.compile(rb"-----BEGIN [A-Z ]*PRIVATE " + rb"KEY-----")  # (not itself a match)
    for t in tracked:
        path = ROOT / t
        if t and path.is_file() and path.stat().st_size < 1_000_000:
            assert not pem.search(path.read_bytes()), f"{t} holds a private key"


@pytest.fixture
def tls_router(tmp_path):
    pytest.importorskip("cryptography")
    where = tmp_path / "tls"
    passwords = write_credentials(where, listen="tls/127.0.0.1:0", tls=True)
    ep = f"tls/127.0.0.1:{_port()}"
    with Router(ep, config_file=str(where / "router-acl.json5")):
        yield ep, where, passwords


def _env(monkeypatch, where: Path, user: str, **override: str) -> None:
    for line in (where / f"{user}.env").read_text().split():
        name, value = line.split("=", 1)
        monkeypatch.setenv(name, override.get(name, value))


def test_mutual_tls_admits_the_generated_certificates_and_refuses_the_rest(tls_router,
                                                                         monkeypatch,
                                                                         tmp_path):
    ep, where, _ = tls_router
    _env(monkeypatch, where, "world")
    world = client_session(ep)
    _env(monkeypatch, where, "swat")
    swat = client_session(ep)
    try:  # TLS carries the same access control
        heard = _heard({"world": world, "swat": swat}, {"swat": ["view/swat"]},
                       [("world", "view/swat", b"world-over-tls")])
        assert heard == {("swat", "world-over-tls")}
    finally:
        world.close()
        swat.close()
    # no client certificate, or one of another CA: refused before any password is read
    _env(monkeypatch, where, "swat", SWARM_ZENOH_CERT="", SWARM_ZENOH_KEY="")
    with pytest.raises(TransportError):
        client_session(ep)
    other = write_credentials(tmp_path / "other", tls=True)
    assert other["swat"] != ""
    _env(monkeypatch, where, "swat", SWARM_ZENOH_CERT=str(tmp_path / "other" / "swat.pem"),
         SWARM_ZENOH_KEY=str(tmp_path / "other" / "swat.key"))
    with pytest.raises(TransportError):
        client_session(ep)
    # and TLS without mutual authentication's other half: the router's CA unknown
    _env(monkeypatch, where, "swat", SWARM_ZENOH_CA=str(tmp_path / "other" / "ca.pem"))
    with pytest.raises(TransportError):
        client_session(ep)

"""`swarm credentials --out DIR`: per-team credentials and the router config that checks them.

Writes, readable by the owner only:

- `users.txt`: one `user:password` line per user, each password 32 random URL-safe
  characters (`secrets`); the users are the teams' (`swat`, `scout`, `target`) and the
  world server's and the viewer's;
- `<user>.env`: `SWARM_ZENOH_USER=<user>` and `SWARM_ZENOH_PASSWORD=<password>`, for the
  processes of that user (`set -a; . swat.env; set +a` before starting an agent);
- `router-acl.json5`: a router config (zenoh 1.x) that authenticates every session against
  that `users.txt` (by absolute path) and isolates the teams (`access_control`).

No password is in the repository: each deployment makes its own (docs/runtime.md, "Access
control"). The isolation (`acl_config`):

- a defender team (`swat`, `scout`) reads its own `view`, `go` and radio (`coal`) keys and
  writes its own `cmd`, `done` and radio keys;
- `target` reads only `sense/target/*` and writes only `cmd/target/*`;
- every team may query the run's `world/info` and the router's barrier, read the run's
  `end`, and declare liveliness tokens under its own `alive/<team>/*` only, so no team
  learns another's keys;
- `viewer` reads `world/state` and `view/swat`; `world` (the world server) may do
  everything; so may `router`, the user a router authenticates as when it connects to
  another (each router checks its own clients; the link between routers carries what they
  allowed).
"""
from __future__ import annotations

import argparse
import json
import os
import secrets
from pathlib import Path
from typing import Any

from swarm.commands import add_parser
from swarm.errors import SwarmError

# the teams', the world server's, the viewer's, and the routers' own (router to router)
USERS = ("world", "swat", "scout", "target", "viewer", "router")
DEFENDERS = ("swat", "scout")
ALL_MESSAGES = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
                "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


def register(sub: Any) -> dict[str, Any]:
    p = add_parser(sub, "credentials")
    p.add_argument("--out", required=True, help="folder to write them to (created)")
    p.add_argument("--listen", default="tcp/0.0.0.0:7447",
                   help="the endpoint the router config listens on")
    p.add_argument("--force", action="store_true", help="overwrite credentials already there")
    p.add_argument("--tls", action="store_true",
                   help="also a throwaway CA, the router's certificate and one per user, and "
                        "a config that takes only TLS with client certificates (mutual TLS; "
                        "the `secure` extra)")
    p.add_argument("--host", action="append", default=[],
                   help="a name or IP address the routers' certificate must be valid for "
                        "(repeatable; localhost and 127.0.0.1 always)")
    return {"credentials": cmd_credentials}


def _rule(rid: str, flows: list[str], messages: list[str], keys: list[str]) -> dict[str, Any]:
    return {"id": rid, "permission": "allow", "flows": flows, "messages": messages,
            "key_exprs": keys}


def _reads(rid: str, keys: list[str]) -> list[dict[str, Any]]:
    """May subscribe to `keys` and be sent what is put there, not put there itself."""
    return [_rule(f"{rid}-subscribe", ["ingress"], ["declare_subscriber"], keys),
            _rule(f"{rid}-receive", ["egress"], ["put"], keys)]


def _writes(rid: str, keys: list[str], subscribed: list[str]) -> list[dict[str, Any]]:
    """May put on `keys`, and be told of the subscriptions `subscribed` that take them (the
    world server's `cmd/**`, `done/**`): a Zenoh client learns of matching subscriptions
    from its router, and a publisher that knows of none sends nothing. A declaration is
    let through only where the rule's key expression includes it whole."""
    return [_rule(f"{rid}-put", ["ingress"], ["put"], keys),
            _rule(f"{rid}-routes", ["egress"], ["declare_subscriber"], keys + subscribed)]


def _token(rid: str, team: str) -> list[dict[str, Any]]:
    """May declare liveliness tokens under its own team only."""
    return [_rule(rid, ["ingress"], ["liveliness_token"], [f"swarm/*/alive/{team}/*"])]


def acl_config(users_file: str, listen: str = "tcp/0.0.0.0:7447") -> dict[str, Any]:
    """The router config: authentication against `users_file`, the teams isolated.

    Zenoh's flows are the router's: `ingress` what a client sends it (a put, a
    subscription, a query), `egress` what it sends a client (a put it subscribed to, a
    reply). So reading a key is a subscription in and its puts out, and nobody but the
    world server may put where a team only reads (its view, its rounds, a TARGET's
    senses): a team cannot forge the world server's messages."""
    grants: dict[str, list[dict[str, Any]]] = {
        "everything": [_rule("everything", ["ingress", "egress"], ALL_MESSAGES, ["swarm/**"])],
        "run": [_rule("run-query", ["ingress"], ["query"],
                      ["swarm/*/world/info", "swarm/@router/sync"]),
                _rule("run-queryables", ["egress"], ["declare_queryable"],
                      ["swarm/*/world/info", "swarm/@router/sync"]),
                _rule("run-reply", ["egress"], ["reply"],
                      ["swarm/*/world/info", "swarm/@router/sync"]),
                *_reads("run-end", ["swarm/*/end"])],
        "watch": _reads("watch", ["swarm/*/world/state", "swarm/*/view/swat"])
        + _token("alive-viewer", "viewer"),
        "target": _reads("target-in", ["swarm/*/sense/target/*"])
        + _writes("target-out", ["swarm/*/cmd/target/*"], ["swarm/*/cmd/**"])
        + _token("alive-target", "target"),
    }
    for team in DEFENDERS:
        radio = [f"swarm/*/coal/{team}/**"]
        grants[team] = (_reads(f"{team}-in", [f"swarm/*/view/{team}", f"swarm/*/go/{team}",
                                              *radio])
                        + _writes(f"{team}-out", [f"swarm/*/cmd/{team}/*",
                                                  f"swarm/*/done/{team}/*", *radio],
                                  ["swarm/*/cmd/**", "swarm/*/done/**"])
                        + _token(f"alive-{team}", team))
    rules = [r for group in grants.values() for r in group]

    def ids(*groups: str) -> list[str]:
        return [r["id"] for g in groups for r in grants[g]]

    # a router forwards what its own clients were allowed (it checked them): the link
    # between two routers carries everything
    # (`router-link`: the side that accepted a router-to-router link has no user name for
    # it, only, with TLS, the other router's certificate)
    policies = [{"subjects": ["world", "router", "router-link"], "rules": ids("everything")},
                {"subjects": ["viewer"], "rules": ids("watch", "run")},
                {"subjects": ["target"], "rules": ids("target", "run")}]
    policies += [{"subjects": [t], "rules": ids(t, "run")} for t in DEFENDERS]
    return {
        "mode": "router",
        "listen": {"endpoints": [listen]},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"dictionary_file": users_file}}},
        "access_control": {
            "enabled": True,
            "default_permission": "deny",
            "rules": rules,
            "subjects": [{"id": u, "usernames": [u]} for u in USERS]
            + [{"id": "router-link", "cert_common_names": ["router"]}],
            "policies": policies,
        },
    }


def write_credentials(out: Path, listen: str = "tcp/0.0.0.0:7447", force: bool = False,
                      tls: bool = False, hosts: tuple[str, ...] = ()) -> dict[str, str]:
    """Make the credentials of every user in `out`; user -> password. With `tls`, also the
    certificates (`write_certificates`), each user's in its `.env`, and a config that
    listens on TLS with mutual authentication (`listen` should then be a `tls/` endpoint)."""
    from swarm.transport.zenoh import (  # (zenoh: only when used)
        CA_ENV,
        CERT_ENV,
        KEY_ENV,
        PASSWORD_ENV,
        USER_ENV,
    )

    out.mkdir(parents=True, exist_ok=True)
    users = out / "users.txt"
    if users.exists() and not force:
        raise SwarmError(f"{users} exists: pass --force to replace those credentials")
    passwords = {u: secrets.token_urlsafe(24) for u in USERS}
    _private(users, "".join(f"{u}:{p}\n" for u, p in passwords.items()))
    if tls:
        write_certificates(out, hosts)
    for u, p in passwords.items():
        extra = (f"{CA_ENV}={(out / 'ca.pem').resolve()}\n"
                 f"{CERT_ENV}={(out / f'{u}.pem').resolve()}\n"
                 f"{KEY_ENV}={(out / f'{u}.key').resolve()}\n") if tls else ""
        _private(out / f"{u}.env", f"{USER_ENV}={u}\n{PASSWORD_ENV}={p}\n{extra}")
    config = acl_config(str(users.resolve()), listen)
    # a router that connects to another authenticates as `router` (and with TLS shows
    # the routers' certificate)
    config["transport"]["auth"]["usrpwd"].update(user="router", password=passwords["router"])
    if tls:
        config["transport"]["link"] = {"tls": {
            "root_ca_certificate": str((out / "ca.pem").resolve()),
            "listen_certificate": str((out / "router.pem").resolve()),
            "listen_private_key": str((out / "router.key").resolve()),
            "connect_certificate": str((out / "router.pem").resolve()),
            "connect_private_key": str((out / "router.key").resolve()),
            "enable_mtls": True}}
    _private(out / "router-acl.json5",
             "// made by `swarm credentials` (swarm/commands/credentials.py)\n"
             + json.dumps(config, indent=2) + "\n")
    return passwords


def write_certificates(out: Path, hosts: tuple[str, ...] = ()) -> None:
    """A throwaway CA (`ca.pem`, its key `ca.key`), the routers' certificate
    (`router.pem` / `router.key`, valid for localhost, 127.0.0.1 and `hosts`) and one per
    user (`<user>.pem` / `<user>.key`, its user name as common name), ECDSA P-256, valid
    for a year; keys readable by the owner only."""
    import datetime
    import ipaddress

    try:
        from cryptography import x509
        from cryptography.hazmat.primitives import hashes, serialization
        from cryptography.hazmat.primitives.asymmetric import ec
        from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
    except ImportError:
        raise SwarmError("--tls needs the cryptography package: pip install -e '.[secure]'") \
            from None

    now = datetime.datetime.now(datetime.UTC)

    def name(cn: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])

    def builder(subject: str, issuer: x509.Name, public: Any) -> x509.CertificateBuilder:
        return (x509.CertificateBuilder().subject_name(name(subject)).issuer_name(issuer)
                .public_key(public).serial_number(x509.random_serial_number())
                .not_valid_before(now - datetime.timedelta(minutes=5))
                .not_valid_after(now + datetime.timedelta(days=365)))

    def save(stem: str, key: Any, cert: x509.Certificate) -> None:
        _private(out / f"{stem}.key", key.private_bytes(
            serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption()).decode())
        (out / f"{stem}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (builder("swarm CA", name("swarm CA"), ca_key.public_key())
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=True, content_commitment=False,
                                       key_encipherment=False, data_encipherment=False,
                                       key_agreement=False, key_cert_sign=True, crl_sign=True,
                                       encipher_only=False, decipher_only=False),
                         critical=True)
          .sign(ca_key, hashes.SHA256()))
    save("ca", ca_key, ca)
    alt: list[x509.GeneralName] = [x509.DNSName("localhost"),
                                   x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
    for h in hosts:
        try:
            alt.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            alt.append(x509.DNSName(h))
    for stem in USERS:  # "router" among them
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (builder(stem, ca.subject, key.public_key())
                .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                .add_extension(x509.SubjectAlternativeName(alt), critical=False)
                .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                      ExtendedKeyUsageOID.CLIENT_AUTH]),
                               critical=False)
                .sign(ca_key, hashes.SHA256()))
        save(stem, key, cert)


def read_env(path: Path) -> dict[str, str]:
    """The NAME=VALUE lines of a `.env` file `write_credentials` made."""
    out = {}
    for line in path.read_text().splitlines():
        if "=" in line and not line.startswith("#"):
            name, value = line.split("=", 1)
            out[name.strip()] = value.strip()
    return out


def _private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(path, 0o600)


def cmd_credentials(args: argparse.Namespace) -> int:
    out = Path(args.out)
    listen = args.listen
    if args.tls and listen.startswith("tcp/"):
        listen = "tls/" + listen[len("tcp/"):]
    write_credentials(out, listen, args.force, args.tls, tuple(args.host))
    print(f"wrote {out / 'users.txt'}, one <user>.env per user ({', '.join(USERS)}) and "
          f"{out / 'router-acl.json5'} (readable by you only); start a router with "
          f"`swarm router --config {out / 'router-acl.json5'}`")
    return 0


__all__ = ["USERS", "acl_config", "read_env", "write_certificates", "write_credentials"]

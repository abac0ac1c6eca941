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
  everything.
"""
from __future__ import annotations

import argparse
import json
import os
import secrets
from pathlib import Path
from typing import Any

from swarm.errors import SwarmError

USERS = ("world", "swat", "scout", "target", "viewer")
DEFENDERS = ("swat", "scout")
ALL_MESSAGES = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
                "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


def register(sub: Any) -> dict[str, Any]:
    p = sub.add_parser("credentials", help="per-team passwords and the router config that "
                                           "checks them (access control), for a deployment")
    p.add_argument("--out", required=True, help="folder to write them to (created)")
    p.add_argument("--listen", default="tcp/0.0.0.0:7447",
                   help="the endpoint the router config listens on")
    p.add_argument("--force", action="store_true", help="overwrite credentials already there")
    return {"credentials": cmd_credentials}


def _rule(rid: str, flows: list[str], messages: list[str], keys: list[str]) -> dict[str, Any]:
    return {"id": rid, "permission": "allow", "flows": flows, "messages": messages,
            "key_exprs": keys}


def _reads(rid: str, keys: list[str]) -> list[dict[str, Any]]:
    """May subscribe to `keys` and be sent what is put there, not put there itself."""
    return [_rule(f"{rid}-subscribe", ["ingress"], ["declare_subscriber"], keys),
            _rule(f"{rid}-receive", ["egress"], ["put"], keys)]


def _writes(rid: str, keys: list[str]) -> list[dict[str, Any]]:
    """May put on `keys`."""
    return [_rule(f"{rid}-put", ["ingress"], ["put"], keys)]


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
                _rule("run-reply", ["egress"], ["reply"],
                      ["swarm/*/world/info", "swarm/@router/sync"]),
                *_reads("run-end", ["swarm/*/end"])],
        "watch": _reads("watch", ["swarm/*/world/state", "swarm/*/view/swat"])
        + _token("alive-viewer", "viewer"),
        "target": _reads("target-in", ["swarm/*/sense/target/*"])
        + _writes("target-out", ["swarm/*/cmd/target/*"]) + _token("alive-target", "target"),
    }
    for team in DEFENDERS:
        radio = [f"swarm/*/coal/{team}/**"]
        grants[team] = (_reads(f"{team}-in", [f"swarm/*/view/{team}", f"swarm/*/go/{team}",
                                              *radio])
                        + _writes(f"{team}-out", [f"swarm/*/cmd/{team}/*",
                                                  f"swarm/*/done/{team}/*", *radio])
                        + _token(f"alive-{team}", team))
    rules = [r for group in grants.values() for r in group]

    def ids(*groups: str) -> list[str]:
        return [r["id"] for g in groups for r in grants[g]]

    policies = [{"subjects": ["world"], "rules": ids("everything")},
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
            "subjects": [{"id": u, "usernames": [u]} for u in USERS],
            "policies": policies,
        },
    }


def write_credentials(out: Path, listen: str = "tcp/0.0.0.0:7447",
                      force: bool = False) -> dict[str, str]:
    """Make the credentials of every user in `out`; user -> password."""
    from swarm.transport.zenoh import PASSWORD_ENV, USER_ENV  # (zenoh: only when used)

    out.mkdir(parents=True, exist_ok=True)
    users = out / "users.txt"
    if users.exists() and not force:
        raise SwarmError(f"{users} exists: pass --force to replace those credentials")
    passwords = {u: secrets.token_urlsafe(24) for u in USERS}
    _private(users, "".join(f"{u}:{p}\n" for u, p in passwords.items()))
    for u, p in passwords.items():
        _private(out / f"{u}.env", f"{USER_ENV}={u}\n{PASSWORD_ENV}={p}\n")
    config = acl_config(str(users.resolve()), listen)
    _private(out / "router-acl.json5",
             "// made by `swarm credentials` (swarm/commands/credentials.py)\n"
             + json.dumps(config, indent=2) + "\n")
    return passwords


def _private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(path, 0o600)


def cmd_credentials(args: argparse.Namespace) -> int:
    out = Path(args.out)
    write_credentials(out, args.listen, args.force)
    print(f"wrote {out / 'users.txt'}, one <user>.env per user ({', '.join(USERS)}) and "
          f"{out / 'router-acl.json5'} (readable by you only); start a router with "
          f"`swarm router --config {out / 'router-acl.json5'}`")
    return 0


__all__ = ["USERS", "acl_config", "write_credentials"]

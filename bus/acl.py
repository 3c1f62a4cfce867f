"""Per-run credentials and the router's access-control config: only a key's owner may write it (DESIGN §3)."""
from __future__ import annotations

import json
import secrets
from dataclasses import dataclass
from pathlib import Path

from bus.conductor import RECORDER
from bus.keys import RunKeys

CONDUCTOR = "conductor"
OPERATOR = "operator"
ROUTER_USER = "router"


@dataclass(frozen=True)
class Credentials:
    """usrpwd credentials of one run: `{user: password}` for every role, the conductor and the operator."""

    passwords: dict[str, str]

    @staticmethod
    def generate(roles: list[str]) -> "Credentials":
        users = sorted(set(roles) | {CONDUCTOR, OPERATOR, RECORDER, ROUTER_USER})
        return Credentials({user: secrets.token_hex(16) for user in users})

    def write(self, path: Path) -> None:
        """The router's dictionary file (`user:password` lines), readable by its owner only."""
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("".join(f"{u}:{p}\n" for u, p in sorted(self.passwords.items())))
        path.chmod(0o600)

    @staticmethod
    def read(path: Path) -> "Credentials":
        passwords = {}
        for number, line in enumerate(path.read_text().splitlines(), 1):
            if not line.strip():
                continue
            user, sep, password = line.partition(":")
            if not sep or not user or not password:
                raise ValueError(f"{path}:{number}: expected 'user:password'")
            passwords[user] = password
        return Credentials(passwords)


def _rule(rule_id: str, flows: list[str], messages: list[str], key_exprs: list[str]) -> dict:
    return {"id": rule_id, "permission": "allow", "flows": flows, "messages": messages, "key_exprs": key_exprs}


def access_control(keys: RunKeys, roles: list[str], cert_names: bool = False) -> dict:
    """Default deny; everyone may subscribe and query everything; each user may put, reply and declare
    liveliness only on its own keys; the router forwards (egress) anything that was let in.
    cert_names (with mTLS): a user's writes need its password and its certificate (common name) both."""
    p = keys.prefix
    rules = [
        _rule("egress-all", ["egress"], ["put", "delete", "query", "reply", "declare_subscriber",
                                         "declare_queryable", "liveliness_token",
                                         "declare_liveliness_subscriber", "liveliness_query"], [f"{p}/**"]),
        _rule("read-all", ["ingress"], ["declare_subscriber", "query", "declare_liveliness_subscriber",
                                        "liveliness_query"], [f"{p}/**"]),
    ]
    subjects = [{"id": "all"}]
    policies = [{"rules": ["egress-all", "read-all"], "subjects": ["all"]}]
    owned = {role: [keys.bb_of_role(role), keys.done(role), keys.alive_of_role(role),
                    keys.ctl(f"swap/{role}")]
             for role in sorted(set(roles) | {RECORDER})}
    owned[CONDUCTOR] = [keys.grant, f"{p}/ctl/**", f"{p}/state/**"]
    owned[OPERATOR] = [f"{p}/ctl/**"]
    for user, key_exprs in owned.items():
        rule_id = f"{user}-writes"
        rules.append(_rule(rule_id, ["ingress"], ["put", "delete", "reply", "declare_queryable",
                                                  "liveliness_token"], key_exprs))
        subjects.append({"id": user, "usernames": [user], **({"cert_common_names": [user]} if cert_names else {})})
        policies.append({"rules": [rule_id], "subjects": [user]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def router_config(listen: list[str], dictionary_file: Path, acl: dict | None, password: str,
                  tls: dict | None = None) -> str:
    """JSON5 config of the run's router; `tls`: its `transport/link/tls` object (bus.tls.link_config)."""
    config = {
        "mode": "router",
        "listen": {"endpoints": listen},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"user": ROUTER_USER, "password": password,
                                          "dictionary_file": str(dictionary_file)}}},
    }
    if tls is not None:
        config["transport"]["link"] = {"tls": tls}
    if acl is not None:
        config["access_control"] = acl
    return json.dumps(config)


def client_config(connect: list[str], user: str | None, password: str | None, tls: dict | None = None) -> str:
    """JSON5 config of a participant: a client of the router, scouting off, static endpoints; `tls`: its
    `transport/link/tls` object (bus.tls.link_config)."""
    config: dict = {
        "mode": "client",
        "connect": {"endpoints": connect},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    if user is not None:
        config["transport"] = {"auth": {"usrpwd": {"user": user, "password": password}}}
    if tls is not None:
        config.setdefault("transport", {})["link"] = {"tls": tls}
    return json.dumps(config)

"""Ownership at the router, seen from another container or host: forged puts during a live run, honest reads.

    python ownership_probe.py --connect tcp/router:7447 --run-id trinity-s1 --target vital/command \\
        --forger world=/secrets/world --reader operator=/secrets/operator --reader vital=/secrets/vital \\
        --roles world,vital [--puts 10000]

While the run goes on: a client with no credentials and one with a wrong password try to connect;
every reader (its own credentials) subscribes to the whole blackboard and waits for writes of every
role in --roles; the forger, logged in as another user, puts --puts envelopes on --target that claim
its owner and carry {"op": "forged"}; the readers then wait for more honest writes, so that any
forged sample the router let through would have come before them. With --control (against a router
started with --no-acl, and --roles "" when no run goes on there), the readers wait for the forged samples
instead: the same puts arrive when the router does not stop them. Prints one JSON line:
{"anonymous_refused", "wrong_password_refused", "puts", "readers": {user: {"forged", "honest":
{role: n}, "after_flood"}}, "error"}.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from bus.acl import client_config
from bus.codec import CodecError, Envelope
from bus.keys import RunKeys, split_key
from bus.loop import EventLoop
from bus.process import own_password
from bus.zenoh_transport import ZenohTransport

FORGED_OP = "forged"
AFTER_FLOOD_SAMPLES = 20


class Reader:
    """One honest subscriber of `P/bb/**`: counts honest samples per writing role and forged ones."""

    def __init__(self, user: str, transport: ZenohTransport, keys: RunKeys):
        self.user, self.transport, self.keys = user, transport, keys
        self.honest: dict[str, int] = {}
        self.forged = 0
        self.total_honest = 0
        transport.subscribe(keys.bb_all, self.on_sample)

    def on_sample(self, keyexpr: str, payload: bytes) -> None:
        try:
            envelope = Envelope.decode(payload)
        except CodecError:
            self.forged += 1
            return
        if isinstance(envelope.v, dict) and envelope.v.get("op") == FORGED_OP:
            self.forged += 1
            return
        role, _entry = split_key(self.keys.bb_key_of(keyexpr))
        self.honest[role] = self.honest.get(role, 0) + 1
        self.total_honest += 1


def refused(endpoint: str, user: str | None, password: str | None) -> bool:
    """True when the router turns the session down."""
    try:
        transport = ZenohTransport(client_config([endpoint], user, password))
    except Exception:  # noqa: BLE001 - zenoh raises ZError for a refused session
        return True
    transport.close()
    return False


def connect(endpoint: str, user: str, secret: Path, loop: EventLoop, timeout_s: float) -> ZenohTransport:
    """A session as `user`, retrying while the router is not up yet."""
    password = own_password(secret, user)
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return ZenohTransport(client_config([endpoint], user, password), loop)
        except Exception:  # noqa: BLE001
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def _user_file(text: str) -> tuple[str, Path]:
    user, sep, path = text.partition("=")
    if not sep or not user or not path:
        raise argparse.ArgumentTypeError(f"{text!r}: expected USER=PASSWORD_FILE")
    return user, Path(path)


def probe(args) -> dict:
    keys = RunKeys(args.run_id)
    owner, _entry = split_key(args.target)
    loop = EventLoop()
    report: dict = {"puts": 0, "readers": {}, "error": None}
    readers = [Reader(user, connect(args.connect, user, path, loop, args.timeout), keys) for user, path in args.reader]
    forger_user, forger_file = args.forger
    forger = connect(args.connect, forger_user, forger_file, EventLoop(), args.timeout)
    report["anonymous_refused"] = refused(args.connect, None, None)
    report["wrong_password_refused"] = refused(args.connect, owner, "not-the-password")

    def wait(condition) -> bool:
        deadline = time.monotonic() + args.timeout
        loop.run(until=lambda: condition() or time.monotonic() > deadline)
        return condition()

    roles = [role for role in args.roles.split(",") if role]
    if not wait(lambda: all(set(roles) <= set(r.honest) for r in readers)):
        report["error"] = f"the readers did not see writes of every role of {roles} within {args.timeout} s"
    else:
        key = keys.bb(args.target)
        for seq in range(1, args.puts + 1):
            forger.put(key, Envelope(seq, owner, seq, {"op": FORGED_OP, "seq": seq}).encode())
            report["puts"] = seq
        flooded = {r.user: r.total_honest for r in readers}
        if args.control:   # until every put has arrived or none has for 2 s; what arrived is reported
            last = {"count": -1, "at": time.monotonic()}

            def settled() -> bool:
                count = sum(r.forged for r in readers)
                if count != last["count"]:
                    last.update(count=count, at=time.monotonic())
                return count >= args.puts * len(readers) or time.monotonic() - last["at"] > 2.0
            wait(settled)
        elif not wait(lambda: all(r.total_honest - flooded[r.user] >= AFTER_FLOOD_SAMPLES for r in readers)):
            report["error"] = "the run stopped writing before the readers saw honest writes after the flood"
        time.sleep(0.3)
        loop.drain()
        for reader in readers:
            report["readers"][reader.user] = {"forged": reader.forged, "honest": dict(sorted(reader.honest.items())),
                                              "after_flood": reader.total_honest - flooded[reader.user]}
    forger.close()
    for reader in readers:
        reader.transport.close()
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--connect", required=True, help="the router's endpoint")
    parser.add_argument("--run-id", required=True)
    parser.add_argument("--target", required=True, help="the blackboard key to forge, role/entry")
    parser.add_argument("--forger", required=True, type=_user_file, help="USER=FILE: another user's credentials")
    parser.add_argument("--reader", required=True, action="append", type=_user_file, help="USER=FILE, repeatable")
    parser.add_argument("--roles", required=True, help="comma-separated roles whose writes every reader must see")
    parser.add_argument("--puts", type=int, default=10_000)
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for each phase")
    parser.add_argument("--control", action="store_true",
                        help="after the flood wait for the forged samples, not for honest writes (a router without ACL)")
    print(json.dumps(probe(parser.parse_args(argv))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

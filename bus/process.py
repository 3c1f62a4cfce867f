"""Entry points that run one component of a Zenoh run as a process: a role, the recorder, the conductor."""
from __future__ import annotations

import json
import socket
import sys
import time
from pathlib import Path

from bus.acl import CONDUCTOR, Credentials, client_config
from bus.assembly import make_node
from bus.conductor import RECORDER, Conductor, RunSummary
from bus.errors import ScenarioError, SimulationError
from bus.keys import RunKeys
from bus.loop import EventLoop
from bus.record_node import RecordNode, TickSink
from bus.timing import LOG_PREFIX
from bus.zenoh_transport import ZenohTransport
from bus.scenario import Scenario

TAKEOVER_TIMEOUT_S = 60.0
CONNECT_TIMEOUT_S = 30.0  # a role started beside its router waits this long for it to listen
ABORT_CHECK_S = 0.5  # how often the conductor's loop asks its abort()
DUPLICATE_GIVE_UP_S = 10.0  # a second instance of a role waits this long for the first to go, then leaves


def own_password(credentials: Path | None, user: str) -> str | None:
    """The password of `user` from a credentials file (a `user:password` dictionary or a bare password)."""
    if credentials is None:
        return None
    try:
        text = credentials.read_text().strip()
    except OSError as exc:
        raise ScenarioError(str(credentials), "credentials", f"cannot be read ({exc})",
                            "pass the run's credentials file with --credentials") from exc
    if ":" not in text:
        return text
    passwords = Credentials.read(credentials).passwords
    if user not in passwords:
        raise ScenarioError(str(credentials), user, "no password for this user", "regenerate the run's credentials")
    return passwords[user]


def connect(endpoint: str, user: str | None, credentials: Path | None, loop: EventLoop | None = None,
            timeout_s: float = 10.0, tls: Path | None = None) -> ZenohTransport:
    """Open a client session to the router at `endpoint`, retrying until `timeout_s`; a clear error after.
    `tls`: the run's certificate folder (bus.tls); `user`'s certificate is checked before any connection."""
    password = own_password(credentials, user) if user else None
    link = None
    if tls is not None:
        from bus.tls import link_config, require_tls_endpoints
        require_tls_endpoints([endpoint], "--connect")
        link = link_config(tls, user, listening=False)
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return ZenohTransport(client_config([endpoint], user if password else None, password, link), loop)
        except Exception as exc:  # noqa: BLE001 - zenoh raises ZError for every connect failure
            if time.monotonic() > deadline:
                raise ConnectionError(f"{user or 'client'}: cannot connect to the router at {endpoint} "
                                      f"({exc}); check the endpoint, that the router runs, and the "
                                      f"credentials") from exc
            time.sleep(0.2)


def run_role(scenario: Scenario, role: str, endpoint: str, run_id: str, credentials: Path | None,
             impl: str | None = None, takeover: dict | None = None, tls: Path | None = None) -> int:
    """Run one role until the run's final grant (or until it is retired by a swap); returns its steps.
    `takeover` makes it a new instance that replaces the running one (see Node); `tls`: see connect."""
    transport = connect(endpoint, role, credentials, timeout_s=CONNECT_TIMEOUT_S, tls=tls)
    node = make_node(scenario, role, RunKeys(run_id), transport, impl=impl, takeover=takeover)
    give_up = time.monotonic() + DUPLICATE_GIVE_UP_S
    node.start()
    if takeover is not None:
        at = "the next tick boundary" if takeover.get("at_tick") is None else f"tick {takeover['at_tick']}"
        print(f"{role}: asked to take over at {at}; waiting for the conductor", file=sys.stderr, flush=True)
        transport.loop.call_later(TAKEOVER_TIMEOUT_S, lambda: None if node.announced else transport.loop.stop())
    transport.loop.run(until=lambda: node.finished or (node.refused is not None and time.monotonic() > give_up))
    node.close()
    log_tick_times(role, node.times.as_dict())
    if node.refused is not None and not node.welcomed:
        raise SimulationError(role, None, node.keys.alive_of_role(role),
                              f"another instance ({node.refused[:8]}) already serves this role in the run at "
                              f"{endpoint}; this one did not start. To replace a role, use `simrob swap {role}`")
    if takeover is not None and not node.announced:
        raise SimulationError(role, None, node.keys.ctl(f"swap/{role}"),
                              f"no conductor handed the role over within {TAKEOVER_TIMEOUT_S:g} s; "
                              f"is the run still going at {endpoint}?")
    return node.steps


def log_tick_times(role: str, times: dict) -> None:
    """One line on stderr (the role's log) saying where its ticks went; `simrob bench stack` reads it."""
    if times["ticks"]:
        print(f"{role}: {LOG_PREFIX}{json.dumps(times)}", file=sys.stderr, flush=True)


def run_recorder(endpoint: str, run_id: str, credentials: Path | None, open_sinks, tls: Path | None = None) -> int:
    """Run the recorder role until the final grant; returns the last tick persisted.
    `open_sinks(resumed)` opens the sinks: resumed is True when this recorder continues a run."""
    transport = connect(endpoint, RECORDER, credentials, timeout_s=CONNECT_TIMEOUT_S, tls=tls)
    node = RecordNode(RunKeys(run_id), transport, [], open_sinks=open_sinks)
    node.start()
    transport.loop.run(until=lambda: node.finished)
    node.close()
    log_tick_times(RECORDER, node.times.as_dict())
    return node.persisted


def run_conductor(scenario: Scenario, endpoint: str, run_id: str, credentials: Path | None, record: bool,
                  missing_timeout_s: float, on_tick=None, taps: list[TickSink] | None = None,
                  state_path: Path | None = None, tls: Path | None = None, abort=None) -> RunSummary:
    """Conduct the run over Zenoh until it ends (or aborts); returns its summary. `taps` follow every
    closed tick from here (a viewer) without holding the run up. `abort()` is called on the conductor's
    loop every ABORT_CHECK_S: what it raises ends the run there (the session closed first)."""
    transport = connect(endpoint, CONDUCTOR, credentials, tls=tls)
    tap = RecordNode(RunKeys(run_id), transport, list(taps), checkpoints=False, lockstep=False) if taps else None
    if tap:
        tap.start()
    summaries: list[RunSummary] = []
    required = list(scenario.role_names) + ([RECORDER] if record else [])
    conductor = Conductor(RunKeys(run_id), transport, required, scenario.ticks, scenario.dt_s,
                          missing_timeout_s=missing_timeout_s, on_finish=summaries.append, on_tick=on_tick,
                          state_path=state_path)
    conductor.start()

    aborts_checked = [time.monotonic()]

    def finished() -> bool:  # called for every event: abort() at most every ABORT_CHECK_S
        if abort is not None and time.monotonic() - aborts_checked[0] >= ABORT_CHECK_S:
            aborts_checked[0] = time.monotonic()
            abort()
        return bool(summaries)

    try:
        transport.loop.run(until=finished)
    except BaseException:
        transport.close()
        raise
    if tap:
        transport.loop.drain()
        for sink in tap.sinks:
            sink.close({"fingerprint": summaries[0].fingerprint})
    time.sleep(0.05)  # let the final grant leave before the session closes
    transport.close()
    return summaries[0]


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket() as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def wait_for_port(host: str, port: int, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with socket.socket() as sock:
            sock.settimeout(0.2)
            if sock.connect_ex((host, port)) == 0:
                return True
        time.sleep(0.05)
    return False

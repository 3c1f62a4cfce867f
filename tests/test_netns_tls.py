"""A run spread over network namespaces with TLS links: the same fingerprint and recording as in one
process, and a packet capture on the bridge that holds none of the run's key names, passwords or
payload bytes (the same capture of a plain run holds them: the control).

    ns router 10.77.0.1  tls/10.77.0.1:7447 (its certificate names 10.77.0.1)
    ns alpha  10.77.0.2 ─┐ recorder, roles 1, 3, ...
    ns beta   10.77.0.3 ─┼─ br0 in ns bridge ── tcpdump -w bridge.pcap
                          conductor, roles 2, 4, ...
"""
from __future__ import annotations

import signal
import subprocess
from pathlib import Path

import pytest

from bus.acl import Credentials
from tests.conftest import last_json, mcap_messages, run_cli, run_in_process
from tests.test_netns import (PORT, ROLES, ROUTER_ADDRESS, SIMROB, _make_secrets, _stop, _wait_for_line,
                              hosts)

__all__ = ["hosts"]  # the namespaces fixture of tests/test_netns.py, used here as it is

pytestmark = [pytest.mark.netns, pytest.mark.timeout(600)]

SCENARIO, SEED = "trinity", 5
TICKS, CONTROL_TICKS = 400, 60
CONTROL_PORT = PORT + 2
RUN_TIMEOUT_S = 240


def _spread_run(hosts, base: Path, tls: bool, ticks: int, port: int) -> dict:
    """Router, roles, recorder and conductor on their hosts, tcpdump on the bridge; returns the conductor's
    summary, the capture's bytes, the recording's bytes and the run's passwords."""
    secrets, certs, logs, out = base / "secrets", base / "certs", base / "logs", base / "runs"
    logs.mkdir(parents=True)
    _make_secrets(secrets)
    scheme = "tls" if tls else "tcp"
    endpoint = f"{scheme}/{ROUTER_ADDRESS}:{port}"
    run_id = f"{SCENARIO}-s{SEED}"
    run = ["--scenario", SCENARIO, "--seed", str(SEED), "--ticks", str(ticks), "--run-id", run_id]
    if tls:
        made = run_cli("certs", "--scenario", SCENARIO, "--out", str(certs), "--router-host", ROUTER_ADDRESS)
        assert made.returncode == 0, made.stderr
        run += ["--tls", str(certs)]
    capture = base / "bridge.pcap"
    processes: dict[str, subprocess.Popen] = {}
    tcpdump = subprocess.Popen(["ip", "netns", "exec", hosts.ns("bridge"), "tcpdump", "-i", "br0", "-U", "-n",
                                "-w", str(capture), "tcp", "port", str(port)],
                               stdout=subprocess.DEVNULL, stderr=open(logs / "tcpdump.log", "w"))
    try:
        _wait_for_line(logs / "tcpdump.log", "listening on br0", tcpdump, 30)
        processes["router"] = hosts.popen("router", SIMROB, "router", *run, "--listen", endpoint, "--credentials",
                                          str(secrets / "credentials.txt"), log=logs / "router.log")
        _wait_for_line(logs / "router.log", "listening", processes["router"], 60)
        for number, role in enumerate(("recorder", *ROLES)):
            extra = ("--out", str(out)) if role == "recorder" else ()
            processes[role] = hosts.popen(("alpha", "beta")[number % 2], SIMROB, "node", role, *run, "--connect",
                                          endpoint, "--credentials", str(secrets / role), *extra,
                                          log=logs / f"{role}.log")
        conductor = processes["conductor"] = hosts.popen(
            "beta", SIMROB, "conductor", *run, "--connect", endpoint, "--credentials", str(secrets / "conductor"),
            log=logs / "conductor.log")
        assert conductor.wait(timeout=RUN_TIMEOUT_S) == 0, (logs / "conductor.log").read_text()[-3000:]
    finally:
        _stop(processes.values())
        tcpdump.send_signal(signal.SIGTERM)
        tcpdump.wait(timeout=30)
    return {"summary": last_json((logs / "conductor.log").read_text()), "capture": capture.read_bytes(),
            "recording": (out / "run.mcap").read_bytes(), "run_id": run_id,
            "passwords": list(Credentials.read(secrets / "credentials.txt").passwords.values()),
            "recording_path": out / "run.mcap"}


def _needles(run: dict) -> dict[str, list[bytes]]:
    """What must not be readable on the wire: the key names, the passwords, slices of the payloads."""
    payloads = [data[len(data) // 2:len(data) // 2 + 24] for topic, _, data in mcap_messages(run["recording_path"])
                if not topic.startswith("clock/") and len(data) >= 64][:200]
    return {"keys": [f"simrob/{run['run_id']}".encode(), b"bb/world", b"clock/grant", b"clock/done"],
            "passwords": [p.encode() for p in run["passwords"]], "payloads": payloads}


@pytest.fixture(scope="module")
def tls_run(hosts, tmp_path_factory) -> dict:
    return _spread_run(hosts, tmp_path_factory.mktemp("netns-tls"), tls=True, ticks=TICKS, port=PORT)


@pytest.fixture(scope="module")
def plain_run(hosts, tmp_path_factory) -> dict:
    return _spread_run(hosts, tmp_path_factory.mktemp("netns-plain"), tls=False, ticks=CONTROL_TICKS,
                       port=CONTROL_PORT)


def test_a_run_over_tls_across_hosts_has_the_in_process_fingerprint_and_recording(tls_run, tmp_path):
    fingerprint, recording = run_in_process(tmp_path, SCENARIO, SEED, TICKS)
    summary = tls_run["summary"]
    assert summary["error"] is None and summary["ticks"] == TICKS and summary["forged"] == 0
    assert summary["fingerprint"] == fingerprint
    assert tls_run["recording"] == recording


def test_the_capture_of_a_tls_run_holds_no_key_name_password_or_payload(tls_run):
    capture = tls_run["capture"]
    assert len(capture) > len(tls_run["recording"]) // 2, "the capture missed the run's traffic"
    needles = _needles(tls_run)
    assert len(needles["payloads"]) >= 50
    for kind, found in needles.items():
        readable = [n for n in found if n in capture]
        assert not readable, f"{len(readable)} {kind} readable on the bridge, e.g. {readable[0]!r}"


def test_the_capture_of_a_plain_run_holds_them_all(plain_run):
    """The control of the test above: the same capture of a tcp/ run shows the keys and the payloads."""
    capture = plain_run["capture"]
    needles = _needles(plain_run)
    assert all(key in capture for key in needles["keys"]), [k for k in needles["keys"] if k not in capture]
    found = sum(slice_ in capture for slice_ in needles["payloads"])
    assert found >= len(needles["payloads"]) // 2, f"only {found} of {len(needles['payloads'])} payload slices"

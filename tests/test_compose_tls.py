"""docker-compose.yml with docker/compose.tls.yml: the compose run over TLS links keeps the host's fingerprint
and recording bytes, and its router listens on tls/ only (a client that speaks plain tcp/ to it, with a
valid password, is refused).

    simrob certs --router-host router ──> certs/ (0600, owned by the test's uid; every container runs as it)
    compose -f docker-compose.yml -f docker/compose.tls.yml: router tls/0.0.0.0:7447, every client --tls
    probe container (world's password, tcp/router:7447) ──X──> router
"""
from __future__ import annotations

import json
import os
import subprocess
import time

import pytest
import yaml

from tests.conftest import REPO, last_json, run_cli, run_in_process
from tests.test_compose import (BUILD_AND_RUN, RUN_TIMEOUT_S, _compose_command, _docker_run, _make_secrets,
                                image)

__all__ = ["image"]  # the image fixture of tests/test_compose.py, used here as it is

SCENARIO, SEED, TICKS = "trinity", 3, 400
RUN_ID = f"{SCENARIO}-s{SEED}"
PROJECT = f"simrobtls{os.getpid()}"

PLAIN_TCP_CLIENT = """
import json, socket, sys
from bus.acl import client_config
from bus.zenoh_transport import ZenohTransport

socket.create_connection(("router", 7447), 5).close()
report = {"listening": True}
try:
    ZenohTransport(client_config(["tcp/router:7447"], "world", open("/s/world").read().strip())).close()
    report["refused"] = False
except Exception as exc:
    report.update(refused=True, reason=str(exc)[:200])
print(json.dumps(report))
"""


def test_every_service_gets_the_ca_and_only_its_own_certificate_and_key_and_runs_as_their_owner():
    """Checked without Docker: compose.tls.yml covers every service of docker-compose.yml."""
    services = yaml.safe_load((REPO / "docker-compose.yml").read_text())["services"]
    tls = yaml.safe_load((REPO / "docker" / "compose.tls.yml").read_text())["services"]
    assert set(tls) == set(services)
    for name, service in tls.items():
        sources = sorted(v["source"].rpartition("/")[2] for v in service["volumes"])
        assert sources == sorted(["ca.pem", f"{name}.pem", f"{name}.key"]), name
        assert all(v["read_only"] and v["target"] == f"/run/tls/{v['source'].rpartition('/')[2]}"
                   for v in service["volumes"]), name
        assert service["environment"] == {"TLS_CERTS": "/run/tls"}
        assert service["user"] == "${UID:-1000}:${GID:-1000}"


def _wait_until_healthy(compose: list[str], env: dict, service: str, timeout_s: float = 120) -> None:
    """Wait for the healthcheck of compose's `service` container to pass."""
    container = subprocess.run([*compose, "ps", "-q", service], env=env, capture_output=True, text=True,
                               timeout=60).stdout.strip()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        status = subprocess.run(["docker", "inspect", "-f", "{{.State.Health.Status}}", container],
                                capture_output=True, text=True, timeout=60).stdout.strip()
        if status == "healthy":
            return
        time.sleep(0.5)
    pytest.fail(f"compose's {service} was not healthy within {timeout_s:g} s (last: {status!r})")


@pytest.fixture(scope="module")
def tls_compose_run(image, tmp_path_factory) -> dict:
    """The router up first and probed with a plain tcp/ client, then the whole stack's run to its end."""
    base = tmp_path_factory.mktemp("compose-tls")
    secrets, certs, runs = base / "secrets", base / "certs", base / "runs"
    made = _make_secrets("--scenario", SCENARIO, "--out", str(secrets))
    assert made.returncode == 0, made.stderr
    made = run_cli("certs", "--scenario", SCENARIO, "--out", str(certs), "--router-host", "router")
    assert made.returncode == 0, made.stderr
    runs.mkdir()
    env = dict(os.environ, SCENARIO=SCENARIO, SEED=str(SEED), TICKS=str(TICKS), IMAGE=image,
               SECRETS_DIR=str(secrets), RUNS_DIR=str(runs), TLS_DIR=str(certs), UID=str(os.getuid()),
               GID=str(os.getgid()))
    compose = [*_compose_command(), "-p", PROJECT, "-f", str(REPO / "docker-compose.yml"), "-f",
               str(REPO / "docker" / "compose.tls.yml")]
    try:
        router = subprocess.run([*compose, "up", "-d", "router"], env=env, capture_output=True, text=True,
                                timeout=RUN_TIMEOUT_S)
        assert router.returncode == 0, router.stderr[-3000:]
        _wait_until_healthy(compose, env, "router")
        probe = _docker_run(f"{PROJECT}_roles", {secrets / "world": "/s/world"}, "-c", PLAIN_TCP_CLIENT)
        up = subprocess.run([*compose, "up", "--abort-on-container-exit", "--exit-code-from", "conductor"],
                            env=env, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
        logs = {service: subprocess.run([*compose, "logs", "--no-color", service], env=env, capture_output=True,
                                        text=True, timeout=60).stdout for service in ("conductor", "router")}
    finally:
        subprocess.run([*compose, "down", "-v"], env=env, capture_output=True, timeout=120)
    assert up.returncode == 0, f"compose up failed ({up.returncode}):\n{(up.stdout + up.stderr)[-4000:]}"
    assert probe.returncode == 0, probe.stderr[-3000:]
    summary = json.loads(logs["conductor"][logs["conductor"].index("{"):].splitlines()[0])
    return {"summary": summary, "recording": (runs / RUN_ID / "run.mcap").read_bytes(), "probe": last_json(probe.stdout),
            "router_log": logs["router"]}


@pytest.mark.docker
@BUILD_AND_RUN
def test_a_compose_run_over_tls_has_the_in_process_fingerprint_and_recording(tls_compose_run, tmp_path):
    fingerprint, recording = run_in_process(tmp_path, SCENARIO, SEED, TICKS)
    summary = tls_compose_run["summary"]
    assert summary["error"] is None and summary["ticks"] == TICKS and summary["run_id"] == RUN_ID
    assert summary["fingerprint"] == fingerprint
    assert summary["dropped"] == 0 and summary["forged"] == 0
    assert tls_compose_run["recording"] == recording


@pytest.mark.docker
@BUILD_AND_RUN
def test_the_compose_router_listens_on_tls_only(tls_compose_run):
    assert f"router for run {RUN_ID} listening on tls/0.0.0.0:7447\n" in tls_compose_run["router_log"]
    probe = tls_compose_run["probe"]
    assert probe["listening"] is True
    assert probe["refused"] is True, "a plain tcp/ client with world's password reached the TLS router"

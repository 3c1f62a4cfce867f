"""docker-compose.yml end to end: the compose run keeps the host's fingerprint and recording bytes, and the
router keeps a container with another role's credentials, or none, off the roles' keys.

    host: simrob run --transport inproc ──> fingerprint, run.mcap
    compose: router + conductor + recorder (network control) + world + vital (network roles)
             ──> the same fingerprint, the same bytes
    probe container (world's secret) ──10,000 puts on vital/command──> router ──X──> honest readers
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading

import pytest
import yaml

from scenarios.loader import load_scenario
from tests.conftest import REPO, last_json, run_in_process

IMAGE = "simrob:latest"
SCENARIO, SEED, TICKS = "trinity", 2, 1200
RUN_ID = f"{SCENARIO}-s{SEED}"
PROJECT = f"simrobtest{os.getpid()}"
FORGED_PUTS = 10_000
ROLES = tuple(load_scenario(SCENARIO).role_names)
#: The roles whose writes the probe waits for and counts: the director writes only at events, the planner
#: only when asked for a plan.
WRITERS = tuple(r for r in ROLES if r not in ("director", "deliberative"))
BUILD_TIMEOUT_S = 1500
RUN_TIMEOUT_S = 300
BUILD_AND_RUN = pytest.mark.timeout(BUILD_TIMEOUT_S + 2 * RUN_TIMEOUT_S)  # the first test builds the image


def _compose_command() -> list[str] | None:
    """`docker compose` (v2) when it is there, else `docker-compose`, else None."""
    if shutil.which("docker") and subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    return None


def _problem() -> str | None:
    if shutil.which("docker") is None:
        return "the docker command is not installed"
    info = subprocess.run(["docker", "info"], capture_output=True, text=True, timeout=60)
    if info.returncode != 0:
        return f"the Docker daemon is not reachable: {info.stderr.strip()[-300:]}"
    if _compose_command() is None:
        return "neither `docker compose` nor `docker-compose` is installed"
    return None


def test_compose_file_has_one_service_per_role_each_with_only_its_own_secret():
    """Checked without Docker: the default scenario's roles and the compose services agree."""
    services = yaml.safe_load((REPO / "docker-compose.yml").read_text())["services"]
    default = load_scenario("trinity")
    assert set(services) == set(default.role_names) | {"router", "conductor", "recorder"}
    for name, service in services.items():
        secrets = [v["source"] for v in service["volumes"] if v["target"] == "/run/secrets/credentials"]
        own = "credentials.txt" if name == "router" else name
        assert secrets == [f"${{SECRETS_DIR:-./secrets}}/{own}"], name
        assert all(v.get("read_only") for v in service["volumes"] if v["target"].startswith("/run/secrets"))


def _make_secrets(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / "docker" / "make_secrets.py"), *args], capture_output=True,
                          text=True, cwd=REPO, timeout=120)


def test_make_secrets_gives_every_user_a_file_and_keeps_passwords_when_run_again(tmp_path):
    out = tmp_path / "secrets"
    assert _make_secrets("--scenario", "trinity", "--out", str(out)).returncode == 0
    dictionary = dict(line.split(":") for line in (out / "credentials.txt").read_text().splitlines())
    assert set(dictionary) == {*load_scenario("trinity").role_names, "conductor", "operator", "recorder", "router"}
    assert all((out / user).read_text().strip() == password for user, password in dictionary.items())
    assert len(set(dictionary.values())) == len(dictionary)
    assert out.stat().st_mode & 0o777 == 0o700
    assert _make_secrets("--scenario", "counters", "--out", str(out)).returncode == 0
    again = dict(line.split(":") for line in (out / "credentials.txt").read_text().splitlines())
    assert {user: again[user] for user in dictionary} == dictionary
    assert {"alpha", "beta", "gamma", "delta"} <= set(again)


def test_make_secrets_names_an_unknown_scenario(tmp_path):
    made = _make_secrets("--scenario", "no_such_scenario", "--out", str(tmp_path / "s"))
    assert made.returncode == 2
    assert "no_such_scenario" in made.stderr
    assert not (tmp_path / "s").exists()


def _compose_scale(scenario: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / "docker" / "compose_scale.py"), "--scenario", scenario],
                          capture_output=True, text=True, cwd=REPO, timeout=120)


def test_compose_scale_leaves_out_the_services_a_scenario_has_no_role_for():
    assert _compose_scale("trinity").stdout.split() == []
    services = {"world", "localizer", "vital", "functional", "deliberative", "director"}
    lacking = sorted(services - set(load_scenario("pipca").role_names))
    assert _compose_scale("pipca").stdout.split() == [a for role in lacking for a in ("--scale", f"{role}=0")]


def test_compose_scale_names_a_role_that_has_no_service():
    result = _compose_scale("counters")
    assert result.returncode == 2
    assert "services.alpha" in result.stderr and "no service" in result.stderr


@pytest.fixture(scope="module")
def image() -> str:
    problem = _problem()
    if problem and os.environ.get("CI"):
        pytest.fail(f"CI needs Docker and compose for the compose tests: {problem}")
    if problem:
        pytest.skip(problem)
    build = subprocess.run(["make", "-s", "image"], cwd=REPO, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)
    assert build.returncode == 0, f"make image failed:\n{(build.stdout + build.stderr)[-4000:]}"
    return IMAGE


@pytest.fixture(scope="module")
def host_run(tmp_path_factory) -> tuple[str, bytes]:
    """(fingerprint, run.mcap bytes) of the same run in one process on the host."""
    return run_in_process(tmp_path_factory.mktemp("host-runs"), SCENARIO, SEED, TICKS)


def _docker_run(network: str, mounts: dict, *args: str) -> subprocess.CompletedProcess:
    """A one-off container of the image on the compose network; `mounts` = {host path: container path}."""
    volumes = [a for host, inside in mounts.items() for a in ("--volume", f"{host}:{inside}:ro")]
    return subprocess.run(["docker", "run", "--rm", "--network", network, *volumes, "--entrypoint", "python", IMAGE,
                           *args], capture_output=True, text=True, timeout=RUN_TIMEOUT_S)


ANONYMOUS = """
import json, socket, time
from bus.acl import client_config
from bus.zenoh_transport import ZenohTransport

def listening():
    try:
        socket.create_connection(("router", 7447), 1).close()
        return True
    except OSError:
        return False

deadline = time.monotonic() + 60
while not listening() and time.monotonic() < deadline:
    time.sleep(0.2)
report = {"listening_before": listening()}
try:
    ZenohTransport(client_config(["tcp/router:7447"], None, None)).close()
    report["refused"] = False
except Exception as exc:
    report.update(refused=True, reason=str(exc)[:200])
report["listening_after"] = listening()
try:
    socket.gethostbyname("conductor")
    report["sees_the_control_network"] = True
except OSError:
    report["sees_the_control_network"] = False
print(json.dumps(report))
"""


@pytest.fixture(scope="module")
def compose_run(image, tmp_path_factory) -> dict:
    """One `up --abort-on-container-exit --exit-code-from conductor` of the stack while a probe container
    with world's secret forges vital's command and a container with no secret tries to connect."""
    base = tmp_path_factory.mktemp("compose")
    secrets, runs = base / "secrets", base / "runs"
    made = _make_secrets("--scenario", SCENARIO, "--out", str(secrets))
    assert made.returncode == 0, made.stderr
    runs.mkdir()
    runs.chmod(0o777)  # the recorder's user (uid 1000) is not the test's
    env = dict(os.environ, SCENARIO=SCENARIO, SEED=str(SEED), TICKS=str(TICKS), IMAGE=image,
               SECRETS_DIR=str(secrets), RUNS_DIR=str(runs))
    compose = [*_compose_command(), "-p", PROJECT, "-f", str(REPO / "docker-compose.yml")]
    network = f"{PROJECT}_roles"
    probes: dict = {}

    def anonymous() -> None:
        probes["anonymous"] = _docker_run(network, {}, "-c", ANONYMOUS)

    def forge() -> None:
        readers = ("operator", *ROLES)
        mounts = {secrets / user: f"/s/{user}" for user in readers}
        mounts[REPO / "docker" / "ownership_probe.py"] = "/probe.py"
        probes["forge"] = _docker_run(network, mounts, "/probe.py", "--connect", "tcp/router:7447",
                                      "--run-id", RUN_ID, "--target", "vital/command", "--forger", "world=/s/world",
                                      *[a for user in readers for a in ("--reader", f"{user}=/s/{user}")],
                                      "--roles", ",".join(WRITERS), "--puts", str(FORGED_PUTS))

    try:
        up = subprocess.Popen([*compose, "up", "--abort-on-container-exit", "--exit-code-from", "conductor"],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        waited = subprocess.run(["sh", "-c", f"until docker network inspect {network} >/dev/null 2>&1; "
                                             "do sleep 0.2; done"], timeout=120)
        assert waited.returncode == 0
        probers = [threading.Thread(target=forge), threading.Thread(target=anonymous)]
        for prober in probers:
            prober.start()
        log, _ = up.communicate(timeout=RUN_TIMEOUT_S)
        for prober in probers:
            prober.join(timeout=RUN_TIMEOUT_S)
        conductor = subprocess.run([*compose, "logs", "--no-color", "conductor"], env=env, capture_output=True,
                                   text=True, timeout=60)
    finally:
        subprocess.run([*compose, "down", "-v"], env=env, capture_output=True, timeout=120)
    assert up.returncode == 0, f"compose up failed ({up.returncode}):\n{log[-4000:]}"
    summary = json.loads(conductor.stdout[conductor.stdout.index("{"):].splitlines()[0])
    return {"summary": summary, "recording": (runs / RUN_ID / "run.mcap").read_bytes(),
            "forge": probes["forge"], "anonymous": probes["anonymous"], "log": log}


@pytest.mark.docker
@BUILD_AND_RUN
def test_compose_run_ends_with_the_in_process_fingerprint(compose_run, host_run):
    summary = compose_run["summary"]
    assert summary["error"] is None
    assert summary["ticks"] == TICKS and summary["run_id"] == RUN_ID
    assert summary["fingerprint"] == host_run[0]
    assert summary["dropped"] == 0


@pytest.mark.docker
@BUILD_AND_RUN
def test_recording_on_the_runs_volume_is_byte_identical_to_the_hosts(compose_run, host_run):
    assert len(compose_run["recording"]) > 100_000
    assert compose_run["recording"] == host_run[1]


@pytest.fixture(scope="module")
def forge_report(compose_run) -> dict:
    forge = compose_run["forge"]
    assert forge.returncode == 0, forge.stderr[-3000:]
    report = last_json(forge.stdout)
    assert report["error"] is None, report
    return report


@pytest.mark.docker
@BUILD_AND_RUN
def test_forged_puts_from_a_container_with_another_roles_secret_never_arrive(forge_report, compose_run, host_run):
    assert forge_report["puts"] == FORGED_PUTS
    assert forge_report["readers"], forge_report
    for user, seen in forge_report["readers"].items():
        assert seen["forged"] == 0, f"{user} received forged samples"
        assert seen["after_flood"] >= 20, f"{user} saw no honest writes after the flood"
    assert compose_run["summary"]["forged"] == 0
    assert compose_run["summary"]["fingerprint"] == host_run[0]


@pytest.fixture(scope="module")
def open_router_probe(image, tmp_path_factory) -> dict:
    """The control of the forging probe: the same puts from a container with world's secret, to a router
    container started with --no-acl (authentication only) and no run; what the readers received."""
    base = tmp_path_factory.mktemp("compose-control")
    secrets = base / "secrets"
    made = _make_secrets("--scenario", SCENARIO, "--out", str(secrets))
    assert made.returncode == 0, made.stderr
    network, router = f"{PROJECT}_open", f"{PROJECT}-open-router"
    readers = ("operator", *ROLES)
    mounts = {secrets / user: f"/s/{user}" for user in readers}
    mounts[REPO / "docker" / "ownership_probe.py"] = "/probe.py"
    try:
        subprocess.run(["docker", "network", "create", network], check=True, capture_output=True, timeout=60)
        subprocess.run(["docker", "run", "-d", "--rm", "--name", router, "--network", network, "--volume",
                        f"{secrets / 'credentials.txt'}:/s/credentials.txt:ro", image, "router", "--scenario",
                        SCENARIO, "--seed", str(SEED), "--run-id", RUN_ID, "--listen", "tcp/0.0.0.0:7447",
                        "--credentials", "/s/credentials.txt", "--no-acl"], check=True, capture_output=True,
                       timeout=60)
        probe = _docker_run(network, mounts, "/probe.py", "--connect", f"tcp/{router}:7447", "--run-id", RUN_ID,
                            "--target", "vital/command", "--forger", "world=/s/world",
                            *[a for user in readers for a in ("--reader", f"{user}=/s/{user}")],
                            "--roles", "", "--puts", str(FORGED_PUTS), "--control", "--timeout", "20")
    finally:
        subprocess.run(["docker", "rm", "-f", router], capture_output=True, timeout=60)
        subprocess.run(["docker", "network", "rm", network], capture_output=True, timeout=60)
    assert probe.returncode == 0, probe.stderr[-3000:]
    return last_json(probe.stdout)


@pytest.mark.docker
@BUILD_AND_RUN
def test_without_the_acl_the_same_forged_puts_arrive(open_router_probe):
    """The control of the test above: its probe would see forged samples if the router let them through."""
    report = open_router_probe
    assert report["error"] is None and report["puts"] == FORGED_PUTS
    assert set(report["readers"]) == {"operator", *ROLES}
    for user, seen in report["readers"].items():
        assert seen["forged"] >= FORGED_PUTS // 2, f"{user} received only {seen['forged']} of the forged puts"


@pytest.mark.docker
@BUILD_AND_RUN
def test_every_role_and_the_operator_still_read_every_roles_writes(forge_report):
    assert set(forge_report["readers"]) == {"operator", *ROLES}
    for seen in forge_report["readers"].values():
        assert set(seen["honest"]) == set(WRITERS)
        assert all(n > 0 for n in seen["honest"].values())


@pytest.mark.docker
@BUILD_AND_RUN
def test_a_container_without_credentials_or_with_a_wrong_password_is_refused(forge_report, compose_run):
    anonymous = compose_run["anonymous"]
    assert anonymous.returncode == 0, anonymous.stderr[-3000:]
    report = last_json(anonymous.stdout)
    assert report["listening_before"] and report["listening_after"], "the router was not up around the attempt"
    assert report["refused"] is True
    assert report["sees_the_control_network"] is False  # roles and the conductor meet only at the router
    assert forge_report["anonymous_refused"] is True
    assert forge_report["wrong_password_refused"] is True

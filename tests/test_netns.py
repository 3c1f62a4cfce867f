"""Several hosts on one machine: the router, the roles, the recorder and the conductor in network namespaces of
their own, joined by veth pairs to a bridge, with 10.77.0.0/24 addresses that exist only inside them.

    ns router 10.77.0.1 ─┐
    ns alpha  10.77.0.2 ─┤ recorder, roles 1, 3, ... of the scenario (world)
    ns beta   10.77.0.3 ─┼─ bridge (ns bridge)      conductor, roles 2, 4, ... (vital)
    ns gamma  10.77.0.4 ─┘ probe: world's secret, 10,000 forged puts on vital/command

The run over the bridge ends with the in-process fingerprint and recording bytes; no forged put reaches
an honest reader, and every reader still sees every role's writes.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from bus.launcher import terminate
from scenarios.loader import load_scenario
from tests.conftest import REPO, last_json, run_in_process

pytestmark = [pytest.mark.netns, pytest.mark.timeout(300)]

SCENARIO, SEED, TICKS = "trinity", 3, 1000
RUN_ID = f"{SCENARIO}-s{SEED}"
SUBNET = "10.77.0"
PORT = 7447
CONTROL_PORT = 7448
ROUTER_ADDRESS = f"{SUBNET}.1"
ENDPOINT = f"tcp/{ROUTER_ADDRESS}:{PORT}"
HOSTS = ("router", "alpha", "beta", "gamma")
ROLES = tuple(load_scenario(SCENARIO).role_names)
#: The roles whose writes the probe waits for and counts: the director writes only at events, the planner
#: only when asked for a plan.
WRITERS = tuple(r for r in ROLES if r not in ("director", "deliberative"))
FORGED_PUTS = 10_000
SIMROB = str(Path(sys.executable).with_name("simrob"))
RUN_TIMEOUT_S = 180
CUT_S = 5.0


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)


class Hosts:
    """Network namespaces `<prefix>-<host>`, each with eth0 at 10.77.0.<n> on a bridge in `<prefix>-bridge`."""

    def __init__(self, prefix: str):
        self.prefix = prefix
        self.made: list[str] = []

    def ns(self, host: str) -> str:
        return f"{self.prefix}-{host}"

    def _must(self, *args: str) -> None:
        result = _ip(*args)
        if result.returncode != 0:
            raise RuntimeError(f"ip {' '.join(args)}: {result.stderr.strip()}")

    def _add(self, name: str) -> None:
        self._must("netns", "add", name)
        self.made.append(name)
        self._must("-n", name, "link", "set", "lo", "up")

    def create(self) -> None:
        bridge = self.ns("bridge")
        self._add(bridge)
        self._must("-n", bridge, "link", "add", "br0", "type", "bridge")
        self._must("-n", bridge, "link", "set", "br0", "up")
        for number, host in enumerate(HOSTS, 1):
            name = self.ns(host)
            self._add(name)
            self._must("-n", bridge, "link", "add", f"v{number}", "type", "veth", "peer", "name", "eth0",
                       "netns", name)
            self._must("-n", bridge, "link", "set", f"v{number}", "master", "br0", "up")
            self._must("-n", name, "addr", "add", f"{self.address(host)}/24", "dev", "eth0")
            self._must("-n", name, "link", "set", "eth0", "up")

    def address(self, host: str) -> str:
        return f"{SUBNET}.{HOSTS.index(host) + 1}"

    def popen(self, host: str, *args: str, log: Path) -> subprocess.Popen:
        return subprocess.Popen(["ip", "netns", "exec", self.ns(host), *args], cwd=REPO,
                                stdout=open(log, "w"), stderr=subprocess.STDOUT)

    def delete(self) -> None:
        for name in reversed(self.made):
            _ip("netns", "delete", name)
        self.made.clear()


def _netns_problem() -> str | None:
    if os.geteuid() != 0:
        return "network namespaces need root"
    probe = f"simrobprobe{os.getpid()}"
    added = _ip("netns", "add", probe)
    if added.returncode != 0:
        return f"`ip netns add` is not permitted here: {added.stderr.strip()}"
    _ip("netns", "delete", probe)
    return None


@pytest.fixture(scope="module")
def hosts():
    problem = _netns_problem()
    if problem and os.environ.get("CI") == "true":
        pytest.fail(f"CI needs network namespaces for the multi-host tests: {problem}")
    if problem:
        pytest.skip(problem)
    made = Hosts(f"srt{os.getpid()}")
    try:
        made.create()
        yield made
    finally:
        made.delete()


@pytest.fixture(scope="module")
def host_run(tmp_path_factory) -> tuple[str, bytes]:
    """(fingerprint, run.mcap bytes) of the same run in one process."""
    return run_in_process(tmp_path_factory.mktemp("inproc"), SCENARIO, SEED, TICKS)


def _make_secrets(folder: Path) -> None:
    made = subprocess.run([sys.executable, str(REPO / "docker" / "make_secrets.py"), "--scenario", SCENARIO,
                           "--out", str(folder)], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert made.returncode == 0, made.stderr


def _stop(processes) -> None:
    for process in processes:
        terminate(process, 10.0)


def _wait_for_line(log: Path, text: str, process: subprocess.Popen, timeout_s: float) -> None:
    waited = subprocess.run(["sh", "-c", f"until grep -q '{text}' '{log}'; do sleep 0.1; done"],
                            timeout=timeout_s, check=False)
    assert waited.returncode == 0 and process.poll() is None, log.read_text()[-2000:]


def _wait_until_steady(path: Path, steady_s: float, timeout_s: float) -> tuple[float | None, int]:
    """Wait until the file's size has not changed for steady_s (what was in flight has landed);
    -> (the time it settled or None after timeout_s, its size)."""
    import time

    deadline = time.monotonic() + timeout_s
    size, since = path.stat().st_size, time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(0.05)
        now = path.stat().st_size
        if now != size:
            size, since = now, time.monotonic()
        elif time.monotonic() - since >= steady_s:
            return time.monotonic(), size
    return None, size


@pytest.fixture(scope="module")
def spread_run(hosts, tmp_path_factory) -> dict:
    """The run with each component on its host, and the forging probe on gamma; returns what each printed."""
    base = tmp_path_factory.mktemp("netns")
    secrets, logs, out = base / "secrets", base / "logs", base / "runs" / RUN_ID
    logs.mkdir()
    _make_secrets(secrets)
    run = ["--scenario", SCENARIO, "--seed", str(SEED), "--ticks", str(TICKS), "--run-id", RUN_ID]
    processes: dict[str, subprocess.Popen] = {}

    def start(name: str, host: str, *args: str) -> subprocess.Popen:
        processes[name] = hosts.popen(host, *args, log=logs / f"{name}.log")
        return processes[name]

    def node(role: str, host: str, *extra: str) -> None:
        start(role, host, SIMROB, "node", role, *run, "--connect", ENDPOINT, "--credentials", str(secrets / role),
              *extra)

    try:
        router = start("router", "router", SIMROB, "router", *run, "--listen", f"tcp/{ROUTER_ADDRESS}:{PORT}",
                       "--credentials", str(secrets / "credentials.txt"))
        _wait_for_line(logs / "router.log", "listening", router, 30)
        readers = [a for user in ("operator", *ROLES) for a in ("--reader", f"{user}={secrets / user}")]
        start("probe", "gamma", sys.executable, str(REPO / "docker" / "ownership_probe.py"), "--connect", ENDPOINT,
              "--run-id", RUN_ID, "--target", "vital/command", "--forger", f"world={secrets / 'world'}",
              *readers, "--roles", ",".join(WRITERS), "--puts", str(FORGED_PUTS))
        node("recorder", "alpha", "--out", str(out))
        for number, role in enumerate(ROLES):
            node(role, ("alpha", "beta")[number % 2])
        conductor = start("conductor", "beta", SIMROB, "conductor", *run, "--connect", ENDPOINT,
                          "--credentials", str(secrets / "conductor"))
        codes = {name: p.wait(timeout=RUN_TIMEOUT_S) for name, p in processes.items() if name != "router"}
        assert conductor.returncode == 0, (logs / "conductor.log").read_text()[-3000:]
    finally:
        _stop(processes.values())
    texts = {name: (logs / f"{name}.log").read_text() for name in processes}
    return {"codes": codes, "logs": texts, "summary": last_json(texts["conductor"]),
            "probe": last_json(texts["probe"]), "recording": (out / "run.mcap").read_bytes()}


def test_the_test_addresses_exist_only_inside_the_namespaces_and_lead_nowhere_else(hosts):
    for host in HOSTS:
        shown = _ip("-n", hosts.ns(host), "-4", "-o", "addr", "show", "dev", "eth0")
        assert f"{hosts.address(host)}/24" in shown.stdout
        routes = _ip("-n", hosts.ns(host), "-4", "route", "show").stdout.splitlines()
        assert routes and all(r.startswith(f"{SUBNET}.0/24 ") for r in routes), routes  # no default route
    assert f"{SUBNET}." not in _ip("-4", "-o", "addr", "show").stdout


def test_run_spread_over_hosts_ends_with_the_in_process_fingerprint_and_recording(spread_run, host_run):
    assert all(code == 0 for code in spread_run["codes"].values()), spread_run["codes"]
    summary = spread_run["summary"]
    assert summary["error"] is None and summary["ticks"] == TICKS
    assert summary["fingerprint"] == host_run[0]
    assert spread_run["recording"] == host_run[1]


def test_forged_puts_from_another_host_never_arrive_and_every_reader_sees_every_role(spread_run):
    report = spread_run["probe"]
    assert report["error"] is None, report
    assert report["puts"] == FORGED_PUTS
    assert report["anonymous_refused"] and report["wrong_password_refused"]
    assert set(report["readers"]) == {"operator", *ROLES}
    for user, seen in report["readers"].items():
        assert seen["forged"] == 0, f"{user} received forged samples"
        assert seen["after_flood"] >= 20
        assert set(seen["honest"]) == set(WRITERS)
    assert spread_run["summary"]["forged"] == 0


@pytest.fixture(scope="module")
def open_router_probe(hosts, tmp_path_factory) -> dict:
    """The control of the forging probe: the same puts from gamma, to a router on the router host started
    with --no-acl (authentication only) and no run; what the readers received."""
    base = tmp_path_factory.mktemp("netns-control")
    secrets, logs = base / "secrets", base / "logs"
    logs.mkdir()
    _make_secrets(secrets)
    endpoint = f"tcp/{ROUTER_ADDRESS}:{CONTROL_PORT}"
    run = ["--scenario", SCENARIO, "--seed", str(SEED), "--ticks", str(TICKS), "--run-id", RUN_ID]
    processes = []
    try:
        router = hosts.popen("router", SIMROB, "router", *run, "--listen", endpoint, "--credentials",
                             str(secrets / "credentials.txt"), "--no-acl", log=logs / "router.log")
        processes.append(router)
        _wait_for_line(logs / "router.log", "listening", router, 30)
        readers = [a for user in ("operator", *ROLES) for a in ("--reader", f"{user}={secrets / user}")]
        probe = hosts.popen("gamma", sys.executable, str(REPO / "docker" / "ownership_probe.py"), "--connect",
                            endpoint, "--run-id", RUN_ID, "--target", "vital/command", "--forger",
                            f"world={secrets / 'world'}", *readers, "--roles", "", "--puts", str(FORGED_PUTS),
                            "--control", "--timeout", "20", log=logs / "probe.log")
        processes.append(probe)
        assert probe.wait(timeout=120) == 0, (logs / "probe.log").read_text()[-3000:]
    finally:
        _stop(processes)
    return last_json((logs / "probe.log").read_text())


def test_without_the_acl_the_same_forged_puts_arrive(open_router_probe):
    """The control of the test above: its probe would see forged samples if the router let them through."""
    report = open_router_probe
    assert report["error"] is None and report["puts"] == FORGED_PUTS
    assert set(report["readers"]) == {"operator", *ROLES}
    for user, seen in report["readers"].items():
        assert seen["forged"] >= FORGED_PUTS // 2, f"{user} received only {seen['forged']} of the forged puts"


def test_a_host_cut_off_for_5_s_pauses_and_the_run_ends_unchanged(hosts, host_run, tmp_path):
    """alpha's link to the bridge goes down for 5 s in mid-run (every role and the recorder are there);
    the run waits, goes on when the link is back, and ends with the in-process fingerprint, every tick
    recorded."""
    import time

    from recorder.reader import RunReader

    secrets, logs, out = tmp_path / "secrets", tmp_path / "logs", tmp_path / "runs" / RUN_ID
    logs.mkdir()
    _make_secrets(secrets)
    run = ["--scenario", SCENARIO, "--seed", str(SEED), "--ticks", str(TICKS), "--run-id", RUN_ID]
    processes = {}
    alpha_link = f"v{HOSTS.index('alpha') + 1}"
    try:
        processes["router"] = hosts.popen("router", SIMROB, "router", *run, "--listen",
                                          f"tcp/{ROUTER_ADDRESS}:{PORT}", "--credentials",
                                          str(secrets / "credentials.txt"), log=logs / "router.log")
        _wait_for_line(logs / "router.log", "listening", processes["router"], 30)
        for role in ("recorder", *ROLES):
            extra = ("--out", str(out)) if role == "recorder" else ()
            processes[role] = hosts.popen("alpha", SIMROB, "node", role, *run, "--connect", ENDPOINT,
                                          "--credentials", str(secrets / role), *extra, log=logs / f"{role}.log")
        conductor = processes["conductor"] = hosts.popen(
            "beta", SIMROB, "conductor", *run, "--connect", ENDPOINT, "--credentials", str(secrets / "conductor"),
            log=logs / "conductor.log")
        recording = out / "run.mcap"
        deadline = time.monotonic() + 120
        while not (recording.is_file() and recording.stat().st_size > 200_000) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert conductor.poll() is None, "the run ended before the link could be cut"
        _ip("-n", hosts.ns("bridge"), "link", "set", alpha_link, "down")
        cut_at = time.monotonic()
        settled_at, size_cut = _wait_until_steady(recording, steady_s=1.0, timeout_s=CUT_S)
        stalled = settled_at is not None
        while stalled and time.monotonic() < cut_at + CUT_S:   # the rest of the 5 s: not one byte more
            stalled = recording.stat().st_size == size_cut
            time.sleep(0.05)
        _ip("-n", hosts.ns("bridge"), "link", "set", alpha_link, "up")
        assert conductor.wait(timeout=RUN_TIMEOUT_S) == 0, (logs / "conductor.log").read_text()[-3000:]
        summary = last_json((logs / "conductor.log").read_text())
    finally:
        _ip("-n", hosts.ns("bridge"), "link", "set", alpha_link, "up")
        _stop(processes.values())
    assert settled_at is not None, f"the recording kept growing for {CUT_S:g} s after alpha was cut off"
    assert stalled, "the run went on while alpha was cut off"
    assert summary["fingerprint"] == host_run[0]
    reader = RunReader(out, quiet=True)
    assert [record.tick for record in reader.ticks()] == list(range(TICKS))

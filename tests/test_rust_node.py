"""A role in Rust joins a Python run over Zenoh: the counters scenario with a Rust alpha (and with every
counters role in Rust) gives the all-Python fingerprint; bad input to the Rust node gets simrob's errors.
Checkpoints cross languages: the Python and Rust counters declare the same `state_format`, so alpha
swapped to Rust at tick 150 and back to Python at 250 keeps the fingerprint, and a replay (the Rust
role stepped through its binary's stdio bridge) reproduces it.

    router <- alpha (simrob-node-rs), beta, gamma, delta, director, recorder <- conductor (here)
"""
from __future__ import annotations

import os
import signal
import subprocess
import threading
import time

import pytest

from bus.acl import Credentials
from bus.codec import Envelope
from bus.errors import SimulationError
from bus.foreign import bridged, rust_binary
from bus.inproc import Swap, run_scenario
from bus.keys import RunKeys
from bus.launcher import LocalStack, run_zenoh
from bus.process import connect, run_conductor
from recorder.reader import RunReader
from recorder.replay import replay
from scenarios.counters.roles import Counter
from scenarios.loader import SCENARIOS_DIR, load_scenario
from tests.conftest import last_json, run_cli
from tests.rust_binary import forge_probe, require_rust_binary


TICKS = 30
PYTHON_COUNTER = 'impl = "scenarios.counters.roles:Counter"'
PYTHON_WATCHER = 'impl = "scenarios.counters.roles:Watcher"'


@pytest.fixture
def binary():
    """simrob-node-rs must be built: skips without cargo, fails in CI."""
    require_rust_binary()


def counters_with(tmp_path, rust_roles: set[str]):
    """The counters scenario, TICKS long, with `rust_roles` given their Rust implementation."""
    lines, role = [], None
    for line in (SCENARIOS_DIR / "counters" / "scenario.toml").read_text().splitlines():
        if line.startswith("[roles."):
            role = line[len("[roles."):-1]
        if role in rust_roles and line == PYTHON_COUNTER:
            line = 'impl = "rust:counter"'
        if role in rust_roles and line == PYTHON_WATCHER:
            line = 'impl = "rust:watcher"'
        lines.append(line)
    path = tmp_path / "counters.toml"
    path.write_text("\n".join(lines) + "\n")
    scenario = load_scenario(path).with_overrides(ticks=TICKS)
    assert {spec.name for spec in scenario.roles if spec.impl.startswith("rust:")} == rust_roles
    return scenario


@pytest.fixture(scope="module")
def python_fingerprint():
    return run_scenario(load_scenario("counters").with_overrides(ticks=TICKS)).fingerprint


def tick_records(run_dir):
    """Every recorded tick as bytes: grant, writes (key, envelope), chain value."""
    return [(t.tick, t.grant, t.writes, t.fingerprint) for t in RunReader(run_dir).ticks()]


@pytest.mark.rust
def test_rust_alpha_gives_the_all_python_fingerprint_and_recording(binary, tmp_path, python_fingerprint):
    python = run_zenoh(load_scenario("counters").with_overrides(ticks=TICKS), tmp_path / "py", "rust-alpha",
                       record=True)
    rust = run_zenoh(counters_with(tmp_path, {"alpha"}), tmp_path / "rs", "rust-alpha", record=True)
    assert rust.fingerprint == python.fingerprint == python_fingerprint
    assert rust.dropped == 0 and rust.forged == 0
    assert rust.summary.steps["alpha"] == TICKS
    # the same bytes of every tick; the files differ only by the scenario TOML they carry (its impl line)
    assert tick_records(tmp_path / "rs") == tick_records(tmp_path / "py")
    assert len(tick_records(tmp_path / "rs")) == TICKS


@pytest.mark.rust
def test_every_counters_role_in_rust_gives_the_all_python_fingerprint(binary, tmp_path, python_fingerprint):
    result = run_zenoh(counters_with(tmp_path, {"alpha", "beta", "gamma", "delta"}), tmp_path / "run", "rust-all",
                       record=False)
    assert result.fingerprint == python_fingerprint
    assert result.summary.steps["gamma"] > 0


@pytest.mark.rust
def test_a_rust_role_sigkilled_and_restarted_resumes_from_its_checkpoint(binary, tmp_path, python_fingerprint):
    stack = LocalStack(counters_with(tmp_path, {"alpha"}), tmp_path / "run", "rust-kill", record=False)
    killed = []

    def on_tick(tick, _grant):
        if tick == TICKS // 2 and not killed:
            process = stack.processes["alpha"]
            os.kill(process.pid, signal.SIGKILL)
            process.wait()
            killed.append(tick)
            stack.start_role("alpha")

    try:
        stack.start_router()
        stack.start_roles()
        summary = run_conductor(stack.scenario, stack.endpoint, stack.run_id, stack.secrets, False, 30.0,
                                on_tick=on_tick)
    finally:
        stack.stop()
    assert killed and summary.error is None and summary.pauses >= 1
    assert summary.fingerprint == python_fingerprint
    log = (tmp_path / "run" / "logs" / "alpha.log").read_text()
    assert "simrob" not in log  # the restarted Rust node ran to the end without an error


def test_a_rust_role_is_refused_in_process(tmp_path):
    with pytest.raises(SimulationError, match="implemented in Rust"):
        run_scenario(counters_with(tmp_path, {"alpha"}))


def node(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(rust_binary()), *args], capture_output=True, text=True, timeout=60)


@pytest.mark.rust
def test_unknown_role_and_impl_are_bad_input(binary, tmp_path):
    scenario = counters_with(tmp_path, {"alpha"})
    unknown_role = node("omega", "--scenario", str(scenario.path), "--connect", "tcp/127.0.0.1:1")
    assert unknown_role.returncode == 2 and "roles.omega" in unknown_role.stderr
    python_impl = node("beta", "--scenario", str(scenario.path), "--connect", "tcp/127.0.0.1:1")
    assert python_impl.returncode == 2 and "roles.beta.impl" in python_impl.stderr
    unknown_impl = node("alpha", "--scenario", str(scenario.path), "--connect", "tcp/127.0.0.1:1",
                        "--impl", "rust:nothing")
    assert unknown_impl.returncode == 2 and "rust:counter" in unknown_impl.stderr


@pytest.mark.rust
def test_no_router_is_a_run_failure_naming_role_and_endpoint(binary, tmp_path):
    scenario = counters_with(tmp_path, {"alpha"})
    result = node("alpha", "--scenario", str(scenario.path), "--connect", "tcp/127.0.0.1:9")
    assert result.returncode == 1
    assert "alpha: cannot connect to the router at tcp/127.0.0.1:9" in result.stderr


PYTHON = "scenarios.counters.roles:Counter"
SWAP_TICKS = 300


class CounterV2(Counter):
    """A counter whose state is laid out otherwise: no other implementation may take its checkpoint."""

    state_format = "counters.counter/2"


@pytest.fixture(scope="module")
def counters():
    return load_scenario("counters").with_overrides(ticks=SWAP_TICKS)


@pytest.fixture(scope="module")
def swap_fingerprint(counters):
    return run_scenario(counters).fingerprint


def test_a_checkpoint_in_another_state_format_is_refused(counters):
    with pytest.raises(SimulationError, match="counters.counter/2.*state_format") as raised:
        run_scenario(counters, swaps=[Swap("alpha", f"{__name__}:CounterV2", 150)])
    assert "alpha" in str(raised.value) and "state/alpha" in str(raised.value)


def test_the_same_state_format_hands_the_state_to_another_implementation(counters):
    """SkewedCounter keeps Counter's format: at the swap it continues from alpha's count and adds one more
    (a cold start would count from 0)."""
    def alpha_counts(**swaps):
        counts = {}
        run_scenario(counters, observer=lambda tick, writes: counts.update({tick: writes["alpha/count"]["count"]}),
                     **swaps)
        return counts
    base = alpha_counts()
    skewed = alpha_counts(swaps=[Swap("alpha", "scenarios.counters.roles:SkewedCounter", 150)])
    assert skewed[149] == base[149]
    assert skewed[150] == (base[150] + 1) % 1_000_003


@pytest.mark.rust
def test_in_process_swap_through_the_stdio_bridge_to_rust_and_back(binary, counters, swap_fingerprint):
    with bridged():
        swapped = run_scenario(counters, swaps=[Swap("alpha", "rust:counter", 150), Swap("alpha", PYTHON, 250)])
    assert swapped.fingerprint == swap_fingerprint
    assert [(s["tick"], s["impl"]) for s in swapped.swaps] == [(150, "rust:counter"), (250, PYTHON)]


def _wait_for(log, text: str, timeout_s: float = 90.0) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in (log.read_text(errors="replace") if log.exists() else ""):
        assert time.monotonic() < deadline, f"{log.name} never said {text!r}"
        time.sleep(0.1)


@pytest.mark.rust
def test_swap_to_rust_at_150_and_back_at_250_keeps_the_fingerprint_and_replays(binary, counters, tmp_path,
                                                                               swap_fingerprint):
    stack = LocalStack(counters, tmp_path, "swap-rust", record=True)
    back = []

    def on_tick(tick, _grant):
        """Once alpha is in Rust, ask for the swap back (the conductor keeps one request per role)."""
        if tick == 160 and not back:
            back.append(stack.start_swap("alpha", impl=PYTHON, at_tick=250, name="alpha-back"))
            _wait_for(stack.logs / "alpha-back.log", "waiting for the conductor")

    try:
        stack.start_router()
        stack.start_roles()
        stack.start_swap("alpha", impl="rust:counter", at_tick=150)
        _wait_for(stack.logs / "alpha-swap.log", "waiting for the conductor")
        summary = run_conductor(counters, stack.endpoint, stack.run_id, stack.secrets, True, 30.0, on_tick=on_tick)
    finally:
        stack.stop()
    assert summary.error is None and stack.failed_roles() == {}
    assert summary.fingerprint == swap_fingerprint
    assert '"impl": "rust:counter", "steps": 100' in (stack.logs / "alpha-swap.log").read_text()
    events = RunReader(tmp_path, quiet=True).events()
    assert [(e.kind, e.tick, e.payload["impl"]) for e in events] == [("swap", 150, "rust:counter"),
                                                                     ("swap", 250, PYTHON)]
    again = replay(tmp_path)
    assert again.equal, again.first_divergence
    assert again.fingerprint == swap_fingerprint


def test_run_impl_override_is_checked():
    inproc = run_cli("run", "counters", "--transport", "inproc", "--no-record", "--impl", "alpha=rust:counter")
    assert inproc.returncode == 2 and "--impl alpha=rust:counter" in inproc.stderr and "Zenoh" in inproc.stderr
    unknown_role = run_cli("run", "counters", "--no-record", "--impl", "omega=rust:counter")
    assert unknown_role.returncode == 2 and "there is no role 'omega'" in unknown_role.stderr
    unknown_impl = run_cli("run", "counters", "--no-record", "--impl", "alpha=rust:nothing")
    assert unknown_impl.returncode == 2 and "rust:counter" in unknown_impl.stderr


@pytest.mark.rust
def test_run_impl_puts_a_role_in_rust(binary, tmp_path, python_fingerprint):
    result = run_cli("run", "counters", "--ticks", str(TICKS), "--no-record", "--out", str(tmp_path), "--json",
                     "--impl", "beta=rust:counter")
    assert result.returncode == 0, result.stderr
    report = last_json(result.stdout)
    assert report["fingerprint"] == python_fingerprint and report["transport"] == "zenoh"
    logs = tmp_path / "counters-s1" / "logs"
    assert f"beta: rust:counter stepped {TICKS // 2} ticks" in (logs / "beta.log").read_text()  # period 2
    assert "rust:" not in (logs / "alpha.log").read_text()


FORGE_TICKS, FORGED_PUTS = 150, 5_000


def _seen_on(watcher, key: str) -> list[bytes]:
    seen: list[bytes] = []
    watcher.subscribe(key, lambda _k, payload: seen.append(bytes(payload)))
    return seen


@pytest.mark.rust
def test_forged_puts_from_rust_with_another_roles_credentials_reach_no_reader(binary, tmp_path):
    """The Rust forging probe logs in as beta and floods alpha's key (alpha in Rust) during the run: no
    reader sees one of its puts; the same probe's puts under beta's own prefix arrive (the control)."""
    probe = forge_probe()
    scenario = counters_with(tmp_path, {"alpha"}).with_overrides(ticks=FORGE_TICKS)
    expected = run_scenario(load_scenario("counters").with_overrides(ticks=FORGE_TICKS)).fingerprint
    stack = LocalStack(scenario, tmp_path / "run", "rust-forge", record=False)
    keys, forgers = RunKeys(stack.run_id), []
    try:
        stack.start_router()
        stack.start_roles()
        watcher = connect(stack.endpoint, "operator", stack.secrets, timeout_s=60.0)
        alpha_seen, control_seen = _seen_on(watcher, keys.bb("alpha/count")), _seen_on(watcher, keys.bb("beta/probe"))
        beta = Credentials.read(stack.secrets).passwords["beta"]

        def forge(key: str, puts: int) -> subprocess.Popen:
            return subprocess.Popen([probe, stack.endpoint, "beta", beta, key, "alpha", str(puts)],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

        def on_tick(tick, _grant):
            if tick == 1:  # every role has subscribed
                forgers.append(forge(keys.bb("alpha/count"), FORGED_PUTS))

        summary = run_conductor(scenario, stack.endpoint, stack.run_id, stack.secrets, False, 30.0, on_tick=on_tick)
        flood_out, flood_err = forgers[0].communicate(timeout=120)
        control = forge(keys.bb("beta/probe"), 50)
        control.communicate(timeout=120)
        deadline = time.monotonic() + 60.0
        while not control_seen and time.monotonic() < deadline:
            watcher.loop.drain()
            time.sleep(0.05)
        watcher.loop.drain()
        watcher.close()
    finally:
        stack.stop()
    assert forgers[0].returncode == 0 and flood_out.strip() == str(FORGED_PUTS), flood_err
    assert control_seen, "the control: the probe's puts on beta's own keys never arrived"
    assert all(Envelope.decode(p).owner == "alpha" for p in control_seen)
    assert [p for p in alpha_seen if Envelope.decode(p).v["count"] == -1] == []
    assert len(alpha_seen) == FORGE_TICKS            # alpha's own writes still reach every reader
    assert summary.error is None and summary.fingerprint == expected and summary.forged == 0


@pytest.mark.rust
def test_rust_readers_count_and_drop_malformed_and_forged_envelopes(binary, tmp_path):
    """Every counters role in Rust; a client with beta's credentials puts, each tick, two garbage samples
    and one envelope claiming alpha on beta's key (the ACL lets beta write there): alpha, gamma and delta
    read it, drop and count each one, and the run keeps the in-process fingerprint."""
    scenario = counters_with(tmp_path, {"alpha", "beta", "gamma", "delta"}).with_overrides(ticks=FORGE_TICKS)
    expected = run_scenario(load_scenario("counters").with_overrides(ticks=FORGE_TICKS)).fingerprint
    stack = LocalStack(scenario, tmp_path / "run", "rust-fuzz", record=False)
    key = RunKeys(stack.run_id).bb("beta/count")
    try:
        stack.start_router()
        stack.start_roles()
        fuzzer = connect(stack.endpoint, "beta", stack.secrets, timeout_s=60.0)

        def inject(tick, _grant):
            fuzzer.put(key, b"\xc1 not msgpack")
            fuzzer.put(key, b"\x93\x01\x02\x03")   # msgpack, but not an envelope
            fuzzer.put(key, Envelope(tick, "alpha", 10**6 + tick, {"count": -1}).encode())

        summary = run_conductor(scenario, stack.endpoint, stack.run_id, stack.secrets, False, 30.0, on_tick=inject)
        fuzzer.close()
    finally:
        stack.stop()
    assert summary.error is None and stack.failed_roles() == {}
    assert summary.fingerprint == expected
    readers = 3  # alpha and delta read beta/count, gamma wakes on it
    # the last ticks' samples can land after a role's final done: at least nine tenths must be counted
    assert 0.9 * readers * 2 * FORGE_TICKS <= summary.dropped <= readers * 2 * FORGE_TICKS
    assert 0.9 * readers * FORGE_TICKS <= summary.forged <= readers * FORGE_TICKS


@pytest.mark.rust
def test_simrob_node_with_impl_rust_runs_the_role_in_the_binary(binary, tmp_path, python_fingerprint):
    """`simrob node alpha --impl rust:counter` (how compose and a second machine start a role) execs
    simrob-node-rs: the run has the all-Python fingerprint and alpha's log is the Rust node's."""
    stack = LocalStack(load_scenario("counters").with_overrides(ticks=TICKS), tmp_path, "node-impl", record=False)
    try:
        stack.start_router()
        for role in stack.scenario.role_names:
            if role == "alpha":
                stack._spawn(role, ["node", role, *stack.common(), "--connect", stack.endpoint, "--credentials",
                                    str(stack.secrets), "--impl", "rust:counter"])
            else:
                stack.start_role(role)
        summary = run_conductor(stack.scenario, stack.endpoint, stack.run_id, stack.secrets, False, 30.0)
    finally:
        stack.stop()
    assert summary.error is None and stack.failed_roles() == {}
    assert summary.fingerprint == python_fingerprint
    assert f"alpha: rust:counter stepped {TICKS} ticks" in (tmp_path / "logs" / "alpha.log").read_text()


REFUSED_TICKS = 600


@pytest.mark.rust
def test_a_rust_node_with_a_bad_endpoint_wrong_credentials_or_a_held_role_is_refused(binary, tmp_path):
    """While a run with alpha in Rust goes on (held back, 0.2 s a tick, until these attempts end): a second
    Rust alpha is refused (the conductor welcomes the holder only), one with a wrong password cannot
    connect, one with no protocol in its endpoint is bad input; each message names the role and the
    endpoint, and the run keeps the all-Python fingerprint."""
    expected = run_scenario(load_scenario("counters").with_overrides(ticks=REFUSED_TICKS)).fingerprint
    scenario = counters_with(tmp_path, {"alpha"}).with_overrides(ticks=REFUSED_TICKS)
    stack = LocalStack(scenario, tmp_path / "run", "rust-refused", record=False)
    wrong = tmp_path / "wrong.txt"
    wrong.write_text("not-alphas-password\n")
    outcomes, threads = {}, []

    def attempt(name: str, endpoint: str, credentials) -> None:
        outcomes[name] = node("alpha", "--scenario", str(scenario.path), "--connect", endpoint, "--run-id",
                              stack.run_id, "--credentials", str(credentials))

    def on_tick(tick, _grant):
        if tick == 1:  # every role is alive and welcomed
            for args in (("second", stack.endpoint, stack.secrets), ("password", stack.endpoint, wrong),
                         ("endpoint", stack.endpoint.partition("/")[2], stack.secrets)):
                threads.append(threading.Thread(target=attempt, args=args))
                threads[-1].start()
        if any(t.is_alive() for t in threads):
            time.sleep(0.2)

    try:
        stack.start_router()
        stack.start_roles()
        summary = run_conductor(scenario, stack.endpoint, stack.run_id, stack.secrets, False, 60.0, on_tick=on_tick)
        for thread in threads:
            thread.join()
    finally:
        stack.stop()
    second, password, endpoint = outcomes["second"], outcomes["password"], outcomes["endpoint"]
    assert second.returncode == 1, second.stderr
    assert 'role "alpha"' in second.stderr and "already serves this role" in second.stderr
    assert stack.endpoint in second.stderr
    assert password.returncode == 1
    assert f"alpha: cannot connect to the router at {stack.endpoint}" in password.stderr
    assert endpoint.returncode == 2 and "alpha: the endpoint" in endpoint.stderr and "is not valid" in endpoint.stderr
    assert summary.error is None and stack.failed_roles() == {}
    assert summary.ticks == REFUSED_TICKS and summary.fingerprint == expected


SKEWED = "scenarios.counters.roles:SkewedCounter"


def test_run_impl_is_recorded_and_replay_uses_it(tmp_path):
    """alpha runs as SkewedCounter (other outputs than the scenario's Counter): the recording's metadata
    names it, and a plain replay re-runs alpha with it and matches; replaying with the scenario's own
    Counter diverges."""
    result = run_cli("run", "counters", "--ticks", str(TICKS), "--transport", "inproc", "--no-rrd", "--out",
                     str(tmp_path), "--json", "--impl", f"alpha={SKEWED}")
    assert result.returncode == 0, result.stderr
    run_dir = tmp_path / "counters-s1"
    assert RunReader(run_dir, quiet=True).metadata["impls"] == {"alpha": SKEWED}
    again = replay(run_dir)
    assert again.equal, again.first_divergence
    assert again.fingerprint == last_json(result.stdout)["fingerprint"]
    assert not replay(run_dir, impl_overrides={"alpha": PYTHON}).equal


@pytest.mark.rust
def test_a_zenoh_run_with_a_rust_role_records_it_and_replays_through_the_binary(binary, tmp_path, python_fingerprint):
    result = run_cli("run", "counters", "--ticks", str(TICKS), "--no-rrd", "--out", str(tmp_path), "--json",
                     "--impl", "beta=rust:counter")
    assert result.returncode == 0, result.stderr
    run_dir = tmp_path / "counters-s1"
    assert RunReader(run_dir, quiet=True).metadata["impls"] == {"beta": "rust:counter"}
    again = replay(run_dir)
    assert again.equal and again.fingerprint == python_fingerprint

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
import time

import pytest

from bus.errors import SimulationError
from bus.foreign import bridged, rust_binary
from bus.inproc import Swap, run_scenario
from bus.launcher import LocalStack, run_zenoh
from bus.process import run_conductor
from recorder.reader import RunReader
from recorder.replay import replay
from scenarios.counters.roles import Counter
from scenarios.loader import SCENARIOS_DIR, load_scenario
from tests.conftest import last_json, run_cli
from tests.rust_binary import require_rust_binary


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

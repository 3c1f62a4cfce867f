"""A role in Rust joins a Python run over Zenoh: the counters scenario with a Rust alpha (and with every
counters role in Rust) gives the all-Python fingerprint; bad input to the Rust node gets simrob's errors.

    router <- alpha (simrob-node-rs), beta, gamma, delta, director, recorder <- conductor (here)
"""
from __future__ import annotations

import os
import signal
import subprocess

import pytest

from bus.errors import SimulationError
from bus.foreign import rust_binary
from bus.inproc import run_scenario
from bus.launcher import LocalStack, run_zenoh
from bus.process import run_conductor
from recorder.reader import RunReader
from scenarios.loader import SCENARIOS_DIR, load_scenario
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


@pytest.mark.rust
def tick_records(run_dir):
    """Every recorded tick as bytes: grant, writes (key, envelope), chain value."""
    return [(t.tick, t.grant, t.writes, t.fingerprint) for t in RunReader(run_dir).ticks()]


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

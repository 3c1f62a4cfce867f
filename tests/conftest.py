"""Shared helpers of the test suite: scenario files written on the fly, the CLI as a subprocess."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def run_cli(*args: str, env: dict | None = None, timeout: float = 180, cwd: Path | None = None):
    """Run `simrob ARGS` in a subprocess; returns the CompletedProcess (text)."""
    full_env = dict(os.environ)
    full_env.update(env or {})
    return subprocess.run([sys.executable, "-m", "scenarios.cli", *args], capture_output=True, text=True,
                          env=full_env, timeout=timeout, cwd=cwd or REPO)


def run_in_process(out: Path, scenario: str, seed: int, ticks: int) -> tuple[str, bytes]:
    """`simrob run` in one process into folder `out` -> (fingerprint, run.mcap bytes): the reference a
    distributed run of the same scenario, seed and ticks must match."""
    result = run_cli("run", scenario, "--seed", str(seed), "--ticks", str(ticks), "--transport", "inproc",
                     "--json", "--no-rrd", "--out", str(out))
    assert result.returncode == 0, result.stderr
    return last_json(result.stdout)["fingerprint"], (out / f"{scenario}-s{seed}" / "run.mcap").read_bytes()


def mcap_messages(path: Path) -> list[tuple[str, int, bytes]]:
    """Every message of one MCAP file in file order: (channel topic, log time ns, payload bytes)."""
    from mcap.reader import make_reader
    with open(path, "rb") as handle:
        return [(channel.topic, message.log_time, message.data)
                for _schema, channel, message in make_reader(handle).iter_messages(log_time_order=False)]


def last_json(stdout: str) -> dict:
    """The JSON object on the last line of a command's output."""
    return json.loads(stdout.strip().splitlines()[-1])


@pytest.fixture
def write_scenario(tmp_path):
    """write_scenario(toml_text, name="s.toml") -> Path of a scenario file in a temporary folder."""
    def write(text: str, name: str = "scenario.toml") -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text))
        return path
    return write

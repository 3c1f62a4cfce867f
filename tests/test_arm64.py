"""Another instruction set: the localizer runs on an emulated arm64 host (qemu-user-static, a Debian
root file system from docker/build-arm64-root.sh) and joins an x86-64 run over Zenoh; the fingerprint
and the recording's bytes equal the all-x86-64 in-process run's.

    x86-64: router, world, vital, functional, deliberative, director, recorder, conductor
    aarch64 (chroot build/arm64-root, qemu): localizer ──tcp/127.0.0.1──> router

The world stays on x86-64: its ray tracer (embreex) has no arm64 wheel.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from bus.conductor import RECORDER
from bus.launcher import LocalStack
from scenarios.loader import load_scenario
from tests.conftest import REPO, run_in_process

pytestmark = [pytest.mark.arm64, pytest.mark.slow, pytest.mark.timeout(1800)]

SCENARIO, SEED, TICKS = "trinity", 2, 150
ROOT = REPO / "build" / "arm64-root"
EMULATED = "localizer"
PACKAGES = ("bus", "world", "layers", "localizer", "recorder", "scenarios", "maps", "bench")


def _problem() -> str | None:
    if os.geteuid() != 0:
        return "building and entering the arm64 root needs root"
    missing = [tool for tool in ("debootstrap", "qemu-aarch64-static", "chroot") if shutil.which(tool) is None]
    return f"missing {', '.join(missing)} (apt-get install debootstrap qemu-user-static binfmt-support)" if missing \
        else None


@pytest.fixture(scope="module")
def arm64_root() -> Path:
    problem = _problem()
    if problem and os.environ.get("CI") == "true":
        pytest.fail(f"CI needs the emulated arm64 host: {problem}")
    if problem:
        pytest.skip(problem)
    built = subprocess.run(["bash", str(REPO / "docker" / "build-arm64-root.sh"), str(ROOT)], capture_output=True,
                           text=True, timeout=1500)
    assert built.returncode == 0, built.stderr[-3000:]
    machine = subprocess.run(["chroot", str(ROOT), "/opt/venv/bin/python", "-c",
                              "import platform; print(platform.machine())"], capture_output=True, text=True,
                             timeout=300)
    assert machine.stdout.strip() == "aarch64", machine.stderr
    source = ROOT / "opt" / "simrob"
    shutil.rmtree(source, ignore_errors=True)
    for package in PACKAGES:
        shutil.copytree(REPO / package, source / package,
                        ignore=shutil.ignore_patterns("__pycache__", "rust", "*.pyc"))
    return ROOT


def test_the_localizer_on_emulated_arm64_gives_the_x86_64_fingerprint_and_recording(arm64_root, tmp_path):
    fingerprint, recording = run_in_process(tmp_path / "inproc", SCENARIO, SEED, TICKS)
    scenario = load_scenario(SCENARIO).with_overrides(seed=SEED, ticks=TICKS)
    run_id = f"{SCENARIO}-s{SEED}"
    stack = LocalStack(scenario, tmp_path / "mixed", run_id, record=True)
    try:
        stack.start_router()
        shutil.copy(stack.secrets, arm64_root / "tmp" / "credentials.txt")
        for role in scenario.role_names:
            if role != EMULATED:
                stack.start_role(role)
        stack.start_role(RECORDER)
        node = (f"cd /opt/simrob && exec /opt/venv/bin/python -m scenarios.cli node {EMULATED} --scenario {SCENARIO} "
                f"--seed {SEED} --ticks {TICKS} --run-id {run_id} --connect {stack.endpoint} "
                f"--credentials /tmp/credentials.txt")
        emulated = stack._spawn(EMULATED, [], command=["chroot", str(arm64_root), "/bin/sh", "-c", node])
        conductor = stack.start_conductor(missing_timeout_s=600.0)
        while conductor.poll() is None and emulated.poll() in (None, 0):
            time.sleep(0.5)
    finally:
        stack.stop()
    log = (stack.logs / f"{EMULATED}.log").read_text()
    assert emulated.returncode == 0, log[-3000:]
    assert conductor.returncode == 0, (stack.logs / "conductor.log").read_text()[-3000:]
    summary = stack.conductor_report()
    assert summary["error"] is None and summary["ticks"] == TICKS
    assert summary["fingerprint"] == fingerprint
    assert (tmp_path / "mixed" / "run.mcap").read_bytes() == recording

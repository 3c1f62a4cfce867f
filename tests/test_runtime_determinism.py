"""Determinism contract of the runtime: record A == record B; in-process == Zenoh; another seed differs.

    router <- alpha, beta, gamma, delta, director, recorder (one process each) <- conductor (here)
"""
import json
import subprocess
import sys

import pytest

from bus.inproc import run_scenario
from bus.launcher import run_zenoh
from scenarios.loader import load_scenario
from tests.dispatch import REPO, SETTINGS, assert_took_effect, child_env


@pytest.fixture(scope="module")
def counters():
    return load_scenario("counters")


def test_same_seed_same_fingerprint_in_process(counters):
    assert run_scenario(counters).fingerprint == run_scenario(counters).fingerprint


def test_another_seed_gives_another_fingerprint(counters):
    assert run_scenario(counters).fingerprint != run_scenario(counters.with_overrides(seed=2)).fingerprint


def test_zenoh_twice_equals_in_process_and_recordings_are_identical(counters, tmp_path):
    expected = run_scenario(counters).fingerprint
    first = run_zenoh(counters, tmp_path / "a", "det-a", record=True)
    second = run_zenoh(counters, tmp_path / "b", "det-a", record=True)
    assert first.fingerprint == second.fingerprint == expected
    assert first.dropped == first.forged == 0
    assert first.summary.steps == {"alpha": 200, "beta": 100, "delta": 67, "director": 2, "gamma": 100}
    assert (tmp_path / "a" / "run.mcap").read_bytes() == (tmp_path / "b" / "run.mcap").read_bytes()


@pytest.mark.parametrize("name", ["trinity", "trinity_movers", "pipca"])
def test_shipped_worlds_are_deterministic_in_process_and_over_zenoh(name, tmp_path):
    """Every role of the shipped scenario (world, driver, localizer when present), 150 ticks: the same
    fingerprint twice in-process and over Zenoh, and the same recording bytes from both transports."""
    from recorder.writer import RunWriter
    scenario = load_scenario(name).with_overrides(ticks=150)
    run_id = f"det-{name}"
    writer = RunWriter(tmp_path / "inproc" / "run.mcap", scenario, run_id, list(scenario.role_names))
    first, second = run_scenario(scenario, sinks=[writer], run_id=run_id), run_scenario(scenario)
    assert first.fingerprint == second.fingerprint
    over_zenoh = run_zenoh(scenario, tmp_path / "z", run_id, record=True)
    assert over_zenoh.fingerprint == first.fingerprint
    assert over_zenoh.dropped == 0 and over_zenoh.forged == 0
    in_process = (tmp_path / "inproc" / "run.mcap").read_bytes()
    assert len(in_process) > 10_000 and (tmp_path / "z" / "run.mcap").read_bytes() == in_process


RUN_UNDER_SETTING = """
import json, sys
from tests.dispatch import show_setting
print(json.dumps({"setting": show_setting()}), flush=True)    # first: the setting changes known bits
from scenarios.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_worlds_are_the_same_with_other_cpu_kernels_in_every_participant(tmp_path):
    """numpy's SIMD dispatch (AVX2/FMA3 and AVX-512 off) and glibc's FMA variants off (DESIGN §6) for
    every process of a Zenoh run: world, driver and the thesis localizer, which localizes at tick ~300
    and then tracks. Same fingerprint, same recording bytes."""
    run = ("run", "trinity_tour", "--ticks", "400", "--no-rrd", "--json", "--out")
    outputs = {}
    for name, env in (("plain", {}), ("limited", SETTINGS["all of them"][0])):
        done = subprocess.run([sys.executable, "-c", RUN_UNDER_SETTING, *run, str(tmp_path / name)],
                              capture_output=True, text=True, env=child_env(env), cwd=REPO, timeout=240)
        assert done.returncode == 0, done.stderr
        lines = done.stdout.strip().splitlines()
        outputs[name] = {"setting": json.loads(lines[0])["setting"], "report": json.loads(lines[-1]),
                         "mcap": (tmp_path / name / "trinity_tour-s1" / "run.mcap").read_bytes()}
    assert_took_effect("all of them", outputs["limited"]["setting"])
    plain, limited = outputs["plain"], outputs["limited"]
    assert plain["report"]["localization"]["first_localized_tick"] < 390
    assert limited["report"]["fingerprint"] == plain["report"]["fingerprint"]
    assert limited["mcap"] == plain["mcap"]

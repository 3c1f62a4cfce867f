"""Determinism contract of the runtime: record A == record B; in-process == Zenoh; another seed differs.

    router <- alpha, beta, gamma, delta, director, recorder (one process each) <- conductor (here)
"""
import pytest

from bus.inproc import run_scenario
from bus.launcher import run_zenoh
from scenarios.loader import load_scenario
from tests.conftest import last_json, run_cli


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


def test_same_fingerprint_with_numpy_simd_kernels_disabled(counters):
    """numpy dispatches SIMD kernels per CPU (DESIGN §6): every participant runs with some disabled."""
    plain = last_json(run_cli("run", "counters", "--no-record", "--json").stdout)
    limited = run_cli("run", "counters", "--no-record", "--json",
                      env={"NPY_DISABLE_CPU_FEATURES": "AVX512_ICL AVX512_SPR X86_V4"})
    assert limited.returncode == 0, limited.stderr
    assert last_json(limited.stdout)["fingerprint"] == plain["fingerprint"] == run_scenario(counters).fingerprint


@pytest.mark.parametrize("name", ["trinity", "trinity_movers", "pipca"])
def test_shipped_worlds_are_deterministic_in_process_and_over_zenoh(name, tmp_path):
    """Every role of the shipped scenario (world, driver, localizer when present), 150 ticks."""
    scenario = load_scenario(name).with_overrides(ticks=150)
    first, second = run_scenario(scenario), run_scenario(scenario)
    assert first.fingerprint == second.fingerprint
    over_zenoh = run_zenoh(scenario, tmp_path / "z", f"det-{name}", record=True)
    assert over_zenoh.fingerprint == first.fingerprint
    assert over_zenoh.dropped == 0 and over_zenoh.forged == 0


def test_worlds_are_the_same_with_other_cpu_kernels_in_every_participant(tmp_path):
    """numpy's SIMD dispatch and glibc's FMA variants changed (DESIGN §6) for every process of the run:
    world, driver and the thesis localizer, which localizes at tick ~300 and then tracks."""
    run = ("run", "trinity", "--ticks", "400", "--no-rrd", "--json", "--out")
    plain = last_json(run_cli(*run, str(tmp_path / "plain")).stdout)
    assert plain["localization"]["first_localized_tick"] < 390
    env = {"NPY_DISABLE_CPU_FEATURES": "AVX512_ICL AVX512_SPR X86_V4 AVX2 FMA3 X86_V3",
           "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA"}
    limited = run_cli(*run, str(tmp_path / "limited"), env=env)
    assert limited.returncode == 0, limited.stderr
    assert last_json(limited.stdout)["fingerprint"] == plain["fingerprint"]

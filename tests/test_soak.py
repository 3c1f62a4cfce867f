"""The soak: its judgement of leaks and slow-down on made-up samples, its refusal of durations a
scenario cannot run, and a real soak of the default stack over Zenoh (marked `soak`; robot hours from
SIMROB_SOAK_SIM_HOURS, default 1 h = 72,000 ticks).

    samples (tick, wall s, recording bytes, per process RSS / fds / CPU s) --judge--> problems
"""
from __future__ import annotations

import os

import pytest

from scenarios.soak import MEMORY_GROWTH, RATE_FALL, Sample, judge
from tests.conftest import last_json, run_cli

SOAK_SIM_HOURS = float(os.environ.get("SIMROB_SOAK_SIM_HOURS", "1"))
N = 100


def _samples(rss=lambda i: 100 << 20, fds=lambda i: 20, cpu_per_tick=lambda i: 0.01, names=("world", "router")):
    """N samples 36 ticks apart; rss/fds/cpu_per_tick: functions of the sample index."""
    samples, cpu, wall = [], 0.0, 0.0
    for i in range(N):
        if i:
            cpu += 36 * cpu_per_tick(i)
            wall += 36 * cpu_per_tick(i) / 1.5
        samples.append(Sample(36 * i, wall, 10_000 * i, {n: rss(i) for n in names}, {n: fds(i) for n in names},
                              {n: cpu / len(names) for n in names}))
    return samples


def test_flat_samples_pass_even_with_a_warm_up_climb_and_noise():
    warm_up = _samples(rss=lambda i: (60 + min(i, 15) * 3 + (i % 3)) << 20, fds=lambda i: 18 + (i > 2) + (i % 2))
    verdict = judge(warm_up)
    assert verdict.problems == []
    assert verdict.memory["world"][0] == verdict.memory["world"][1] == pytest.approx(106 << 20, rel=0.02)
    assert verdict.ticks_per_cpu_s[0] == pytest.approx(100.0) and verdict.ticks_per_s[1] == pytest.approx(150.0)


@pytest.mark.parametrize("growth, fails", [(MEMORY_GROWTH * 0.8, False), (MEMORY_GROWTH * 2, True)])
def test_memory_that_keeps_growing_after_the_warm_up_fails(growth, fails):
    samples = _samples(rss=lambda i: int((100 << 20) * (1 + growth * i / N)))
    problems = judge(samples).problems
    assert bool(problems) == fails, problems
    if fails:
        assert all(p.startswith(("router: resident memory grew", "world: resident memory grew")) for p in problems)


def test_a_descriptor_opened_and_never_closed_fails():
    problems = judge(_samples(fds=lambda i: 20 + i // 30)).problems
    assert len(problems) == 2 and all("open descriptors leak" in p for p in problems), problems
    assert judge(_samples(fds=lambda i: 20 + (i % 7 == 0))).problems == []  # one coming and going is no leak


@pytest.mark.parametrize("fall, fails", [(RATE_FALL * 0.5, False), (RATE_FALL * 1.5, True)])
def test_ticks_per_cpu_second_falling_from_the_first_to_the_last_tenth_fails(fall, fails):
    slower = _samples(cpu_per_tick=lambda i: 0.01 / (1 - fall * i / N))
    problems = judge(slower).problems
    assert bool(problems) == fails, problems


def test_a_duration_the_scenario_cannot_run_is_refused_at_once():
    for hours, says in (("0", "is not a duration"), ("nan", "is not a duration"), ("0.001", "too few to judge")):
        result = run_cli("soak", "trinity", "--sim-hours", hours, timeout=60)
        assert result.returncode == 2 and "--sim-hours" in result.stderr and says in result.stderr, result.stderr
    scripted = run_cli("soak", "trinity_tour", "--sim-hours", "1", timeout=60)
    assert scripted.returncode == 2, scripted.stderr
    assert "trinity_tour/scenario.toml: roles.vital: the scripted drive ends after 2676 ticks" in scripted.stderr


@pytest.mark.soak
@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_the_default_stack_soaks_with_flat_memory_and_no_leak(tmp_path):
    png = tmp_path / "soak.png"
    result = run_cli("soak", "--sim-hours", str(SOAK_SIM_HOURS), "--json", "--png", str(png), "--out",
                     str(tmp_path / "runs"), timeout=3600)
    report = last_json(result.stdout)
    assert result.returncode == 0, report["problems"]
    assert report["problems"] == [] and report["ticks"] == round(SOAK_SIM_HOURS * 3600 / 0.05)
    samples = report["samples"]
    expected = {"router", "conductor", "recorder", "world", "localizer", "vital", "functional", "deliberative",
                "director"}
    assert all(set(s["rss_bytes"]) == expected for s in samples)
    sizes = [s["recording_bytes"] for s in samples]
    assert sizes == sorted(sizes) and sizes[-1] > sizes[len(sizes) // 2] > 0  # the recording grows all along
    assert all(50 << 20 < s["rss_bytes"]["world"] < 2 << 30 for s in samples)
    assert png.stat().st_size > 10_000

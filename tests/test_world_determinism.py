"""The world is a pure function of (scenario, seed): stepped twice it writes the same bytes, and the
same bytes again in processes where numpy, libm and Embree pick other CPU kernels.

    record A == record B (same process);  A == run under NPY_DISABLE_CPU_FEATURES / GLIBC_TUNABLES
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from bus.codec import encode_value
from tests.dispatch import REPO, SETTINGS, assert_took_effect, child_env
from world.harness import WorldHarness

PROBE = """
import hashlib, json, sys
from tests.dispatch import show_setting
shown = show_setting()            # first: this process's setting changes known-sensitive bits
from bus.codec import encode_value
from bus.inproc import run_scenario
from scenarios.loader import load_scenario
out = {}
for name in sys.argv[1:]:
    digest = hashlib.sha256()
    def observe(tick, writes):
        for key in sorted(writes):
            if key.startswith("world/"):
                digest.update(key.encode() + encode_value(writes[key]))
    result = run_scenario(load_scenario(name).with_overrides(ticks=400), observer=observe)
    out[name] = [result.fingerprint, digest.hexdigest()]
print(json.dumps({"runs": out, "setting": shown}))
"""
SCENARIOS = ("trinity_movers", "trinity_dynamic3")


def outputs(seed: int, ticks: int = 150) -> list[bytes]:
    h = WorldHarness("trinity_movers", seed=seed)
    out = [encode_value(h.step({"op": "drive", "speed_mps": 0.08, "steer_rad": 0.3}))]
    out += [encode_value(h.step()) for _ in range(ticks)]
    return out


def test_same_seed_same_bytes_other_seed_other_bytes():
    a, b = outputs(11), outputs(11)
    assert a == b
    c = outputs(12)
    assert c != a


def probe(extra_env: dict) -> dict:
    done = subprocess.run([sys.executable, "-c", PROBE, *SCENARIOS], capture_output=True, text=True,
                          env=child_env(extra_env), timeout=240, cwd=REPO)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def default_runs() -> dict:
    return probe({})["runs"]


@pytest.mark.parametrize("setting", ["numpy without AVX2/FMA3 and AVX-512", "libm without FMA/AVX2"])
def test_same_bytes_under_other_cpu_kernels(setting, default_runs):
    limited = probe(SETTINGS[setting][0])
    assert_took_effect(setting, limited["setting"])
    assert limited["runs"] == default_runs


def test_in_process_runs_repeat_and_the_tour_is_collision_free():
    from bus.inproc import run_scenario
    from scenarios.loader import load_scenario
    collisions, poses = [], []

    def observe(tick, writes):
        if "world/collisions" in writes:
            collisions.extend(writes["world/collisions"]["events"])
            poses.append(writes["world/truth"]["pose"])

    scenario = load_scenario("trinity")
    first = run_scenario(scenario, observer=observe)
    assert collisions == [] and len(poses) == scenario.ticks
    end = poses[-1]
    assert abs(end[0] - 1.15) < 0.06 and abs(end[1] - 0.68) < 0.06       # the tour closes at its start
    assert run_scenario(scenario.with_overrides(ticks=300)).fingerprint == \
        run_scenario(scenario.with_overrides(ticks=300)).fingerprint
    assert first.ticks == scenario.ticks


def test_a_director_edit_reaches_the_world_one_tick_later(tmp_path):
    from bus.inproc import run_scenario
    from scenarios.loader import SCENARIOS_DIR, load_scenario
    text = (SCENARIOS_DIR / "trinity" / "scenario.toml").read_text().replace("ticks = 2700", "ticks = 110")
    for name in ("plan.dxf", "regions.dxf", "topology.txt"):
        text = text.replace(f'"{name}"', f'"{SCENARIOS_DIR / "trinity" / name}"')
    edited = tmp_path / "edited.toml"
    edited.write_text(text + '\n[[events]]\nat_tick = 100\naction = "add_object"\nname = "crate"\nshape = "box"\n'
                      'size_m = [0.1, 0.1, 0.2]\npose = [1.15, 1.45, 0.0]\n')
    plain = tmp_path / "plain.toml"
    plain.write_text(text)
    ranges = {}
    for name, path in (("edited", edited), ("plain", plain)):
        seen = ranges[name] = {}
        run_scenario(load_scenario(path), observer=lambda tick, w, seen=seen: seen.__setitem__(
            tick, w["world/ranges"]["ranges_m"].tolist()) if "world/ranges" in w else None)
    assert all(ranges["edited"][t] == ranges["plain"][t] for t in range(101))
    assert ranges["edited"][101] != ranges["plain"][101]

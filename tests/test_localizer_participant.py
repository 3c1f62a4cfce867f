"""The localizer role: its reads exclude the ground truth, bad params are ScenarioErrors, non-finite
readings are counted drops, and two runs from one seed give the same bytes (also under other CPU features)."""
import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from bus.codec import encode_value
from bus.errors import ScenarioError
from bus.keys import GROUND_TRUTH_KEYS
from bus.participant import Context, Entry, Snapshot
from bus.r250 import R250
from localizer.participant import Localizer
from localizer.synthetic import SyntheticRobot
from scenarios.loader import load_scenario
from tests.dispatch import SETTINGS, assert_took_effect, child_env

ROOT = Path(__file__).resolve().parents[1]
TRINITY = ROOT / "scenarios" / "trinity"


def write_scenario(tmp_path: Path, extra: str = "", particles: int = 200) -> Path:
    text = textwrap.dedent(f"""
        [run]
        name = "loc"
        seed = 5
        dt_s = 0.05
        ticks = 10
        [roles.localizer]
        impl = "localizer.participant:Localizer"
        particles = {particles}
        {extra}
        [robot]
        kind = "ackermann"
        length_m = 0.08
        width_m = 0.06
        wheel_radius_m = 0.01
        wheelbase_m = 0.06
        track_m = 0.05
        center_x_m = 0.03
        start_pose = [1.15, 0.2, 1.5707963267948966]
        [sensors]
        ring = 16
        ring_radius_m = 0.03
        preset = "sonar"
        min_range_m = 0.01
        max_range_m = 1.0
        [maps]
        plan = "{TRINITY / 'plan.dxf'}"
        regions = "{TRINITY / 'regions.dxf'}"
        topology = "{TRINITY / 'topology.txt'}"
    """)
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


def run_ticks(scenario, ticks=6, corrupt=False, trail=None):
    """Step the localizer `ticks` times on a synthetic robot driving north from (1.15, 0.2); `trail`: a list
    that receives the robot's true pose (x, y, theta) after each of its ticks."""
    spec = scenario.role("localizer")
    loc = Localizer()
    loc.setup(Context("localizer", scenario, spec.params, R250(99), scenario.dt_s, scenario.seed))
    from localizer.config import sensor_layout
    from scenarios.robot import robot_config
    layout = sensor_layout("", robot_config(scenario))
    robot = SyntheticRobot(loc.base_plan.segments_m, layout, np.array([[1.15, 1.2]]), [1.15, 0.2, math.pi / 2], seed=1)
    entries, outputs = {}, []
    for tick in range(ticks):
        snap = Snapshot("localizer", tick, frozenset(Localizer.reads), dict(entries))
        outputs.append(encode_value(loc.step(tick, snap)))
        encoders, readings = robot.tick()
        if trail is not None:
            trail.append(robot.pose.copy())
        if corrupt and tick == 2:
            readings = readings.copy()
            readings[3] = np.nan
        entries = {"world/encoders": Entry(encoders, tick, tick + 1),
                   "world/ranges": Entry({"ranges_m": readings}, tick, tick + 1)}
    return loc, outputs


def test_reads_exclude_ground_truth():
    assert not set(Localizer.reads) & GROUND_TRUTH_KEYS
    assert Localizer.role == "localizer" and Localizer.period == 1


def test_bad_params_are_scenario_errors(tmp_path):
    with pytest.raises(ScenarioError, match="particles"):
        load_scenario(write_scenario(tmp_path, particles=0))
    for extra, field in (('init = "everywhere"', "init"),
                         ('relocalize_below = 77', "relocalize_below"), ('init = "region"\ninit_region = 99', "init_region"),
                         ('thresholds = 1', "thresholds")):
        with pytest.raises(ScenarioError, match=field):
            load_scenario(write_scenario(tmp_path, extra))


TRACK_TICKS = 60   # 3 s at 0.04 m/s: the robot is 12 cm from its start


def test_entries_and_nonfinite_readings_are_counted_and_the_estimate_follows_the_robot(tmp_path):
    scenario = load_scenario(write_scenario(tmp_path, 'init = "known"'))
    trail = []
    loc, outputs = run_ticks(scenario, ticks=TRACK_TICKS, corrupt=True, trail=trail)
    from bus.codec import decode_value
    last = decode_value(outputs[-1])
    est = last["estimate"]
    assert set(est) == {"x_m", "y_m", "theta_rad", "probability", "dispersion_m", "grouped", "localized",
                        "cycles_localized"}
    assert all(math.isfinite(est[k]) for k in ("x_m", "y_m", "theta_rad", "probability", "dispersion_m"))
    seen = trail[-2]                                       # the last step used the sensing of the tick before
    assert math.hypot(seen[0] - 1.15, seen[1] - 0.2) > 0.08   # the robot left its start: a frozen filter fails
    assert math.hypot(est["x_m"] - seen[0], est["y_m"] - seen[1]) < 0.03
    assert decode_value(outputs[50])["particles"].shape == (200, 4) and last["filtered"]["points"].shape[1] == 2
    assert last["dropped"] == 1


@pytest.mark.parametrize(("extra", "expected"), [("", [0, 10, 20]), ("particles_period = 1", list(range(25))),
                                                  ("particles_period = 7", [0, 7, 14, 21])])
def test_the_particle_set_is_written_every_particles_period_ticks(tmp_path, extra, expected):
    from bus.codec import decode_value
    _, outputs = run_ticks(load_scenario(write_scenario(tmp_path, extra)), ticks=25)
    written = [decode_value(o) for o in outputs]
    assert [tick for tick, w in enumerate(written) if "particles" in w] == expected
    assert all({"estimate", "filtered", "dropped"} <= set(w) for w in written)
    assert all(w["particles"].shape == (200, 4) for w in written if "particles" in w)
    with pytest.raises(ScenarioError, match="particles_period"):
        load_scenario(write_scenario(tmp_path, "particles_period = 0"))


def test_two_runs_give_identical_bytes(tmp_path):
    scenario = load_scenario(write_scenario(tmp_path))
    _, a = run_ticks(scenario)
    _, b = run_ticks(scenario)
    assert a == b


def run_in_child(path: Path, env: dict) -> dict:
    """run_ticks in a child process under dispatch setting `env` -> {"digest" of its outputs, "setting"}."""
    code = textwrap.dedent(f"""
        import hashlib, json, sys
        from tests.dispatch import show_setting
        shown = show_setting()
        sys.path.insert(0, {str(ROOT / 'tests')!r})
        from test_localizer_participant import run_ticks
        from scenarios.loader import load_scenario
        _, out = run_ticks(load_scenario({str(path)!r}))
        print(json.dumps({{"digest": hashlib.sha256(b"".join(out)).hexdigest(), "setting": shown}}))
    """)
    done = subprocess.run([sys.executable, "-c", code], env=child_env(env), capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def default_child(tmp_path_factory) -> tuple[Path, dict]:
    path = write_scenario(tmp_path_factory.mktemp("dispatch"))
    return path, run_in_child(path, {})


@pytest.mark.parametrize("setting", ["numpy without AVX2/FMA3 and AVX-512", "libm without FMA/AVX2"])
def test_same_bytes_with_other_cpu_features(default_child, setting):
    path, plain = default_child
    limited = run_in_child(path, SETTINGS[setting][0])
    assert_took_effect(setting, limited["setting"])
    assert limited["digest"] == plain["digest"]


def test_checkpoint_restores_the_same_outputs_and_swaps_implementation(tmp_path):
    scenario = load_scenario(write_scenario(tmp_path, 'init = "known"'))
    loc, _ = run_ticks(scenario, ticks=4)
    state = loc.state()
    spec = scenario.role("localizer")
    twin = Localizer()
    twin.setup(Context("localizer", scenario, spec.params, R250(1234), scenario.dt_s, scenario.seed))
    twin.restore(state)
    assert twin.filter.particles.tobytes() == loc.filter.particles.tobytes()     # the cloud itself, not a re-draw
    assert twin.rng.state() == loc.rng.state()
    snap = Snapshot("localizer", 4, frozenset(Localizer.reads), {})
    assert encode_value(twin.step(4, snap)) == encode_value(loc.step(4, snap))
    from localizer.participant import AmclLocalizer
    other = AmclLocalizer()
    other.setup(Context("localizer", scenario, spec.params, R250(5), scenario.dt_s, scenario.seed))
    other.restore(state)                              # another implementation: starts around the estimate
    centre = other.filter.particles[:, :2].mean(axis=0)
    assert np.hypot(*(centre - np.array([state["last"]["pose"][0], state["last"]["pose"][1]]))) < 0.03


def test_map_updates_reach_the_sensor_model(tmp_path):
    scenario = load_scenario(write_scenario(tmp_path, 'init = "known"'))
    loc, _ = run_ticks(scenario, ticks=2)
    front = np.array([[1.1, 0.5], [1.2, 0.5], [1.2, 0.55], [1.1, 0.55]])    # 30 cm ahead of the start
    pose = np.array([[1.15, 0.2, math.pi / 2]])
    before = loc.filter.model.simulate(pose)[0, 0]                              # sensor 0 looks ahead
    entries = {"functional/map_updates": Entry({"version": 1, "ops": [{"op": "add", "id": "box", "points_m": front,
                                                                       "closed": True}]}, 1, 1)}
    loc.step(2, Snapshot("localizer", 2, frozenset(Localizer.reads), entries))
    assert loc.filter.model.simulate(pose)[0, 0] < before - 0.3
    assert not loc.filter.inside.is_free(np.array([[1.15, 0.52]]))[0]
    bad = {"functional/map_updates": Entry({"version": 2, "ops": [{"op": "remove", "id": "nope"}]}, 2, 1)}
    loc.step(3, Snapshot("localizer", 3, frozenset(Localizer.reads), bad))
    assert loc.dropped == 1 and loc.map_version == 1


def test_checkpoint_restores_the_rival_search_and_the_peak_test(tmp_path):
    """The calibrated rule from a global start: the rival cloud's particles and evidence and the peak test's
    smoothed similarities are part of the checkpoint, so a restored twin writes the same bytes."""
    scenario = load_scenario(write_scenario(tmp_path, 'init = "uniform"\nlocalized_rule = "calibrated"'))
    loc, _ = run_ticks(scenario, ticks=5)
    assert loc.filter.rival is not None and loc.filter.peak is not None and loc.filter.peak.fast is not None
    state = loc.state()
    spec = scenario.role("localizer")
    twin = Localizer()
    twin.setup(Context("localizer", scenario, spec.params, R250(1234), scenario.dt_s, scenario.seed))
    twin.restore(state)
    assert twin.filter.rival.particles.tobytes() == loc.filter.rival.particles.tobytes()
    assert twin.filter.rival.log_odds == loc.filter.rival.log_odds
    assert twin.filter.peak.fast.tobytes() == loc.filter.peak.fast.tobytes()
    readings = loc.filter.model.sense(loc.filter.particles[:1, :3], R250(8))[0]
    entries = {"world/ranges": Entry({"ranges_m": readings}, 5, 6)}
    snap = Snapshot("localizer", 6, frozenset(Localizer.reads), entries)
    assert encode_value(twin.step(6, snap)) == encode_value(loc.step(6, snap))
    assert twin.filter.rival.particles.tobytes() == loc.filter.rival.particles.tobytes()
    assert loc.filter.rival.particles.tobytes() != state["rival"]["particles"].tobytes()    # the step updated it

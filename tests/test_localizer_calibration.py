"""The localized rule derived from the map and the sensors: the calibration's physics, the rule on synthetic
readings (a true pose is localized, a wrong pose is not), the defaults that follow the robot and the map,
the bad inputs named before the run, and determinism (bits across CPU features, in-process and Zenoh)."""
import json
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_localizer_filter import LAYOUT, MODEL, PLAN, WAYPOINTS, drive  # noqa: E402
from test_localizer_participant import write_scenario  # noqa: E402

from bus.errors import ScenarioError  # noqa: E402
from bus.r250 import R250  # noqa: E402
from localizer.calibration import calibrate  # noqa: E402
from localizer.config import parse_config, table_bytes, table_cell_for  # noqa: E402
from localizer.mcl import ThesisMCL  # noqa: E402
from localizer.motion import Kinematics  # noqa: E402
from localizer.sensor_model import SensorLayout, SensorModel  # noqa: E402
from localizer.synthetic import SyntheticRobot  # noqa: E402
from scenarios.loader import load_scenario  # noqa: E402
from tests.dispatch import REPO, SETTINGS, assert_took_effect, child_env  # noqa: E402

ROBOT = SimpleNamespace(kind="ackermann", encoder_error_rel=0.10, steer_encoder_error_rel=0.10)
START = (1.15, 0.2, math.pi / 2)
CALIBRATION = calibrate(MODEL, PLAN.free_grid, PLAN.inside_grid, R250(7))


def test_noisier_sensors_score_lower_at_the_true_pose():
    noisy = SensorLayout.ring(16, 0.03, error=0.15)
    model = SensorModel(PLAN.segments_m, PLAN.bounds_m, noisy)
    coarse = calibrate(model, PLAN.free_grid, PLAN.inside_grid, R250(7))
    c = CALIBRATION
    assert c.q01 <= c.q05 < c.mean < 1.0
    assert 0.02 < c.resolution_m < 0.12          # Trinity's 1 m sonars: measured 5.3 cm
    assert coarse.mean < c.mean - 0.02           # measured 0.93 -> 0.91
    assert coarse.q01 < c.q01


def calibrated_filter(seed, particles=300, **params):
    config = parse_config("test", {"particles": particles, **params}).resolved(ROBOT, PLAN.bounds_m, CALIBRATION)
    return ThesisMCL(MODEL, PLAN.free_grid, PLAN.inside_grid, Kinematics("ackermann", wheelbase_m=0.06),
                     config.mcl_params(), R250(seed)), config


def test_the_calibrated_thresholds_come_from_the_measurement():
    _, config = calibrated_filter(1)
    c = CALIBRATION
    assert config.localized_probability == pytest.approx(c.mean - c.std)
    assert config.relocalize_below == c.q01 and config.group_similarity == c.mean
    assert config.group_radius_m == pytest.approx(3 * c.resolution_m) and config.localized_dispersion_m == pytest.approx(c.resolution_m / 2)
    explicit = parse_config("t", {"localized_probability": 0.5}).resolved(ROBOT, PLAN.bounds_m, CALIBRATION)
    assert explicit.localized_probability == 0.5 and explicit.group_radius_m == pytest.approx(3 * c.resolution_m)
    thesis = parse_config("t", {"localized_rule": "thesis"}).resolved(ROBOT, PLAN.bounds_m)
    assert (thesis.localized_probability, thesis.localized_dispersion_m, thesis.group_similarity,
            thesis.group_radius_m, thesis.relocalize_below) == (0.90, 0.02, 0.95, 0.05, 0.77)
    with pytest.raises(ValueError, match="Calibration"):
        parse_config("t", {}).resolved(ROBOT, PLAN.bounds_m)


@pytest.mark.parametrize("seed", [1, 2])
def test_a_true_pose_is_localized_within_100_cycles_and_then_tracks(seed):
    mcl, _ = calibrated_filter(seed)
    mcl.init_known(*START, 0.04, math.radians(4.0))
    robot = SyntheticRobot(PLAN.segments_m, LAYOUT, WAYPOINTS, list(START), seed=seed)
    errors, localized = drive(mcl, robot, 150)
    assert localized[:100].any()                  # measured: cycle 43 and 79
    assert errors[localized].max() < 0.03         # measured 1.6-1.7 cm


@pytest.mark.parametrize("seed", [1, 2])
def test_a_wrong_pose_believed_at_99_percent_is_never_declared_localized(seed):
    """Particles in the north-west room, the robot in the central corridor: the sonars contradict the belief,
    which must never pass the rule (a 99 % start would pass the thesis's probability threshold at once)."""
    mcl, _ = calibrated_filter(seed)
    mcl.init_known(0.45, 2.0, 0.0, 0.04, math.radians(4.0), 0.99)
    robot = SyntheticRobot(PLAN.segments_m, LAYOUT, WAYPOINTS, list(START), seed=seed)
    errors, localized = drive(mcl, robot, 300)
    assert errors[0] > 1.0
    assert not (localized & (errors > 0.10)).any()


def test_motion_noise_follows_the_robots_encoder_errors():
    robot = SimpleNamespace(kind="differential", encoder_error_rel=0.03, steer_encoder_error_rel=0.0)
    config = parse_config("t", {"localized_rule": "thesis"}).resolved(robot, PLAN.bounds_m)
    assert (config.noise_distance, config.noise_turn) == (0.03, 0.03)
    ackermann = SimpleNamespace(kind="ackermann", encoder_error_rel=0.02, steer_encoder_error_rel=0.07)
    config = parse_config("t", {"localized_rule": "thesis", "noise_turn": 0.2}).resolved(ackermann, PLAN.bounds_m)
    assert (config.noise_distance, config.noise_turn) == (0.02, 0.2)


def test_the_table_cell_is_the_finest_that_fits_the_memory_budget():
    trinity = (0.0, 0.0, 2.48, 2.48)
    assert table_cell_for(trinity, 360, 256.0) == 0.01                       # 44 MB at 1 cm
    floor = (0.0, 0.0, 50.0, 17.0)
    cell = table_cell_for(floor, 360, 256.0)
    assert table_bytes(floor, cell, 360) <= 256e6 < table_bytes(floor, cell - 0.001, 360)
    assert 0.04 < cell < 0.06                                                # 6.1 GB at 1 cm


def test_a_table_too_big_for_memory_is_a_scenario_error_naming_the_cell(tmp_path):
    with pytest.raises(ScenarioError, match="table_cell_m") as info:
        load_scenario(write_scenario(tmp_path, "table_cell_m = 0.002"))
    assert "0.01" in str(info.value)                                        # the fix names the cell that fits


def test_sensors_that_reach_no_wall_are_a_scenario_error(tmp_path):
    """Particles kept 30 cm off the walls, sonars reaching 2 cm (5 cm with the ring's radius)."""
    path = write_scenario(tmp_path, "clearance_m = 0.3")
    path.write_text(path.read_text().replace("max_range_m = 1.0", "max_range_m = 0.02"))
    with pytest.raises(ScenarioError, match="max_range_m"):
        load_scenario(path)
    path.write_text(path.read_text().replace("max_range_m = 0.02", "max_range_m = 0.35"))
    load_scenario(path)                                                   # the control: a wall in reach


def test_a_robot_wider_than_every_room_is_a_scenario_error(tmp_path):
    path = write_scenario(tmp_path)
    path.write_text(path.read_text().replace("width_m = 0.06", "width_m = 3.0"))
    with pytest.raises(ScenarioError, match="no free space"):
        load_scenario(path)


CHILD = """
import json, sys
from tests.dispatch import show_setting
shown = show_setting()
sys.path.insert(0, "tests")
from test_localizer_calibration import CALIBRATION
print(json.dumps({"bits": [float(v).hex() for v in (CALIBRATION.mean, CALIBRATION.std, CALIBRATION.q01,
                  CALIBRATION.q05, CALIBRATION.resolution_m)], "setting": shown}))
"""


def test_the_calibration_has_the_same_bits_with_other_cpu_features():
    out = {}
    for name, env in (("plain", {}), ("limited", SETTINGS["all of them"][0])):
        done = subprocess.run([sys.executable, "-c", CHILD], env=child_env(env), capture_output=True, text=True,
                              cwd=REPO, timeout=240)
        assert done.returncode == 0, done.stderr
        out[name] = json.loads(done.stdout.strip().splitlines()[-1])
    assert_took_effect("all of them", out["limited"]["setting"])
    assert out["limited"]["bits"] == out["plain"]["bits"]


def test_trinity_with_the_calibrated_rule_is_deterministic_in_process_and_over_zenoh(tmp_path):
    """The shipped Trinity run (world, driver, localizer) with the calibrated rule instead of the thesis's:
    the Zenoh processes load the scenario file, so it is a copy without the switch."""
    import shutil
    from bus.inproc import run_scenario
    from bus.launcher import run_zenoh
    copy = tmp_path / "trinity"
    shutil.copytree(REPO / "scenarios" / "trinity", copy)
    text = (copy / "scenario.toml").read_text()
    (copy / "scenario.toml").write_text("\n".join(l for l in text.splitlines() if not l.startswith("localized_rule")))
    sc = load_scenario(copy / "scenario.toml").with_overrides(ticks=60)
    assert sc.role("localizer").params.get("localized_rule") is None
    first, second = run_scenario(sc), run_scenario(sc)
    assert first.fingerprint == second.fingerprint
    over_zenoh = run_zenoh(sc, tmp_path / "z", "det-calibrated", record=False)
    assert over_zenoh.fingerprint == first.fingerprint and over_zenoh.dropped == 0

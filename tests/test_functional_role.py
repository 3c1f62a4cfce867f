"""The functional role: its params are checked at load time, malformed entries are counted and ignored, a
failed plan stops the robot, MIDA and MMPT, and the role's runs are deterministic in-process and over Zenoh."""
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from bus.errors import ScenarioError
from bus.inproc import run_scenario
from bus.keys import GROUND_TRUTH_KEYS
from bus.launcher import run_zenoh
from bus.participant import Context, Entry, Snapshot
from bus.r250 import R250
from layers.functional import Functional
from layers.mida import TargetIndicator, advance
from layers.mmpt import RegionMonitor
from maps.scenario import load_maps
from scenarios.loader import load_scenario

TRINITY = Path(__file__).resolve().parents[1] / "scenarios" / "trinity"


def write(tmp_path: Path, functional: str = "", ticks: int = 40, particles: int = 100) -> Path:
    text = textwrap.dedent(f"""
        [run]
        name = "functional"
        seed = 3
        dt_s = 0.05
        ticks = {ticks}
        [roles.world]
        impl = "world.participant:World"
        [roles.vital]
        impl = "layers.scripted:ScriptedDriver"
        speed_mps = 0.085
        path = [{{straight_m = 0.40}}, {{turn_deg = 90.0, radius_m = 0.15}}]
        [roles.localizer]
        impl = "localizer.participant:Localizer"
        particles = {particles}
        init = "known"
        wall_thickness_m = 0.02
        [roles.functional]
        impl = "layers.functional:Functional"
        {functional}
        [world]
        plan = "{TRINITY / 'plan.dxf'}"
        wall_thickness_m = 0.02
        [[world.objects]]
        name = "box"
        shape = "box"
        size_m = [0.10, 0.10, 0.12]
        pose = [1.05, 1.10, 0.0]
        [maps]
        plan = "{TRINITY / 'plan.dxf'}"
        regions = "{TRINITY / 'regions.dxf'}"
        topology = "{TRINITY / 'topology.txt'}"
        [robot]
        kind = "ackermann"
        length_m = 0.08
        width_m = 0.06
        height_m = 0.06
        wheel_radius_m = 0.01
        wheelbase_m = 0.06
        track_m = 0.05
        start_pose = [1.15, 0.68, 1.5707963267948966]
        [sensors]
        ring = 16
        preset = "sonar"
        ring_radius_m = 0.03
        z_m = 0.04
        min_range_m = 0.01
        max_range_m = 1.0
    """)
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


class Driver:
    """Steps one Functional by hand, one blackboard snapshot per tick."""

    def __init__(self, scenario):
        spec = scenario.role("functional")
        self.role = Functional()
        self.role.setup(Context("functional", scenario, spec.params, R250(1), scenario.dt_s, scenario.seed))
        self.tick, self.entries = 0, {}

    def step(self, **writes):
        for key, value in writes.items():
            self.entries[key.replace("__", "/")] = Entry(value, self.tick - 1, self.tick)
        out = self.role.step(self.tick, Snapshot("functional", self.tick, frozenset(self.role.reads), dict(self.entries)))
        self.tick += 1
        return out


def estimate(x=1.15, y=0.68, theta=math.pi / 2, localized=True, streak=None):
    """A localizer/estimate; `streak` (cycles_localized) 20 when localized, else 0 (the rule failed)."""
    return {"x_m": x, "y_m": y, "theta_rad": theta, "probability": 0.95, "dispersion_m": 0.01, "grouped": 0.95,
            "localized": localized, "cycles_localized": (20 if localized else 0) if streak is None else streak}


def test_reads_exclude_ground_truth_and_keys_are_params(tmp_path):
    assert not set(Functional.reads) & GROUND_TRUTH_KEYS
    scenario = load_scenario(write(tmp_path, 'estimate_key = "localizer_2/estimate"'))
    driver = Driver(scenario)
    assert "localizer_2/estimate" in driver.role.reads and "localizer/estimate" not in driver.role.reads


@pytest.mark.parametrize("params, field", [
    ("goals = [[1.0]]", "goals[0]"), ("goals = 3", "goals"), ('goals = [[1.0, "a"]]', "goals[0]"),
    ("goal_tolerance_m = -0.1", "goal_tolerance_m"), ("life_readings = 0", "life_readings"),
    ("goal_margin_m = 0.05", "goal_margin_m"), ("goal_margin_m = -0.01", "goal_margin_m"),
    ("merge_range_frac = -0.1", "merge_range_frac"), ('plan_key = "plan"', "plan_key"), ("speed = 1", "speed"),
    ("reverse_above_deg = 30", "ahead_below_deg"), ("reverse_above_rad = 120", "reverse_above_rad"),
])
def test_bad_params_are_scenario_errors(tmp_path, params, field):
    with pytest.raises(ScenarioError, match=field.replace("[", r"\[")):
        load_scenario(write(tmp_path, params))


def test_malformed_entries_are_counted_and_ignored(tmp_path):
    driver = Driver(load_scenario(write(tmp_path, "goals = [[1.15, 2.2]]")))
    driver.step()
    out = driver.step(localizer__estimate={"x_m": "here"}, world__ranges={"ranges_m": [1.0, 2.0]},
                      director__events=[{"action": "goal", "goal_m": [1.0, math.inf]}],
                      localizer__filtered={"sensors": [1], "readings_m": [0.5], "points": [[1.0]], "longer": [False]})
    assert out["dropped"] == 3 and out["state"]["state"] == "wandering"       # the estimate: never localized
    out = driver.step(localizer__estimate=estimate(),
                      deliberative__plan={"request_id": "one", "status": "ok", "waypoints_m": np.zeros((0, 2))})
    assert out["state"]["state"] == "following_plan" and out["state"]["behaviours"] == ["stop"]
    assert out["plan_request"]["request_id"] == 1 and out["plan_request"]["reason"] == "new_goal"
    out = driver.step(deliberative__plan={"request_id": 1, "status": "ok", "waypoints_m": np.full((2, 2), np.nan)})
    assert out["dropped"] == 5 and out["state"]["behaviours"] == ["stop"] and out["target"]["target_m"] is None


def test_an_unreachable_goal_stops_the_robot_then_the_next_goal_is_pursued(tmp_path):
    driver = Driver(load_scenario(write(tmp_path, "goals = [[0.5, 0.5], [1.15, 2.2]]")))
    driver.step()
    out = driver.step(localizer__estimate=estimate())
    assert out["plan_request"]["goal_m"].tolist() == [0.5, 0.5]
    out = driver.step(deliberative__plan={"request_id": 1, "goal": [0.5, 0.5], "status": "unreachable",
                                          "waypoints_m": np.zeros((0, 2))})
    assert (out["state"]["state"], out["state"]["reason"], out["state"]["behaviours"]) == \
        ("stopped", "unreachable", ["stop"])
    out = driver.step()
    assert out["state"]["state"] == "following_plan" and out["plan_request"]["goal_m"].tolist() == [1.15, 2.2]
    out = driver.step(deliberative__plan={"request_id": 2, "goal": [1.15, 2.2], "status": "goal_occupied",
                                          "waypoints_m": np.zeros((0, 2))})
    assert out["state"]["state"] == "stopped" and out["state"]["goal_index"] == -1
    for _ in range(3):
        out = driver.step()
        assert out["state"]["behaviours"] == ["stop"] and "plan_request" not in out


def test_a_plan_is_followed_waypoint_by_waypoint_and_the_goal_reached(tmp_path):
    driver = Driver(load_scenario(write(tmp_path, "goals = [[1.15, 1.2]]")))
    driver.step()
    driver.step(localizer__estimate=estimate())
    path = np.array([[1.15, 0.68], [1.15, 0.9], [1.15, 1.2]])
    out = driver.step(deliberative__plan={"request_id": 1, "status": "ok", "waypoints_m": path})
    assert out["state"]["behaviours"] == ["goto", "avoid"] and out["target"]["target_m"].tolist() == [1.15, 0.9]
    out = driver.step(localizer__estimate=estimate(y=0.88))
    assert out["target"]["target_m"].tolist() == [1.15, 1.2] and out["target"]["final"]
    out = driver.step(localizer__estimate=estimate(y=0.88, theta=-math.pi / 2))
    assert out["state"]["state"] == "reversing" and out["state"]["behaviours"] == ["reverse"]
    out = driver.step(localizer__estimate=estimate(y=0.9))
    assert out["state"]["state"] == "following_plan" and out["state"]["reason"] == "target_ahead"
    out = driver.step(localizer__estimate=estimate(y=1.17))
    assert (out["state"]["state"], out["state"]["reason"]) == ("stopped", "goal_reached")


def test_with_a_goal_margin_the_estimate_must_come_within_the_tolerance_minus_the_margin(tmp_path):
    """goal_tolerance_m 5 cm, goal_margin_m 2 cm: 4 cm from the goal is not yet reached, 2.9 cm is."""
    driver = Driver(load_scenario(write(tmp_path, "goals = [[1.15, 1.2]]\ngoal_margin_m = 0.02")))
    driver.step()
    driver.step(localizer__estimate=estimate())
    path = np.array([[1.15, 0.68], [1.15, 1.2]])
    driver.step(deliberative__plan={"request_id": 1, "status": "ok", "waypoints_m": path})
    out = driver.step(localizer__estimate=estimate(y=1.16))
    assert out["state"]["state"] == "following_plan" and out["target"]["final"]
    out = driver.step(localizer__estimate=estimate(y=1.171))
    assert (out["state"]["state"], out["state"]["reason"]) == ("stopped", "goal_reached")


def test_a_short_loss_is_held_a_long_one_goes_back_to_wandering_and_asks_again(tmp_path):
    driver = Driver(load_scenario(write(tmp_path, "goals = [[1.15, 1.2]]\nlost_after_s = 0.2")))
    driver.step()
    driver.step(localizer__estimate=estimate())
    driver.step(deliberative__plan={"request_id": 1, "status": "ok", "waypoints_m": np.array([[1.15, 1.2]])})
    states = [driver.step(localizer__estimate=estimate(localized=False))["state"]["state"] for _ in range(5)]
    assert states[:3] == ["following_plan"] * 3 and states[-1] == "wandering"
    out = driver.step(localizer__estimate=estimate())
    assert out["plan_request"]["reason"] == "relocalized" and out["plan_request"]["request_id"] == 2


def test_only_cycles_where_the_rule_failed_count_towards_lost(tmp_path):
    """One failed cycle, then the rule holds again while its streak grows back (not yet `localized`): the
    plan is held however long that takes; two more failures (three in all, lost_after_s = 0.15) lose it."""
    driver = Driver(load_scenario(write(tmp_path, "goals = [[1.15, 1.2]]\nlost_after_s = 0.15")))
    driver.step()
    driver.step(localizer__estimate=estimate())
    driver.step(deliberative__plan={"request_id": 1, "status": "ok", "waypoints_m": np.array([[1.15, 1.2]])})
    states = [driver.step(localizer__estimate=estimate(localized=False))["state"]["state"]]
    states += [driver.step(localizer__estimate=estimate(localized=False, streak=k))["state"]["state"]
               for k in range(1, 9)]
    assert states == ["following_plan"] * 9
    states = [driver.step(localizer__estimate=estimate(localized=False))["state"]["state"] for _ in range(2)]
    assert states == ["following_plan", "wandering"]


def test_mida_advances_past_reached_waypoints_never_past_the_goal():
    path = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [0.3, 0.0]])
    assert advance(path, 0, 0.0, 0.0, 0.02) == 1
    assert advance(path, 1, 0.19, 0.0, 0.02) == 3
    assert advance(path, 3, 0.3, 0.0, 0.02) == 3
    mida = TargetIndicator(0.02)
    mida.follow(path, 7)
    mida.update(0.11, 0.01)
    assert mida.entry()["target_m"].tolist() == [0.2, 0.0] and mida.entry()["request_id"] == 7


def test_mmpt_names_rooms_and_doors_of_trinity():
    maps = load_maps(load_scenario("trinity"))
    monitor = RegionMonitor(maps.regions, maps.topology)
    assert monitor.region(0.4, 2.0) == (1, "room1")
    assert monitor.region(1.15, 0.68) == (6, "corridor_c")
    assert monitor.region(2.2, 0.6) == (3, "room3")
    door = [r for r in maps.regions.regions if r.id == 8][0].points_m.mean(axis=0)
    assert monitor.region(*door) == (8, "door1")
    assert monitor.region(-1.0, -1.0) == (-1, "")


def test_in_process_twice_and_over_zenoh_give_one_fingerprint(tmp_path):
    scenario = load_scenario(write(tmp_path, "goals = [[1.15, 2.2]]", ticks=40, particles=60))
    first, second = run_scenario(scenario), run_scenario(scenario)
    assert first.fingerprint == second.fingerprint and first.dropped == 0
    over_zenoh = run_zenoh(scenario, tmp_path / "z", "det-functional", record=False, missing_timeout_s=120.0)
    assert over_zenoh.fingerprint == first.fingerprint


def test_an_operator_goal_is_pursued_after_the_list(tmp_path):
    driver = Driver(load_scenario(write(tmp_path, "goals = [[1.15, 0.70]]")))
    driver.step()
    driver.step(localizer__estimate=estimate())
    out = driver.step(deliberative__plan={"request_id": 1, "status": "ok", "waypoints_m": np.array([[1.15, 0.70]])})
    assert out["state"]["reason"] == "goal_reached" and out["state"]["goal_index"] == -1
    out = driver.step(director__events=[{"action": "set_door", "name": "door1", "state": "open"},
                                        {"action": "goal", "goal_m": [0.46, 1.97]}])
    assert out["state"]["state"] == "following_plan" and out["plan_request"]["goal_m"].tolist() == [0.46, 1.97]
    assert out["state"]["goal_index"] == 1 and out["dropped"] == 0


def test_a_checkpoint_resumes_with_the_same_outputs(tmp_path):
    from bus.codec import decode_value, encode_value
    scenario = load_scenario(write(tmp_path, "goals = [[1.15, 1.2]]"))
    driver = Driver(scenario)
    driver.step()
    driver.step(localizer__estimate=estimate(), world__ranges={"ranges_m": np.full(16, 0.5)})
    filtered = {"sensors": np.array([0, 1]), "readings_m": np.array([0.2, 0.21]),
                "points": np.array([[1.15, 0.9], [1.1, 0.88]]), "longer": np.array([False, False])}
    driver.step(deliberative__plan={"request_id": 1, "status": "ok", "waypoints_m": np.array([[1.15, 1.2]])},
                localizer__filtered=filtered)
    twin = Driver(scenario)
    twin.role.restore(decode_value(encode_value(driver.role.state())))
    twin.tick, twin.entries = driver.tick, dict(driver.entries)
    moved = dict(localizer__estimate=estimate(y=0.75), localizer__filtered=filtered,
                 world__ranges={"ranges_m": np.full(16, 0.4)})
    for _ in range(3):
        assert encode_value(twin.step(**moved)) == encode_value(driver.step(**moved))


def following(tmp_path, params=""):
    """A Driver whose automaton follows a plan from (1.15, 0.68) north to (1.15, 1.2)."""
    driver = Driver(load_scenario(write(tmp_path, "goals = [[1.15, 1.2]]\n" + params)))
    driver.step()
    driver.step(localizer__estimate=estimate())
    out = driver.step(deliberative__plan={"request_id": 1, "status": "ok",
                                          "waypoints_m": np.array([[1.15, 0.68], [1.15, 1.2]])})
    assert out["state"]["behaviours"] == ["goto", "avoid"]
    return driver


def test_no_progress_for_too_long_asks_for_a_new_plan(tmp_path):
    driver = following(tmp_path, "no_progress_s = 1.0")
    requests = [driver.step(localizer__estimate=estimate()).get("plan_request") for _ in range(25)]
    asked = [r for r in requests if r is not None]
    assert len(asked) == 1 and asked[0]["reason"] == "blocked" and asked[0]["request_id"] == 2
    assert requests.index(asked[0]) >= 18                     # 1 s of 0.05 s ticks, not before


def test_an_imminent_collision_held_asks_for_a_new_plan_a_passing_one_does_not(tmp_path):
    driver = following(tmp_path, "collision_s = 0.5")
    close = np.full(16, 0.5)
    close[0] = 0.02                                           # the front sensor
    moving = [estimate(y=0.68 + 0.005 * k) for k in range(40)]
    outs = [driver.step(localizer__estimate=moving[k], world__ranges={"ranges_m": close if k % 5 else np.full(16, 0.5)})
            for k in range(8)]
    assert not any("plan_request" in o for o in outs)          # interrupted: never 10 ticks in a row
    outs = [driver.step(localizer__estimate=moving[8 + k], world__ranges={"ranges_m": close}) for k in range(12)]
    asked = [o["plan_request"] for o in outs if "plan_request" in o]
    assert [a["reason"] for a in asked] == ["blocked"]


def test_a_static_obstacle_on_the_path_enters_the_map_and_asks_for_a_new_plan(tmp_path):
    driver = following(tmp_path)
    wall = np.column_stack([np.linspace(1.00, 1.30, 16), np.full(16, 0.95)])     # across the path, 27 cm ahead
    filtered = {"sensors": np.zeros(16, dtype=np.int64), "readings_m": np.full(16, 0.27), "points": wall,
                "longer": np.zeros(16, dtype=bool)}
    ranges = np.full(16, 0.5)
    ranges[[15, 0, 1]] = 0.21                                 # the front sensors' cones end on the obstacle
    outs = [driver.step(localizer__estimate=estimate(), localizer__filtered=filtered, world__ranges={"ranges_m": ranges})
            for _ in range(60)]
    changed = [o for o in outs if "plan_request" in o]
    assert changed and changed[0]["plan_request"]["reason"] == "map_changed"
    update = changed[0]["map_updates"]
    assert update["version"] == 1 and update["ops"][0]["op"] == "add"
    polygon = update["ops"][0]["points_m"]
    assert polygon[:, 1].min() > 0.95 - 0.03 and polygon[:, 1].max() < 0.95 + 0.03
    assert changed[0]["state"]["behaviours"] == ["stop"]      # waits for the new plan

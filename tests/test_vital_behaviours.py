"""The vital layer's behaviours, fusion rules and arbiter, and the role's handling of bad input and params.

Readings are cast from simple geometry (a wall parallel to the robot, a wall ahead) on the Trinity
robot's 16-sonar ring, so the assertions are physical: which way the robot turns, how fast it goes.
"""
from __future__ import annotations

import math
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest

from bus.codec import encode_value
from bus.errors import ScenarioError
from bus.participant import Context, Entry, Snapshot
from bus.r250 import R250
from layers.arbiter import Arbiter, Target, command_for, fuse, speed_for
from layers.behaviours import (Pose, Reverse, ReverseParams, SensorRing, Wander, WanderParams, angle_of,
                               avoid_obstacles, go_to_target, unit)
from layers.vital import Vital, parse_params
from scenarios.loader import load_scenario
from scenarios.robot import parse_robot
from world import kinematics

ROOT = Path(__file__).resolve().parents[1]


def shipped_robot(name: str):
    """The robot and sensors of a shipped scenario (read without loading its roles)."""
    data = tomllib.loads((ROOT / "scenarios" / name / "scenario.toml").read_text())
    return parse_robot(name, data["robot"], data["sensors"])


@pytest.fixture(scope="module")
def robot():
    return shipped_robot("trinity")


@pytest.fixture(scope="module")
def ring(robot):
    return SensorRing.of_robot(robot)


def wall_readings(robot, ring: SensorRing, left_m: float | None = None, ahead_m: float | None = None) -> np.ndarray:
    """Readings (16,) of walls at y = left_m (parallel, on the left) and/or x = ahead_m (across the way),
    robot frame, measured from the footprint's centre; nothing else in range."""
    out = ring.max_range_m.copy()
    cx = robot.center_x_m
    for i, s in enumerate(robot.sensors):
        c, si = ring.cos_yaw[i], ring.sin_yaw[i]
        if left_m is not None and si > 1e-9:
            out[i] = min(out[i], (left_m - s.y_m) / si)
        if ahead_m is not None and c > 1e-9:
            out[i] = min(out[i], (cx + ahead_m - s.x_m) / c)
    return np.minimum(out, ring.max_range_m)


def test_sensor_ring_measures_clearance_from_the_body(robot, ring):
    """The front sonar sits 1 cm behind the 8 cm body's nose, the side ones on its flanks."""
    assert ring.n_sensors == 16
    assert ring.body_m[0] == pytest.approx(0.01) and ring.body_m[4] == pytest.approx(0.0, abs=1e-12)
    clear = ring.clearances_m(wall_readings(robot, ring, ahead_m=0.10))
    assert clear[0] == pytest.approx(0.06)        # 10 cm from the centre = 6 cm from the nose
    assert math.isinf(clear[8])                   # the rear sonar sees nothing


def test_avoid_turns_away_from_a_wall_on_the_left_and_harder_when_closer(robot, ring):
    angles = []
    for left_m in (0.15, 0.10, 0.06):
        dr = avoid_obstacles(ring, ring.clearances_m(wall_readings(robot, ring, left_m=left_m)), 0.20, 1.0,
                             math.pi / 2)
        assert math.hypot(*dr) == pytest.approx(1.0)
        assert dr[1] < 0                           # turned right: away from the wall
        angles.append(angle_of(dr))
    assert angles[0] > -math.pi / 2                # a wall 12 cm off the flank: still forward
    assert angles[0] > angles[1] > angles[2]       # closer wall, sharper turn
    free = avoid_obstacles(ring, ring.clearances_m(ring.max_range_m.copy()), 0.20, 1.0, math.pi / 2)
    assert free == (1.0, 0.0)                      # nothing seen: DR is the heading D
    far = avoid_obstacles(ring, ring.clearances_m(wall_readings(robot, ring, left_m=0.40)), 0.20, 1.0, math.pi / 2)
    assert far == (1.0, 0.0)                       # beyond the influence distance: no force


def test_avoid_ignores_the_rear_sensors(robot, ring):
    readings = ring.max_range_m.copy()
    readings[6:11] = 0.02                          # something close behind the robot only
    assert avoid_obstacles(ring, ring.clearances_m(readings), 0.20, 1.0, math.pi / 2) == (1.0, 0.0)


def test_goto_points_at_the_target():
    pose = Pose.of(1.0, 1.0, math.pi / 2)          # facing +y
    assert go_to_target(pose, (1.0, 2.0)) == pytest.approx((1.0, 0.0), abs=1e-12)    # ahead
    assert go_to_target(pose, (0.0, 1.0)) == pytest.approx((0.0, 1.0), abs=1e-12)    # on its left
    a = go_to_target(Pose.of(0.3, 0.4, 0.7), (1.3, -0.2))
    c, s = math.cos(0.7), math.sin(0.7)
    in_map = (c * a[0] - s * a[1], s * a[0] + c * a[1])
    assert in_map == pytest.approx(unit(1.0, -0.6), abs=1e-12)


def test_wander_draws_its_headings_and_durations_from_r250():
    params = WanderParams(math.radians(90.0), 2.0, 6.0)

    def renewals(seed):
        wander, rng, out = Wander(params, 0.05), R250(seed), []
        for _ in range(600):
            before = wander.draws
            wander.step(rng, 0.25)
            if wander.draws != before:
                out.append((wander.goal_rad, wander.ticks_left + 1))
        return out

    first = renewals(7)
    assert first == renewals(7) and first != renewals(8)
    assert len(first) >= 5
    reference = R250(7)
    for goal, ticks in first:                       # exactly the stream's uniforms: heading, then duration
        u_heading, u_duration = reference.uniform(), reference.uniform()
        assert goal == 0.25 + (2.0 * u_heading - 1.0) * params.turn_rad
        assert ticks == max(1, round((2.0 + u_duration * 4.0) / 0.05))
        assert 40 <= ticks <= 120 and abs(goal - 0.25) <= params.turn_rad


def test_wander_points_toward_its_drawn_heading():
    wander = Wander(WanderParams(math.radians(90.0), 2.0, 6.0), 0.05)
    v = wander.step(R250(1), 0.0)
    assert angle_of(v) == pytest.approx(wander.goal_rad, abs=1e-12)
    assert angle_of(wander.step(R250(1), wander.goal_rad)) == pytest.approx(0.0, abs=1e-12)   # on course


def test_fusion_wander_avoid_weighs_the_avoidance_more():
    wander, dr = (0.0, 1.0), (1.0, 0.0)
    even = fuse({"wander": wander, "avoid": dr}, 1.0)
    heavy = fuse({"wander": wander, "avoid": dr}, 3.0)
    assert even == pytest.approx(unit(1.0, 1.0))
    assert heavy == pytest.approx(unit(3.0, 1.0))
    assert abs(angle_of(heavy)) < abs(angle_of(even))  # closer to DR


def test_fusion_avoid_goto_sums_and_normalizes():
    a, dr = (0.0, 1.0), unit(1.0, -1.0)
    fused = fuse({"goto": a, "avoid": dr}, 3.0)          # the avoid weight is Wander's rule only
    assert fused == pytest.approx(unit(a[0] + dr[0], a[1] + dr[1]))
    assert math.hypot(*fused) == pytest.approx(1.0)
    assert fuse({"goto": a}, 3.0) == a and fuse({"goto": (1.0, 0.0), "avoid": (-1.0, 0.0)}, 1.0) == (0.0, 0.0)


@pytest.fixture(scope="module")
def params(robot):
    return parse_params("trinity", {}, robot, 0.05)


def test_defaults_scale_with_the_robot(params, robot):
    arbiter, wander, reverse, keys = params
    assert arbiter.cruise_speed_mps == pytest.approx(robot.length_m)     # one body length per second
    assert arbiter.influence_m == pytest.approx(2.5 * 0.08) and arbiter.stop_m == pytest.approx(0.02)
    assert keys == {"ranges_key": "world/ranges", "estimate_key": "localizer/estimate",
                    "state_key": "functional/state", "target_key": "functional/target"}
    big = parse_params("pipca", {}, shipped_robot("pipca"), 0.05)[0]
    assert big.influence_m == pytest.approx(1.25) and big.cruise_speed_mps == pytest.approx(0.5)


def test_speed_is_lowered_near_obstacles_and_zero_when_very_close(params):
    p = params[0]
    ahead = (1.0, 0.0)
    cruise = speed_for(p, math.inf, ahead, None)
    near = speed_for(p, (p.stop_m + p.slow_down_m) / 2, ahead, None)
    assert cruise == p.cruise_speed_mps and 0 < near < cruise
    assert speed_for(p, p.stop_m / 2, ahead, None) == 0.0
    assert speed_for(p, math.inf, (math.cos(1.2), math.sin(1.2)), None) < cruise                       # a sharp turn is slower
    assert speed_for(p, math.inf, ahead, 0.01) < cruise                       # so is the last metre


def test_direction_becomes_a_clamped_steer_or_wheel_speeds(params):
    p = params[0]
    toward = lambda a: (math.cos(a), math.sin(a))  # noqa: E731
    left = command_for(p, 0.08, toward(0.2))
    assert left == {"op": "drive", "speed_mps": 0.08, "steer_rad": pytest.approx(0.2)}
    assert command_for(p, 0.08, toward(-2.0))["steer_rad"] == -p.max_steer_rad
    from dataclasses import replace
    diff = replace(p, kind="differential", axle_m=0.05)
    wheels = command_for(diff, 0.08, toward(0.3))
    assert wheels["op"] == "wheels" and wheels["right_mps"] > wheels["left_mps"] > 0   # turns left
    behind = command_for(diff, 0.08, toward(3.0))
    assert behind["left_mps"] == pytest.approx(-behind["right_mps"])                   # on the spot


def make_arbiter(params, ring, dt_s=0.05) -> Arbiter:
    arbiter, wander, reverse, _ = params
    return Arbiter(arbiter, ring, Wander(wander, dt_s), Reverse(reverse), dt_s)


def test_arbiter_enables_and_inhibits(params, ring, robot):
    arb, rng = make_arbiter(params, ring), R250(1)
    clear = ring.clearances_m(ring.max_range_m.copy())
    pose, target = Pose.of(1.0, 1.0, 0.0), Target(1.0, 2.0, False)        # target on the left
    go = arb.step(frozenset({"goto", "avoid"}), clear, pose, target, rng)
    assert go.active == ("avoid", "goto") and go.command["steer_rad"] > 0 and go.speed_mps > 0
    assert arb.step(frozenset({"stop", "goto"}), clear, pose, target, rng).command == {"op": "stop"}
    assert arb.step(frozenset({"goto", "avoid"}), clear, None, target, rng).command == {"op": "stop"}  # blind
    assert arb.step(frozenset({"goto", "avoid"}), None, pose, target, rng).command == {"op": "stop"}  # no sonar
    back = arb.step(frozenset({"reverse", "avoid", "goto"}), clear, pose, Target(0.0, 1.0, False), rng)
    assert back.active == ("reverse",) and back.speed_mps < 0      # reverse inhibits the others
    arrived = arb.step(frozenset({"goto", "avoid"}), clear, Pose.of(1.0, 1.98, 0.0), Target(1.0, 2.0, True), rng)
    assert arrived.command == {"op": "stop"}                       # a final target reached: stop


def test_arbiter_stops_at_a_wall_ahead_then_backs_off_while_the_rear_is_free(params, ring, robot):
    p = params[0]
    arb, rng = make_arbiter(params, ring), R250(1)
    pinned = wall_readings(robot, ring, ahead_m=robot.length_m / 2 + p.stop_m / 2)
    blocked = arb.step(frozenset({"wander", "avoid"}), ring.clearances_m(pinned), None, None, rng)
    assert blocked.blocked and blocked.speed_mps < 0 and blocked.command["speed_mps"] < 0
    boxed = pinned.copy()
    boxed[6:11] = 0.01                                             # and something right behind it
    arb2 = make_arbiter(params, ring)
    assert arb2.step(frozenset({"wander", "avoid"}), ring.clearances_m(boxed), None, None, rng).command == \
        {"op": "stop"}


def drive(pose, command, robot, dt_s):
    v, w = kinematics.ackermann_rates(command["speed_mps"], command["steer_rad"], robot.wheelbase_m)
    return kinematics.arc(pose, v, w, dt_s)


def test_reverse_backs_up_in_a_curve_until_the_target_is_ahead(params, robot):
    reverse = Reverse(params[2])
    pose, target = (1.0, 1.0, math.pi / 2), (1.0, 0.6)            # straight behind
    arb = make_arbiter(params, SensorRing.of_robot(robot))
    arb.reverse = reverse
    clear = np.full(16, np.inf)
    speeds = []
    for _ in range(400):
        decision = arb.step(frozenset({"reverse"}), clear, Pose.of(*pose), Target(*target, False), R250(1))
        speeds.append(decision.speed_mps)
        if decision.speed_mps == 0.0:
            break
        pose = drive(pose, decision.command, robot, 0.05)
    bearing = angle_of(go_to_target(Pose.of(*pose), target))
    assert abs(bearing) <= params[2].ahead_rad and speeds[-1] == 0.0
    assert min(speeds) < 0 and max(speeds) <= 0                   # backwards all the way in the open
    assert math.hypot(pose[0] - 1.0, pose[1] - 1.0) > 0.05         # it moved along a curve


def test_reverse_turns_forward_when_the_rear_is_blocked():
    rev = Reverse(ReverseParams(math.radians(20.0), 0.04, 0.04))
    assert rev.step(math.pi - 0.1, math.inf, math.inf).speed_mps < 0
    forward = rev.step(math.pi - 0.1, math.inf, 0.01)
    assert forward.speed_mps > 0 and forward.yaw_sign == 1.0      # turn side latched: the target's
    assert rev.step(-(math.pi - 0.1), math.inf, 0.01).yaw_sign == 1.0
    assert rev.step(0.1, math.inf, math.inf).done


# --- the role ------------------------------------------------------------------------------------

def scenario_file(tmp_path: Path, vital: str = "") -> Path:
    text = textwrap.dedent(f"""
        [run]
        name = "vital"
        seed = 5
        dt_s = 0.05
        ticks = 10
        [roles.vital]
        impl = "layers.vital:Vital"
        {vital}
        [robot]
        kind = "ackermann"
        length_m = 0.08
        width_m = 0.06
        wheel_radius_m = 0.01
        wheelbase_m = 0.06
        track_m = 0.05
        max_speed_mps = 0.3
        start_pose = [1.15, 0.68, 1.5707963267948966]
        [sensors]
        ring = 16
        ring_radius_m = 0.03
        preset = "sonar"
        min_range_m = 0.01
        max_range_m = 1.0
    """)
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("line, field", [
    ("cruise_speed_mps = 0.5", "cruise_speed_mps"), ("slow_down_m = 0.01", "slow_down_m"),
    ("wander_min_s = 4.0\nwander_max_s = 3.0", "wander_max_s"), ('estimate_key = "world/truth"', "estimate_key"),
    ('state_key = "functional"', "state_key"), ("avoid_weight = -1", "avoid_weight"),
    ("influence_cm = 20", "influence_cm"), ("min_speed_frac = 2", "min_speed_frac"),
    ("wander_turn_rad = 90", "wander_turn_rad"),
])
def test_bad_params_are_scenario_errors(tmp_path, line, field):
    with pytest.raises(ScenarioError, match=field):
        load_scenario(scenario_file(tmp_path, line))


def setup_role(tmp_path, vital: str = "") -> Vital:
    scenario = load_scenario(scenario_file(tmp_path, vital))
    role = Vital()
    role.setup(Context("vital", scenario, scenario.role("vital").params, R250(3), scenario.dt_s, scenario.seed))
    return role


GOOD = {"world/ranges": {"ranges_m": np.full(16, 1.0)},
        "localizer/estimate": {"x_m": 1.15, "y_m": 0.68, "theta_rad": math.pi / 2, "probability": 0.9},
        "functional/state": {"state": "following_plan", "behaviours": ["goto", "avoid"]},
        "functional/target": {"target_m": [1.0, 1.2], "waypoint_index": 0, "request_id": 1, "final": False}}


def step(role: Vital, tick: int, values: dict, written: dict | None = None) -> dict:
    entries = {k: Entry(v, (written or {}).get(k, tick - 1), 1) for k, v in values.items()}
    return role.step(tick, Snapshot("vital", tick, frozenset(role.reads), entries))


def test_role_drives_on_good_input_and_stops_before_the_state_is_written(tmp_path):
    role = setup_role(tmp_path)
    out = step(role, 1, GOOD)
    assert out["command"]["op"] == "drive" and out["command"]["speed_mps"] > 0
    assert out["command"]["steer_rad"] > 0                    # the target is ahead on the left
    view = out["behaviours"]
    assert view["active"] == ["avoid", "goto"] and set(view["vectors"]) == {"avoid", "goto"}
    assert view["vectors"]["goto"] == pytest.approx(list(unit(1.0 - 1.15, 1.2 - 0.68)))   # map frame
    assert out["dropped"] == 0
    early = step(setup_role(tmp_path), 1, {k: v for k, v in GOOD.items() if k != "functional/state"})
    assert early["command"] == {"op": "stop"} and early["dropped"] == 0


@pytest.mark.parametrize("key, bad", [
    ("functional/state", {"behaviours": ["fly"]}), ("functional/state", "wander"),
    ("functional/target", {"target_m": [1.0, float("nan")], "final": False}),
    ("functional/target", {"waypoint_index": 0}),
    ("localizer/estimate", {"x_m": 1.0, "y_m": None, "theta_rad": 0.0}),
    ("world/ranges", {"ranges_m": np.full(15, 1.0)}), ("world/ranges", {"ranges_m": np.full(16, np.inf)}),
])
def test_malformed_entries_are_counted_once_and_stop_the_robot(tmp_path, key, bad):
    role = setup_role(tmp_path)
    values = dict(GOOD, **{key: bad})
    first = step(role, 1, values, {key: 0})
    again = step(role, 2, values, {key: 0})          # the same version read again: not counted twice
    assert first["command"] == again["command"] == {"op": "stop"}
    assert first["dropped"] == again["dropped"] == 1
    newer = step(role, 3, values, {key: 2})
    assert newer["dropped"] == 2
    assert step(role, 4, GOOD)["command"]["op"] == "drive"   # good input again: it drives


def test_no_target_with_goto_stops(tmp_path):
    out = step(setup_role(tmp_path), 1, dict(GOOD, **{"functional/target": {"target_m": None, "final": True}}))
    assert out["command"] == {"op": "stop"} and out["dropped"] == 0


def test_keys_are_params_and_never_the_truth(tmp_path):
    role = setup_role(tmp_path, 'estimate_key = "localizer2/estimate"\nranges_key = "world/ranges2"')
    assert role.reads == ("world/ranges2", "localizer2/estimate", "functional/state", "functional/target")
    assert "world/truth" not in Vital.reads


def test_checkpoint_restores_the_same_outputs(tmp_path):
    values = dict(GOOD, **{"functional/state": {"behaviours": ["wander", "avoid"]}})
    role = setup_role(tmp_path)
    for tick in range(1, 30):
        step(role, tick, values)
    twin = setup_role(tmp_path)
    twin.ctx.rng = R250(999)                          # restore must bring the stream back
    twin.restore(role.state())
    for tick in range(30, 130):
        assert encode_value(step(twin, tick, values)) == encode_value(step(role, tick, values))


def outputs_digest(tmp_path: Path) -> str:
    """SHA-256 of the role's outputs over 120 ticks of wander+avoid, then goto+avoid, then reverse,
    with readings that change every tick."""
    import hashlib
    role, digest = setup_role(tmp_path), hashlib.sha256()
    for tick in range(1, 121):
        behaviours = ["wander", "avoid"] if tick < 50 else ["goto", "avoid"] if tick < 90 else ["reverse"]
        ranges = 0.05 + 0.9 * (np.arange(16, dtype=np.float64) * 0.37 + tick * 0.113) % 1.0
        values = dict(GOOD, **{"functional/state": {"behaviours": behaviours}, "world/ranges": {"ranges_m": ranges},
                               "localizer/estimate": {"x_m": 1.0 + 0.003 * tick, "y_m": 0.7, "theta_rad": 0.05 * tick}})
        digest.update(encode_value(step(role, tick, values)))
    return digest.hexdigest()


def test_same_outputs_with_other_cpu_kernels(tmp_path):
    """numpy's SIMD dispatch and glibc's FMA variants (DESIGN §6) change nothing in the role's bytes."""
    import os
    import subprocess
    import sys
    code = textwrap.dedent(f"""
        import sys
        from pathlib import Path
        sys.path.insert(0, {str(ROOT)!r})
        from tests.test_vital_behaviours import outputs_digest
        print(outputs_digest(Path({str(tmp_path)!r})))
    """)
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES="AVX512_ICL AVX512_SPR X86_V4 AVX2 FMA3 X86_V3",
               GLIBC_TUNABLES="glibc.cpu.hwcaps=-AVX2,-FMA")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == outputs_digest(tmp_path)


def test_the_scripted_drivers_fields_are_left_to_it(tmp_path):
    """A [roles.vital] table written for the scripted driver loads here too (a hot-swap needs it)."""
    from layers import scripted
    from layers.vital import SCRIPTED_DRIVER_PARAMS
    assert SCRIPTED_DRIVER_PARAMS == frozenset(scripted._PARAMS)
    role = setup_role(tmp_path, "speed_mps = 0.085\npath = [{straight_m = 0.4}]")
    assert step(role, 1, GOOD)["command"]["speed_mps"] == pytest.approx(0.08, rel=0.3)

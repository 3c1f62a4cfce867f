"""Kinematics against closed forms: straight line, Ackermann circle, differential spin and arcs,
and the statistics of the 1 % actuator error, through the World participant.

    +--------------------------- 20 m open square ---------------------------+
    |                    robot starts at (10, 10), heading east               |
    +--------------------------------------------------------------------------+
"""
from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

from world import kinematics
from world.harness import WorldHarness

OPEN_SQUARE = """
[run]
name = "open"
seed = 7
dt_s = 0.05
ticks = 100

[roles.world]
impl = "world.participant:World"

[world]
wall_height_m = 0.5

[[world.objects]]
name = "far_post"
shape = "cylinder"
radius_m = 0.1
height_m = 0.5
pose = [19.5, 19.5, 0.0]

[robot]
{robot}
length_m = 0.08
width_m = 0.06
wheel_radius_m = 0.01
start_pose = [10.0, 10.0, 0.0]
actuator_error_rel = {error}
max_speed_mps = 2.0
"""
ACKERMANN = 'kind = "ackermann"\nwheelbase_m = 0.06\ntrack_m = 0.05\nmax_steer_deg = 40.0'
DIFFERENTIAL = 'kind = "differential"\naxle_m = 0.05'


def harness(tmp_path, robot: str, error: float = 0.0, seed: int | None = None) -> WorldHarness:
    path = tmp_path / "open.toml"
    path.write_text(textwrap.dedent(OPEN_SQUARE).format(robot=robot, error=error))
    return WorldHarness(path, seed=seed)


def test_straight_line_closed_form():
    pose = kinematics.arc((1.0, 2.0, 0.3), 0.5, 0.0, 4.0)
    assert pose == pytest.approx((1.0 + 2.0 * math.cos(0.3), 2.0 + 2.0 * math.sin(0.3), 0.3), abs=1e-12)


def test_ackermann_circle_radius_is_wheelbase_over_tan(tmp_path):
    h = harness(tmp_path, ACKERMANN)
    steer, v, wb = math.radians(25.0), 0.1, 0.06
    radius = wb / math.tan(steer)
    h.step({"op": "drive", "speed_mps": v, "steer_rad": steer})
    poses = [h.step()["truth"]["pose"] for _ in range(200)]
    cx, cy = 10.0, 10.0 + radius           # heading east, turning left: centre to the north
    dist = [math.hypot(p[0] - cx, p[1] - cy) for p in poses]
    assert max(abs(d - radius) for d in dist) < 1e-9
    # after a full circle's time the robot is back where it started
    period_ticks = 2 * math.pi * radius / v / 0.05
    assert period_ticks > 50
    closed = kinematics.arc((10.0, 10.0, 0.0), *kinematics.ackermann_rates(v, steer, wb), 2 * math.pi * radius / v)
    assert closed == pytest.approx((10.0, 10.0, 0.0), abs=1e-9)


def test_differential_spin_in_place(tmp_path):
    h = harness(tmp_path, DIFFERENTIAL)
    h.step({"op": "wheels", "left_mps": -0.05, "right_mps": 0.05})
    for _ in range(10):
        out = h.step()
    x, y, theta = out["truth"]["pose"]
    assert (x, y) == pytest.approx((10.0, 10.0), abs=1e-12)
    expected = (0.05 - -0.05) / 0.05 * 11 * 0.05          # w = (VR - VL) / b over 11 ticks
    assert theta == pytest.approx(math.remainder(expected, 2 * math.pi), abs=1e-12)


def test_differential_arc_matches_the_thesis_equations():
    vl, vr, b, t, r0 = 0.1, 0.2, 0.05, 0.7, 0.4
    x0, y0 = 1.0, -2.0
    k = b * (vr + vl) / (2 * (vr - vl))
    expected_x = x0 + k * (math.sin((vr - vl) * t / b + r0) - math.sin(r0))
    expected_y = y0 - k * (math.cos((vr - vl) * t / b + r0) - math.cos(r0))
    pose = kinematics.arc((x0, y0, r0), *kinematics.differential_rates(vl, vr, b), t)
    assert pose[:2] == pytest.approx((expected_x, expected_y), abs=1e-12)
    assert pose[2] == pytest.approx(math.remainder((vr - vl) * t / b + r0, 2 * math.pi), abs=1e-12)


def test_actuator_error_is_one_percent_per_tick(tmp_path):
    h = harness(tmp_path, ACKERMANN, error=0.01)
    h.step({"op": "speed", "speed_mps": 1.0})
    steps = []
    previous = np.array(h.step()["truth"]["pose"])
    for _ in range(400):
        pose = np.array(h.step()["truth"]["pose"])
        steps.append(pose[0] - previous[0])
        previous = pose
    relative = np.array(steps) / 0.05 - 1.0
    assert abs(relative.mean()) < 0.002                     # 4 sigma of the mean of 400 draws
    assert 0.0085 < relative.std() < 0.0115


def test_encoders_report_speed_with_ten_percent_error(tmp_path):
    h = harness(tmp_path, ACKERMANN)
    h.step({"op": "drive", "speed_mps": 0.2, "steer_rad": 0.1})
    speeds, steers = [], []
    for _ in range(400):
        enc = h.step()["encoders"]
        speeds.append(enc["speed_mps"])
        steers.append(enc["steer_rad"])
    assert np.mean(speeds) == pytest.approx(0.2, rel=0.02)
    assert np.std(speeds) / 0.2 == pytest.approx(0.10, rel=0.15)
    assert np.std(steers) / 0.1 == pytest.approx(0.10, rel=0.15)


def test_command_set_of_appendix_b(tmp_path):
    h = harness(tmp_path, ACKERMANN)
    h.step({"op": "speed", "speed_mps": 0.1})
    h.step({"op": "turn_absolute", "steer_rad": 0.2})
    h.step({"op": "turn_relative", "steer_rad": 0.1})
    enc = h.step({"op": "turn_relative", "steer_rad": 10.0})       # clamped to 40 degrees
    assert h.world.actuator == pytest.approx((0.1, math.radians(40.0)))
    h.step({"op": "stop"})
    assert h.world.actuator == pytest.approx((0.0, math.radians(40.0)))
    out = h.step({"op": "fly"})
    assert out["truth"]["dropped"] == 1 and enc["encoders"]["speed_mps"] != 0.0

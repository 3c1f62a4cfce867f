"""The range-sensor model (thesis §5.4.2.4): error statistics, the shortest-hit rule, max-range
readings and the cone's aperture seen on a corner.

    y
    ^            [box]  <- a corner at bearing 12 deg (seen) or 18 deg (not seen), 30 deg sonar
    |  robot >----------------------------| wall at x = robot + d
    +------------------------------------------> x
"""
from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

from scenarios.robot import RangeSensorConfig
from world.harness import WorldHarness
from world.sensors import RangeModel

SCENE = """
[run]
name = "sensors"
seed = 3
dt_s = 0.05
ticks = 10

[roles.world]
impl = "world.participant:World"

{objects}

[robot]
kind = "differential"
length_m = 0.2
width_m = 0.2
height_m = 0.2
axle_m = 0.15
wheel_radius_m = 0.03
start_pose = [0.0, 0.0, 0.0]

[[sensors.range]]
name = "s"
preset = "{preset}"
z_m = 0.1
max_range_m = {max_range}
{extra}
"""


def wall_at(x_m: float) -> str:
    return f"""
[[world.objects]]
name = "wall"
shape = "box"
size_m = [0.05, 6.0, 1.0]
pose = [{x_m + 0.025}, 0.0, 0.0]
"""


def readings(tmp_path, objects: str, preset: str, n: int = 600, max_range: float = 3.0, extra: str = "") -> np.ndarray:
    path = tmp_path / "s.toml"
    path.write_text(textwrap.dedent(SCENE).format(objects=objects, preset=preset, max_range=max_range, extra=extra))
    h = WorldHarness(path)
    return np.array([h.step()["ranges"]["ranges_m"][0] for _ in range(n)])


def test_laser_absolute_error_mean_and_spread(tmp_path):
    r = readings(tmp_path, wall_at(2.0), "laser")
    assert r.mean() == pytest.approx(2.0, abs=0.0005)
    assert r.std() == pytest.approx(0.003, rel=0.12)


def test_sonar_relative_error_mean_and_spread(tmp_path):
    r = readings(tmp_path, wall_at(0.5), "sonar")
    assert 0.5 < r.mean() < 0.51                     # the shortest of 5 rays, slightly beyond d
    assert r.std() == pytest.approx(0.05 * 0.5, rel=0.15)
    r2 = readings(tmp_path, wall_at(1.5), "sonar")
    assert r2.std() / r.std() == pytest.approx(3.0, rel=0.2)       # error grows with distance


def test_shortest_hit_rule(tmp_path):
    exact = readings(tmp_path, wall_at(0.5), "sonar", n=300, extra="error_rel = 0.0")
    assert exact.min() >= 0.5 - 1e-9
    assert exact.max() <= 0.5 / math.cos(math.radians(15.0)) + 1e-9
    # 5 rays: the nearest is much closer to the axis than a single ray would be
    single = readings(tmp_path, wall_at(0.5), "sonar", n=300, extra="error_rel = 0.0\nn_rays = 1")
    assert exact.mean() - 0.5 < 0.5 * (single.mean() - 0.5)
    model = RangeModel((RangeSensorConfig("a", "sonar", 0, 0, 0, 0, 0.5, 3, 0.0, 0.0, 0.01, 2.0),
                        RangeSensorConfig("b", "sonar", 0, 0, 0, 0, 0.5, 2, 0.0, 0.0, 0.01, 2.0)))
    got = model.readings(np.array([0.9, 0.4, np.inf, np.inf, 1.7]), np.zeros(2))
    assert got.tolist() == [0.4, 1.7]


def test_nothing_within_range_reads_max_range(tmp_path):
    r = readings(tmp_path, wall_at(2.5), "sonar", n=50, max_range=1.0)
    assert (r == 1.0).all()
    beyond = readings(tmp_path, wall_at(0.99), "sonar", n=200, max_range=1.0)
    assert (beyond <= 1.0).all() and (beyond < 1.0).any()


def corner_box(bearing_deg: float) -> str:
    y = 0.7 * math.tan(math.radians(bearing_deg))
    return f"""
[[world.objects]]
name = "corner"
shape = "box"
size_m = [0.4, 0.3, 1.0]
pose = [0.5, {y + 0.15}, 0.0]
"""


def test_cone_aperture_seen_on_a_corner(tmp_path):
    inside = readings(tmp_path, corner_box(12.0), "sonar", n=400, max_range=2.0, extra="error_rel = 0.0")
    outside = readings(tmp_path, corner_box(18.0), "sonar", n=400, max_range=2.0, extra="error_rel = 0.0")
    assert (inside < 2.0).mean() > 0.2               # the 15 degree half-cone reaches the corner
    assert (outside == 2.0).all()                    # 3 degrees beyond the cone: never seen
    nearest = math.hypot(0.3, 0.7 * math.tan(math.radians(12.0)))
    assert inside.min() >= nearest - 1e-9

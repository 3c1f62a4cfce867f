"""Collisions, moving obstacles and run-time edits.

    +------------------------+        a robot driving east into `block` stops and records it once;
    | robot >>>>>>>  [block] |        `person` walks across in front of the sonar ring;
    +------------------------+        an add_object edit at tick k changes the readings from k + 1.
"""
from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

from world.config import MoverSpec
from world.harness import WorldHarness
from world.movers import MoverPath

SCENE = """
[run]
name = "dyn"
seed = 5
dt_s = 0.05
ticks = 400

[roles.world]
impl = "world.participant:World"

[world]
wall_height_m = 0.3

[[world.objects]]
name = "block"
shape = "box"
size_m = [0.1, 0.6, 0.3]
pose = [1.05, 0.0, 0.0]

{movers}

[robot]
kind = "ackermann"
length_m = 0.08
width_m = 0.06
height_m = 0.06
wheel_radius_m = 0.01
wheelbase_m = 0.06
track_m = 0.05
start_pose = [0.2, 0.0, 0.0]

[sensors]
ring = 16
preset = "sonar"
ring_radius_m = 0.03
z_m = 0.04
min_range_m = 0.01
max_range_m = 1.0
error_rel = 0.0
"""

MOVER = """
[[world.movers]]
name = "person"
radius_m = 0.03
height_m = 0.3
waypoints = [[0.4, -0.6], [0.4, 0.6]]
speed_mps = 0.1
loop = false
"""


def harness(tmp_path, movers: str = "") -> WorldHarness:
    path = tmp_path / "dyn.toml"
    path.write_text(textwrap.dedent(SCENE).format(movers=movers))
    return WorldHarness(path)


def test_collision_stops_the_robot_and_is_recorded_once(tmp_path):
    h = harness(tmp_path)
    h.step({"op": "speed", "speed_mps": 0.2})
    outs = [h.step() for _ in range(150)]
    events = [e for o in outs for e in o["collisions"]["events"]]
    assert len(events) == 1 and events[0]["object"] == "block"
    hit_tick = events[0]["tick"]
    front_x = [o["truth"]["pose"][0] + 0.07 for o in outs]
    assert max(front_x) <= 1.0 + 1e-9                         # never into the block (face at x = 1.0)
    assert max(front_x) > 1.0 - 0.2 * 0.05                    # stopped within one tick's travel of it
    after = [o for o in outs if o["collisions"]["events"] == [] and o["truth"]["collided"]]
    assert after and all(o["encoders"]["speed_mps"] == 0.0 for o in after)
    assert outs[-1]["collisions"]["count"] == 1
    assert outs[-1]["truth"]["pose"][0] == outs[hit_tick + 1]["truth"]["pose"][0]
    # backing off is free again
    out = h.step({"op": "speed", "speed_mps": -0.1})
    out = h.step()
    assert not out["truth"]["collided"] and out["truth"]["pose"][0] < outs[-1]["truth"]["pose"][0]


def test_mover_path_closed_forms():
    spec = MoverSpec("m", 0.1, 1.0, ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0)), 0.5, True, 0.0)
    path = MoverPath(spec)
    assert path.total_m == pytest.approx(2 + math.sqrt(2))
    assert path.pose(1.0) == pytest.approx((0.5, 0.0, 0.0))
    assert path.pose(3.0)[:2] == pytest.approx((1.0, 0.5))
    assert path.pose(3.0 + 2 * path.total_m)[:2] == pytest.approx((1.0, 0.5))
    back = MoverPath(MoverSpec("b", 0.1, 1.0, ((0.0, 0.0), (1.0, 0.0)), 1.0, False, 0.0))
    assert back.pose(1.5) == pytest.approx((0.5, 0.0, math.pi))


def test_a_moving_obstacle_is_seen_when_it_passes(tmp_path):
    h = harness(tmp_path, MOVER)
    front = []                                              # sonar 0 looks along +x, the mover crosses at x = 0.4
    poses = []
    for _ in range(120):
        out = h.step()
        front.append(out["ranges"]["ranges_m"][0])
        poses.append(out["truth"]["obstacles"]["person"])
    front = np.array(front)
    y = np.array([p[1] for p in poses])
    crossing = np.abs(y) < 0.02
    assert crossing.any() and (front[crossing] < 0.15).all()      # sonar at x = 0.26, mover's side at 0.37
    away = np.abs(y) > 0.3
    assert (front[away] > 0.7).all()                               # the block at 1.0 m is all it sees


def test_an_edit_at_tick_k_changes_readings_from_k_plus_1(tmp_path):
    reference, edited = harness(tmp_path), harness(tmp_path)
    add = [{"action": "add_object", "name": "crate", "shape": "box", "size_m": [0.05, 0.3, 0.3],
            "pose": [0.5, 0.0, 0.0]}]
    ref = [reference.step()["ranges"]["ranges_m"][0] for _ in range(5)]
    got = [edited.step()["ranges"]["ranges_m"][0] for _ in range(4)]
    # the harness stamps the edit as written at tick 3 (the director's); the world's step 4 applies it
    got.append(edited.step(events=add)["ranges"]["ranges_m"][0])
    assert got[:4] == ref[:4]
    assert ref[4] > 0.7 and got[4] == pytest.approx(0.475 - 0.26, abs=0.02)     # front sonar at x = 0.26
    out = edited.step(events=[{"action": "move_object", "name": "crate", "pose": [0.7, 0.0, 0.0]}])
    assert out["ranges"]["ranges_m"][0] == pytest.approx(0.675 - 0.26, abs=0.03)
    assert out["truth"]["obstacles"]["crate"] == [0.7, 0.0, 0.0]
    out = edited.step(events=[{"action": "remove_object", "name": "crate"}, {"action": "remove_object", "name": "nope"}])
    assert out["ranges"]["ranges_m"][0] > 0.7 and out["truth"]["dropped"] == 1
    out = edited.step(events=[{"action": "teleport_robot", "pose": [0.5, 0.2, math.pi / 2]}])
    assert out["truth"]["pose"].tolist() == [0.5, 0.2, math.pi / 2]


def test_state_and_restore_continue_identically(tmp_path):
    from bus.codec import encode_value
    a = harness(tmp_path, MOVER)
    a.step({"op": "drive", "speed_mps": 0.1, "steer_rad": 0.2})
    a.step(events=[{"action": "add_object", "name": "crate", "shape": "cylinder", "radius_m": 0.05,
                    "height_m": 0.2, "pose": [0.6, 0.5, 0.0]}])
    for _ in range(20):
        a.step()
    state = a.world.state()
    b = harness(tmp_path, MOVER)
    b.world.restore(state)
    b.tick, b.entries = a.tick, dict(a.entries)
    for _ in range(30):
        assert encode_value(a.step()) == encode_value(b.step())


def test_a_mover_walking_into_the_standing_robot_is_a_collision(tmp_path):
    walker = MOVER.replace("[[0.4, -0.6], [0.4, 0.6]]", "[[0.24, -0.6], [0.24, 0.6]]")
    h = harness(tmp_path, walker)
    outs = [h.step() for _ in range(200)]            # it reaches y = 0 at t = 6 s
    events = [e for o in outs for e in o["collisions"]["events"]]
    assert [e["object"] for e in events] == ["person"]
    assert all(o["truth"]["pose"].tolist() == [0.2, 0.0, 0.0] for o in outs)

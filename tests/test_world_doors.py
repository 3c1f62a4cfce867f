"""Doors in the world: `set_door` closed puts the door region's outline up as a solid, open takes it away;
bad door events are ScenarioErrors at load time and counted drops at run time.

    Trinity, the robot teleported to (1.35, 0.53) facing north in corridor_c, level with the middle of
    door3 (x 1.81-1.87, y 0.30-0.76): the east-looking sonar (at x 1.38) sees through the doorway into
    room3 (beyond its 1 m range) while the door is open, and the door's face 0.43 m away when closed.
"""
import math
import textwrap

import numpy as np
import pytest

from bus.errors import ScenarioError
from scenarios.loader import load_scenario
from scenarios.robot import robot_config
from world.harness import WorldHarness

TRINITY = load_scenario("trinity").path


def east_sensor(scenario) -> int:
    """Index of the sonar whose axis points east at the start heading (pi/2)."""
    robot = robot_config(scenario)
    yaws = [abs(math.remainder(s.yaw_rad + robot.start_pose[2], 2 * math.pi)) for s in robot.sensors]
    return int(np.argmin(yaws))


def test_a_closed_door_is_a_solid_and_an_open_one_is_not():
    world = WorldHarness("trinity")
    k = east_sensor(world.scenario)
    stop = {"op": "stop"}
    world.step(stop, events=[{"action": "teleport_robot", "pose": [1.35, 0.53, math.pi / 2]}])
    open_reading = world.step(stop)["ranges"]["ranges_m"][k]
    world.step(stop, events=[{"action": "set_door", "name": "door3", "state": "closed"}])
    closed_reading = world.step(stop)["ranges"]["ranges_m"][k]
    world.step(stop, events=[{"action": "set_door", "name": "door3", "state": "open"}])
    reopened = world.step(stop)["ranges"]["ranges_m"][k]
    assert open_reading > 0.95 and reopened > 0.95
    assert abs(closed_reading - 0.43) < 0.05
    assert "door:door3" not in world.world.env


def test_door_edits_survive_a_checkpoint():
    world = WorldHarness("trinity")
    world.step({"op": "stop"}, events=[{"action": "set_door", "name": "door3", "state": "closed"}])
    twin = WorldHarness("trinity")
    twin.world.restore(world.world.state())
    assert "door:door3" in twin.world.env


def test_bad_door_events(tmp_path):
    world = WorldHarness("trinity")
    world.step({"op": "stop"}, events=[{"action": "set_door", "name": "door9", "state": "closed"},
                                       {"action": "set_door", "name": "door3", "state": "ajar"}])
    assert world.step({"op": "stop"})["truth"]["dropped"] == 2
    text = TRINITY.read_text().replace('plan = "plan.dxf"', f'plan = "{TRINITY.parent / "plan.dxf"}"')
    text = text.replace('regions = "regions.dxf"', f'regions = "{TRINITY.parent / "regions.dxf"}"')
    text = text.replace('topology = "topology.txt"', f'topology = "{TRINITY.parent / "topology.txt"}"')
    for name, state, field in (("door9", "closed", "name"), ("door3", "ajar", "state")):
        path = tmp_path / "scenario.toml"
        path.write_text(text + textwrap.dedent(f"""
            [[events]]
            at_tick = 5
            action = "set_door"
            name = "{name}"
            state = "{state}"
        """))
        with pytest.raises(ScenarioError, match=field):
            load_scenario(path)

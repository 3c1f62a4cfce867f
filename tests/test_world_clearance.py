"""The remembered clearances that let the world skip a footprint's collision test far from every solid.

    Trinity's walls; 3000 random points of its floor:  clear_of_solids(x, y, r) ==> no outline within r
    a point 1 cm from a wall                          --> not clear
    a box added on a clear point                      --> that point is no longer clear (solids changed)
"""
from __future__ import annotations

import numpy as np
import shapely

from bus.r250 import R250
from scenarios.loader import load_scenario
from scenarios.robot import robot_config
from world.config import parse_world
from world.participant import build_environment
from world.shapes import box

RADIUS_M = 0.05          # the Trinity robot's half diagonal


def trinity_env():
    scenario = load_scenario("trinity")
    config = parse_world(str(scenario.path), scenario.section("world"), scenario.directory)
    env, _ = build_environment(config, robot_config(scenario))
    return env


def outlines_union(env):
    env.collision(shapely.points(0.0, 0.0))                # builds the outlines
    return shapely.union_all(env._outlines)


def test_a_point_said_clear_has_no_solid_within_the_radius():
    env = trinity_env()
    union = outlines_union(env)
    lo, hi = env.mesh().bounds
    u = R250(7).uniform_array(2 * 3000).reshape(-1, 2)
    xs, ys = lo[0] + u[:, 0] * (hi[0] - lo[0]), lo[1] + u[:, 1] * (hi[1] - lo[1])
    clear = np.array([env.clear_of_solids(float(x), float(y), RADIUS_M) for x, y in zip(xs, ys)])
    distance = shapely.distance(union, shapely.points(xs, ys))
    assert clear.sum() > 500                                # the test is not vacuous
    assert np.all(distance[clear] > RADIUS_M)
    assert np.mean(distance[~clear] <= RADIUS_M + 0.02) > 0.9   # conservative by at most a cell's diagonal


def test_a_point_near_a_wall_is_not_clear_and_a_new_solid_is_seen():
    env = trinity_env()
    union = outlines_union(env)
    wall_point = shapely.get_coordinates(union.boundary)[0]
    assert not env.clear_of_solids(float(wall_point[0]) + 0.01, float(wall_point[1]), RADIUS_M)
    x, y = 1.15, 0.68                                       # the start pose, in the corridor
    assert env.clear_of_solids(x, y, 0.03)
    env.add("crate", box(0.04, 0.04, 0.1), (x + 0.04, y, 0.0))
    assert not env.clear_of_solids(x, y, 0.03)
    assert env.collision(shapely.Point(x, y).buffer(0.03)) == "crate"

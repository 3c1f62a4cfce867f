"""The matrix and topological layers and the planner: A* is as short as a plain Dijkstra, the pre-plan stays
in its route, closed doors block, the fallback finds the way round, waypoints keep off the walls.

    two rooms joined by two doors (the synthetic map of the fallback test):

    +-----------+-----------+     room 1 (x < 1), room 2 (x > 1); door 3 at y 0.2-0.4 (near the start
    |           |           |     and the goal: the Dijkstra route), door 4 at y 1.7-1.9
    |     S     4     G     |     a box dropped into door 3 blocks the route: the fallback goes via 4
    |           |           |
    |           3           |
    +-----------+-----------+
"""
from dataclasses import replace
from types import MappingProxyType, SimpleNamespace

import ezdxf
import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, MultiLineString

from bench.planner import dijkstra_reference
from bus.errors import ScenarioError
from bus.r250 import R250
from layers.deliberative import build_planner
from layers.planner import Planner, PlannerConfig, astar, simplify_cells
from maps.grid import OccupancyGrid
from maps.scenario import load_maps
from scenarios.loader import load_scenario

TOPOLOGY = """region 1 room - west
region 2 room - east
region 3 door open low
region 4 door open high
adjacency
0 0 1 1
0 0 1 1
1 1 0 0
1 1 0 0
"""


def write_two_rooms(tmp_path, topology=TOPOLOGY, extra_region=False):
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 6
    msp = doc.modelspace()
    msp.add_lwpolyline([(0, 0), (2, 0), (2, 2), (0, 2)], close=True, dxfattribs={"layer": "WALLS"})
    for y0, y1 in ((0, 0.2), (0.4, 1.7), (1.9, 2)):
        msp.add_line((1, y0), (1, y1), dxfattribs={"layer": "WALLS"})
    doc.saveas(tmp_path / "plan.dxf")
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 6
    msp = doc.modelspace()
    for rid, pts in ((1, [(0, 0), (1, 0), (1, 2), (0, 2)]), (2, [(1, 0), (2, 0), (2, 2), (1, 2)]),
                     (3, [(0.95, 0.2), (1.05, 0.2), (1.05, 0.4), (0.95, 0.4)]),
                     (4, [(0.95, 1.7), (1.05, 1.7), (1.05, 1.9), (0.95, 1.9)])) + (
                         ((9, [(0.1, 0.1), (0.2, 0.1), (0.2, 0.2)]),) if extra_region else ()):
        msp.add_lwpolyline(pts, close=True, dxfattribs={"layer": f"REGION_{rid}"})
    doc.saveas(tmp_path / "regions.dxf")
    (tmp_path / "topology.txt").write_text(topology)
    return SimpleNamespace(path=tmp_path / "scenario.toml", resolve=lambda rel: (tmp_path / rel).resolve(),
                           section=lambda name: MappingProxyType(
                               {"plan": "plan.dxf", "regions": "regions.dxf", "topology": "topology.txt"}
                               if name == "maps" else {}))


def wall_distance(plan, points):
    lines = MultiLineString([LineString(w.points_m.tolist() + ([w.points_m[0].tolist()] if w.closed else []))
                             for w in plan.walls])
    return shapely.distance(lines, shapely.points(points))


@pytest.fixture(scope="module")
def floors():
    return {name: build_planner(load_scenario(name), PlannerConfig()) for name in ("trinity", "pipca")}


def test_astar_is_as_short_as_dijkstra_on_random_grids():
    rng = R250(3)
    for trial in range(12):
        shape = (20 + trial, 30 - trial)
        blocked = np.asarray(rng.uniform_array(shape[0] * shape[1])).reshape(shape) < 0.3
        blocked[0, 0] = blocked[-1, -1] = False
        search = astar(blocked, (0, 0), (shape[0] - 1, shape[1] - 1))
        cost, _ = dijkstra_reference(blocked, (0, 0), (shape[0] - 1, shape[1] - 1))
        assert (search.cost if search.cells is not None else None) == cost
        if search.cells is not None:
            steps = np.abs(np.diff(search.cells, axis=0))
            assert steps.max() == 1 and not blocked[search.cells[:, 0], search.cells[:, 1]].any()
            assert int(np.sum(np.where(steps.sum(axis=1) == 2, 7, 5))) == cost    # the path has the cost


@pytest.mark.parametrize("name, pairs", [("trinity", [((1.15, 0.68), (0.11, 1.57)), ((0.3, 0.3), (2.2, 2.2))]),
                                         ("pipca", [((3.0, 8.5), (12.0, 5.0))])])
def test_astar_is_as_short_as_dijkstra_on_both_floors(floors, name, pairs):
    grid = floors[name][0].grid
    for start_m, goal_m in pairs:
        start, goal = grid.cell_of(start_m), grid.cell_of(goal_m)
        search = astar(grid.occupied, start, goal)
        assert search.cells is not None and search.cost == dijkstra_reference(grid.occupied, start, goal)[0]


def test_grid_inflation_and_outside(floors):
    planner, plan = floors["trinity"]
    grid = planner.grid
    assert grid.shape == (124, 124)
    xs, ys = grid.centres()
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    d = wall_distance(plan, np.stack([gx.ravel(), gy.ravel()], axis=1)).reshape(grid.shape)
    assert np.array_equal(grid.occupied, d <= 0.10 + 1e-12)      # inside the square arena: inflation only
    assert grid.cell_of((3.0, 1.0)) is None


def test_waypoints_keep_the_inflation_distance_off_the_walls(floors):
    planner, plan = floors["trinity"]
    for how in ("cells", "corners", "visible"):
        p = Planner(planner.grid, replace(planner.config, simplify=how), planner.raster, planner.graph)
        result = p.plan((1.15, 0.68), (2.2, 2.2))
        assert result.status == "ok"
        assert wall_distance(plan, result.waypoints_m).min() > 0.10
    cells = np.array([[0, 0], [1, 1], [2, 2], [3, 2], [4, 2], [4, 3]])
    assert simplify_cells(cells, "corners").tolist() == [[0, 0], [2, 2], [4, 2], [4, 3]]


def test_preplan_stays_on_its_route_and_closed_doors_block(floors):
    planner, _ = floors["trinity"]
    result = planner.plan((1.15, 0.68), (0.2, 2.2))                   # corridor_c -> room1 via door1
    assert result.status == "ok" and result.preplanned and not result.fallback
    assert result.regions == (6, 8, 1)
    whole = Planner(planner.grid, replace(planner.config, preplan=False)).plan((1.15, 0.68), (0.2, 2.2))
    assert result.expanded_cells < 0.7 * whole.expanded_cells and result.length_m == whole.length_m
    cells = np.array([planner.grid.cell_of(p) for p in result.waypoints_m])
    off = planner.raster.mask([i for i in planner.raster.ids if i not in result.regions])
    full = Planner(planner.grid, replace(planner.config, simplify="cells"), planner.raster, planner.graph)
    every = np.array([planner.grid.cell_of(p) for p in full.plan((1.15, 0.68), (0.2, 2.2)).waypoints_m])
    assert not off[every[:, 0], every[:, 1]].any() and not off[cells[:, 0], cells[:, 1]].any()
    closed = dict(planner.graph.initial_door_states(), door1="closed")
    blocked = planner.plan((1.15, 0.68), (0.2, 2.2), closed)
    assert blocked.status == "unreachable" and blocked.fallback            # room1 has no other door
    other = planner.plan((1.15, 0.68), (2.2, 2.2), closed)                 # room2 does not need door1
    door = planner.raster.mask([8])
    every = np.array([planner.grid.cell_of(p) for p in full.plan((1.15, 0.68), (2.2, 2.2), closed).waypoints_m])
    assert other.status == "ok" and not door[every[:, 0], every[:, 1]].any()


def test_fallback_goes_round_a_blocked_route(tmp_path):
    planner, plan = build_planner(write_two_rooms(tmp_path), PlannerConfig(inflation_m=0.05))
    start, goal = (0.5, 0.3), (1.5, 0.3)
    direct = planner.plan(start, goal)
    assert direct.status == "ok" and direct.preplanned and direct.regions == (1, 3, 2)
    box = [{"op": "add", "id": "box", "points_m": [[0.9, 0.2], [1.1, 0.2], [1.1, 0.4], [0.9, 0.4]], "closed": True}]
    new_plan = plan.with_updates(box)
    grid, recomputed = planner.grid.updated(plan, new_plan)
    assert recomputed < grid.occupied.size / 10
    assert np.array_equal(grid.occupied, OccupancyGrid.from_map(new_plan, 0.02, 0.05).occupied)
    around = planner.with_grid(grid).plan(start, goal)
    assert around.status == "ok" and around.fallback and not around.preplanned
    assert around.length_m > direct.length_m + 2.0 and max(p[1] for p in around.waypoints_m) > 1.7
    restored, _ = grid.updated(new_plan, plan)
    assert np.array_equal(restored.occupied, planner.grid.occupied)


def test_bad_goals_get_a_status(floors):
    planner, _ = floors["trinity"]
    assert planner.plan((1.15, 0.68), (3.0, 1.0)).status == "outside_map"
    assert planner.plan((-1.0, 0.68), (1.0, 1.0)).status == "outside_map"
    assert planner.plan((1.15, 0.68), (0.92, 0.5)).status == "goal_occupied"    # on wall_9
    assert planner.plan((1.15, 0.68), (1.0, 0.5)).status == "goal_occupied"     # 8 cm from it
    near_wall = planner.plan((1.0, 0.68), (1.15, 2.2))                          # start 8 cm off a wall
    assert near_wall.status == "ok"


def test_topology_and_regions_must_agree(tmp_path):
    with pytest.raises(ScenarioError, match="not in the topology"):
        load_maps(write_two_rooms(tmp_path, extra_region=True))
    bigger = TOPOLOGY.replace("adjacency", "region 5 room - ghost\nadjacency").replace("0 0 1 1\n0 0 1 1\n1 1 0 0\n1 1 0 0\n",
                                                                                       "0 0 1 1 0\n0 0 1 1 0\n1 1 0 0 0\n1 1 0 0 0\n0 0 0 0 0\n")
    with pytest.raises(ScenarioError, match="have no outline"):
        load_maps(write_two_rooms(tmp_path, topology=bigger))


def test_a_goal_in_a_doorway_beside_the_route_is_preplanned(floors):
    planner, _ = floors["trinity"]
    goal = (1.79, 1.71)                                   # corridor_e, inside door2's outline too
    assert planner.raster.regions_at(*planner.grid.cell_of(goal)) == (7, 9)
    result = planner.plan((0.65, 1.27), goal)
    assert result.status == "ok" and result.preplanned and not result.fallback and result.regions == (5, 6, 7)


def test_visible_waypoints_are_fewer_and_their_legs_stay_in_free_cells(floors):
    planner, plan = floors["trinity"]
    corners = planner.plan((1.15, 0.68), (0.2, 2.2))
    visible = Planner(planner.grid, replace(planner.config, simplify="visible"), planner.raster,
                      planner.graph).plan((1.15, 0.68), (0.2, 2.2))
    assert visible.status == "ok" and 2 <= len(visible.waypoints_m) < len(corners.waypoints_m)
    assert visible.length_m <= corners.length_m + 1e-9
    np.testing.assert_array_equal(visible.waypoints_m[[0, -1]], corners.waypoints_m[[0, -1]])
    legs = [LineString(visible.waypoints_m[i:i + 2]) for i in range(len(visible.waypoints_m) - 1)]
    lines = MultiLineString([LineString(w.points_m.tolist()) for w in plan.walls])
    assert min(leg.distance(lines) for leg in legs) > 0.10 - 0.02 * 0.71      # within half a cell diagonal


def test_map_updates_regenerate_the_matrix_like_a_fresh_one(tmp_path):
    planner, plan = build_planner(write_two_rooms(tmp_path), PlannerConfig(inflation_m=0.05))
    wall = [{"op": "add", "id": "screen", "points_m": [[0.3, 0.5], [0.3, 1.5]], "closed": False}]
    removed = [{"op": "remove", "id": "wall_1"}]                          # the lower half of the inner wall
    for ops in (wall, removed, wall + removed):
        new_plan = plan.with_updates(ops)
        grid, recomputed = planner.grid.updated(plan, new_plan)
        assert recomputed == grid.occupied.size                          # not solids only: all of it
        fresh = OccupancyGrid.from_map(new_plan, 0.02, 0.05)
        assert np.array_equal(grid.occupied, fresh.occupied) and np.array_equal(grid.outside, fresh.outside)
        assert not np.array_equal(grid.occupied, planner.grid.occupied)

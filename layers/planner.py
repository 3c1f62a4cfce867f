"""The deliberative layer's planning: topological pre-plan (Dijkstra over regions), 8-connected A* on the
matrix (straight : diagonal = 5 : 7 = 1 : 1.4, integer costs), the fallback over the whole matrix, and
the cells turned into waypoints. Arrays in, arrays out; no blackboard."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from bus.errors import ScenarioError
from maps.grid import OccupancyGrid
from maps.regions import RegionRaster
from maps.topology import RegionGraph
from scenarios.robot import Fields

STRAIGHT_COST, DIAGONAL_COST = 5, 7
SIMPLIFY = ("corners", "cells", "visible")
STATUSES = ("ok", "unreachable", "goal_occupied", "outside_map")
_UNREACHED = np.iinfo(np.intc).max


@dataclass(frozen=True)
class PlannerConfig:
    """cell_m: matrix cell; inflation_m: a cell whose centre is within this distance of a wall or object is
    occupied; preplan: restrict A* to the Dijkstra region route; simplify: 'corners' keeps the cells where
    the path turns (and both ends), 'cells' every cell, 'visible' only the corners from which the next
    kept one is not in a straight line of free cells (fewer, longer legs); wall_thickness_m: walls drawn as centre lines get
    this thickness before the grid is made (0 = as drawn)."""

    cell_m: float = 0.02
    inflation_m: float = 0.10
    preplan: bool = True
    simplify: str = "corners"
    wall_thickness_m: float = 0.0


PLANNER_FIELDS = {"cell_m", "inflation_m", "preplan", "simplify", "wall_thickness_m"}


def parse_planner(file: str, prefix: str, table: Mapping[str, Any], extra: set[str] = frozenset()) -> PlannerConfig:
    """A table of PlannerConfig fields (plus the caller's `extra` keys, not read here) -> PlannerConfig."""
    t = Fields(file, prefix, table, PLANNER_FIELDS | set(extra))
    preplan = table.get("preplan", True)
    if not isinstance(preplan, bool):
        raise ScenarioError(file, f"{prefix}.preplan", f"{preplan!r} is not true/false", "write preplan = true")
    config = PlannerConfig(cell_m=t.number("cell_m", 0.02, positive=True),
                           inflation_m=t.number("inflation_m", 0.10, non_negative=True),
                           preplan=preplan, simplify=t.string("simplify", SIMPLIFY, "corners"),
                           wall_thickness_m=t.number("wall_thickness_m", 0.0, non_negative=True))
    if config.cell_m < 0.001:
        raise ScenarioError(file, f"{prefix}.cell_m", f"{config.cell_m} m cells are too small", "use cell_m >= 0.001")
    return config


@dataclass(frozen=True)
class Search:
    """One grid search: cells (k, 2) int64 from start to goal (None when unreachable), cost in 1/5 cells
    (STRAIGHT_COST per straight step), expanded: the cells the search reached (its open and closed sets)."""

    cells: np.ndarray | None
    cost: int
    expanded: int


def astar(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int], heuristic: bool = True) -> Search:
    """8-connected A* over the free cells of `blocked` (nx, ny) bool with libtcod's integer Pathfinder:
    steps cost 5 straight, 7 diagonal, heuristic the octile distance with the same weights (exact on an
    empty grid, never above the true cost, so the path is a shortest one; heuristic=False: none, i.e.
    Dijkstra). The start cell is the root even when blocked. The search runs on the bounding box of the
    free cells, start and goal (the pre-plan's region route is usually far smaller than the map).
    Integer arithmetic and one binary heap: the same cells on every CPU and every run."""
    import tcod.path  # here: only the planner's process searches (libtcod and cffi: a quarter of a role's imports)
    free = np.logical_not(blocked)
    rows, cols = np.flatnonzero(free.any(axis=1)), np.flatnonzero(free.any(axis=0))
    if rows.size == 0:
        return Search(None, 0, 0)
    x0, x1 = min(rows[0], start[0], goal[0]), max(rows[-1], start[0], goal[0]) + 1
    y0, y1 = min(cols[0], start[1], goal[1]), max(cols[-1], start[1], goal[1]) + 1
    graph = tcod.path.SimpleGraph(cost=free[x0:x1, y0:y1].astype(np.int8), cardinal=STRAIGHT_COST,
                                  diagonal=DIAGONAL_COST)
    if not heuristic:
        graph.set_heuristic(cardinal=0, diagonal=0)
    finder = tcod.path.Pathfinder(graph)
    finder.add_root((start[0] - x0, start[1] - y0))
    local_goal = (goal[0] - x0, goal[1] - y0)
    path = finder.path_to(local_goal)
    distance = finder.distance
    expanded = int(np.count_nonzero(distance != _UNREACHED))
    if distance[local_goal] == _UNREACHED:
        return Search(None, 0, expanded)
    return Search(np.asarray(path, dtype=np.int64) + np.array([x0, y0]), int(distance[local_goal]), expanded)


def simplify_cells(cells: np.ndarray, how: str) -> np.ndarray:
    """(k, 2) path cells -> the cells kept as waypoints: all ('cells'), or the first, the last and each
    cell where the step direction changes ('corners'; the polyline through them is the same path)."""
    if how == "cells" or cells.shape[0] <= 2:
        return cells
    steps = np.diff(cells, axis=0)
    turns = np.flatnonzero(np.any(steps[1:] != steps[:-1], axis=1)) + 1
    return cells[np.concatenate([[0], turns, [cells.shape[0] - 1]])]


def _free_line(a: np.ndarray, b: np.ndarray, blocked: np.ndarray) -> bool:
    """The straight line between the centres of cells a and b crosses only free cells, sampled every
    quarter cell (both ends included)."""
    n = int(np.max(np.abs(b - a))) * 4 + 2
    t = np.arange(n, dtype=np.float64) / (n - 1)
    ix = np.floor(a[0] + 0.5 + t * float(b[0] - a[0])).astype(np.int64)
    iy = np.floor(a[1] + 0.5 + t * float(b[1] - a[1])).astype(np.int64)
    return not blocked[ix, iy].any()


def visible_cells(cells: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """(k, 2) path cells -> its corners, dropping each corner that the line from the last kept one to the
    next corner passes in free cells (greedy, from the start)."""
    corners = simplify_cells(cells, "corners")
    kept, i = [0], 0
    while i < corners.shape[0] - 1:
        j = i + 1
        while j + 1 < corners.shape[0] and _free_line(corners[i], corners[j + 1], blocked):
            j += 1
        kept.append(j)
        i = j
    return corners[kept]


def polyline_length_m(points_m: np.ndarray) -> float:
    """Length of a (k, 2) polyline in metres."""
    d = np.diff(points_m, axis=0)
    return float(np.sum(np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])))


@dataclass(frozen=True)
class Plan:
    """The result of one planning request (docs/control-keys.md, `deliberative/plan`)."""

    status: str
    waypoints_m: np.ndarray
    length_m: float
    regions: tuple[int, ...]
    expanded_cells: int
    preplanned: bool
    fallback: bool

    def entry(self, request_id: int, goal_m: Sequence[float]) -> dict[str, Any]:
        return {"request_id": int(request_id), "goal": [float(goal_m[0]), float(goal_m[1])],
                "status": self.status, "waypoints_m": self.waypoints_m, "length_m": self.length_m,
                "regions": list(self.regions), "expanded_cells": self.expanded_cells,
                "preplanned": self.preplanned, "fallback": self.fallback}


def _failed(status: str, regions=(), expanded=0, preplanned=False, fallback=False) -> Plan:
    return Plan(status, np.zeros((0, 2)), 0.0, tuple(regions), expanded, preplanned, fallback)


class Planner:
    """Plans on one occupancy grid with (optionally) its regions and region graph.

    plan(start_m, goal_m, door_states) follows the thesis (§6.2.6): the Dijkstra route from the start's
    region to the goal's (a region of a point: the first region in file order holding its cell's
    centre); every cell of a region off the route is occupied (also where it overlaps a region of the
    route, as a door's outline overlaps the rooms it joins), except the regions holding the start's and
    the goal's cells; A*; when that finds nothing (or a point lies in no region, or no route exists),
    A* again over the whole matrix (`fallback`). Cells of closed doors are occupied in both.
    A start inside the inflation band (the robot stands near a wall) starts from the nearest free cell
    within the inflation distance, nearest by cell distance then by (ix, iy).
    """

    def __init__(self, grid: OccupancyGrid, config: PlannerConfig, raster: RegionRaster | None = None,
                 graph: RegionGraph | None = None, heuristic: bool = True):
        self.grid, self.config, self.raster, self.graph = grid, config, raster, graph
        self.heuristic = heuristic          # False: Dijkstra instead of A* (for comparisons)

    def with_grid(self, grid: OccupancyGrid) -> "Planner":
        return Planner(grid, self.config, self.raster, self.graph, self.heuristic)

    def _start_cell(self, cell: tuple[int, int], blocked: np.ndarray) -> tuple[int, int] | None:
        if not blocked[cell]:
            return cell
        reach = int(math.ceil(self.grid.inflation_m / self.grid.cell_m))
        nx, ny = blocked.shape
        best = None
        for ix in range(max(0, cell[0] - reach), min(nx, cell[0] + reach + 1)):
            for iy in range(max(0, cell[1] - reach), min(ny, cell[1] + reach + 1)):
                d2 = (ix - cell[0]) ** 2 + (iy - cell[1]) ** 2
                if not blocked[ix, iy] and d2 <= reach * reach and (best is None or (d2, ix, iy) < best):
                    best = (d2, ix, iy)
        return None if best is None else (best[1], best[2])

    def plan(self, start_m: Sequence[float], goal_m: Sequence[float],
             door_states: Mapping[str, str] | None = None) -> Plan:
        grid = self.grid
        start, goal = grid.cell_of(start_m), grid.cell_of(goal_m)
        if start is None or goal is None or grid.outside[start] or grid.outside[goal]:
            return _failed("outside_map")
        blocked = grid.occupied
        topological = self.raster is not None and self.graph is not None
        if topological:
            states = self.graph.initial_door_states() if door_states is None else door_states
            closed = sorted(i for i in self.graph.blocked(states) if self.graph.topology.node(i).type == "door")
            if closed:
                blocked = blocked | self.raster.mask(closed)
        if blocked[goal]:
            return _failed("goal_occupied")
        first = self._start_cell(start, blocked)
        if first is None:
            return _failed("unreachable")
        route: tuple[int, ...] = ()
        expanded = 0
        if self.config.preplan and topological:
            here, there = self.raster.regions_at(*first), self.raster.regions_at(*goal)
            if here and there:
                route = self.graph.route(here[0], there[0], self.graph.blocked(states)) or ()
            if route:
                kept = set(route) | set(here) | set(there)
                off_route = self.raster.mask([i for i in self.raster.ids if i not in kept])
                within = blocked | off_route
                search = astar(within, first, goal, self.heuristic)
                if search.cells is not None:
                    return self._done(search, within, route, search.expanded, preplanned=True, fallback=False)
                expanded = search.expanded
        tried = self.config.preplan and topological
        search = astar(blocked, first, goal, self.heuristic)
        if search.cells is None:
            return _failed("unreachable", route, expanded + search.expanded, preplanned=False, fallback=tried)
        return self._done(search, blocked, route, expanded + search.expanded, preplanned=False, fallback=tried)

    def _done(self, search: Search, blocked: np.ndarray, route, expanded: int, preplanned: bool,
              fallback: bool) -> Plan:
        if self.config.simplify == "visible":
            kept = visible_cells(search.cells, blocked)
        else:
            kept = simplify_cells(search.cells, self.config.simplify)
        points = self.grid.centre_of(kept)
        return Plan("ok", points, polyline_length_m(points), tuple(route), expanded, preplanned, fallback)

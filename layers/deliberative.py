"""The `deliberative` role: plans a path for every new plan request (docs/control-keys.md).

Reads `functional/plan_request` {request_id, start_m, goal_m, reason} (wakes it), `functional/map_updates`
{version, ops} (the polygonal map's edits, applied before planning: the matrix is regenerated, only
around the changed objects when they are closed solids) and `director/events` (wakes it; `set_door`
events open and close doors of the topology). Writes:

* `plan`: {request_id, goal, status, waypoints_m (k, 2), length_m, regions, expanded_cells, preplanned,
  fallback} for each new request id (layers.planner.Plan);
* `doors`: {states: {door name: "open" | "closed"}, dropped} after a tick with `set_door` events;
  `dropped` counts the malformed requests, map updates and door events ignored so far.

The keys it reads are params (`request_key`, `map_updates_key`, `events_key`), so a second robot's stack
can be wired to its own entries. Planning parameters: layers.planner.PlannerConfig.
"""
from __future__ import annotations

import math
from typing import Any

from bus.errors import ScenarioError
from bus.participant import Context, Participant
from layers.planner import Planner, PlannerConfig, parse_planner
from maps.grid import OccupancyGrid
from maps.polygon_map import PolygonMap
from maps.regions import RegionRaster
from maps.scenario import load_maps
from maps.topology import RegionGraph

KEY_PARAMS = {"request_key": "functional/plan_request", "map_updates_key": "functional/map_updates",
              "events_key": "director/events"}


def planner_config(scenario: Any, params: Any) -> PlannerConfig:
    return parse_planner(str(scenario.path), "roles.deliberative", params, set(KEY_PARAMS))


def build_planner(scenario: Any, config: PlannerConfig) -> tuple[Planner, PolygonMap]:
    """The planner of a scenario's [maps] (regions and topology when given) and the polygonal map it uses."""
    section = dict(scenario.section("maps"))
    if config.wall_thickness_m > 0:
        section["wall_thickness_m"] = config.wall_thickness_m
    maps = load_maps(scenario, section)
    grid = OccupancyGrid.from_map(maps.plan, config.cell_m, config.inflation_m)
    raster = graph = None
    if maps.regions is not None and maps.topology is not None:
        xs, ys = grid.centres()
        raster = RegionRaster(maps.regions, xs, ys)
        centres = {r.id: tuple(r.polygon.centroid.coords[0]) for r in maps.regions.regions}
        graph = RegionGraph(maps.topology, centres)
    return Planner(grid, config, raster, graph), maps.plan


def _point(value: Any) -> tuple[float, float] | None:
    if not isinstance(value, (list, tuple)) and not hasattr(value, "shape"):
        return None
    try:
        values = [float(v) for v in list(value)]
    except (TypeError, ValueError):
        return None
    if len(values) != 2 or not all(math.isfinite(v) for v in values):
        return None
    return values[0], values[1]


class Deliberative(Participant):
    """COHBRA's deliberative layer as a role (see the module docstring)."""

    role = "deliberative"
    period = None
    reads = tuple(KEY_PARAMS.values())
    wakes_on = (KEY_PARAMS["request_key"], KEY_PARAMS["events_key"])

    @classmethod
    def check(cls, scenario: Any, spec: Any) -> None:
        config = planner_config(scenario, spec.params)
        for name in KEY_PARAMS:
            value = spec.params.get(name, KEY_PARAMS[name])
            if not isinstance(value, str) or value.count("/") != 1:
                raise ScenarioError(str(scenario.path), f"roles.{spec.name}.{name}", f"{value!r} is not a 'role/entry' key",
                                    f"write {name} = \"{KEY_PARAMS[name]}\"")
        planner, _ = build_planner(scenario, config)
        if not planner.grid.occupied.size or planner.grid.occupied.all():
            raise ScenarioError(str(scenario.path), f"roles.{spec.name}.inflation_m", "no free cell in the matrix",
                                "lower inflation_m or cell_m")

    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        keys = {name: ctx.params.get(name, default) for name, default in KEY_PARAMS.items()}
        self.request_key, self.map_key, self.events_key = keys["request_key"], keys["map_updates_key"], keys["events_key"]
        self.reads = (self.request_key, self.map_key, self.events_key)
        self.wakes_on = (self.request_key, self.events_key)
        self.config = planner_config(ctx.scenario, ctx.params)
        self.base_planner, self.base_plan = build_planner(ctx.scenario, self.config)
        self._reset()

    def _reset(self) -> None:
        self.planner, self.plan_map = self.base_planner, self.base_plan
        graph = self.planner.graph
        self.door_states = graph.initial_door_states() if graph is not None else {}
        self.map_version: int | None = None
        self.map_ops: list = []
        self.last_request: int | None = None
        self.dropped = 0

    def state(self) -> dict[str, Any]:
        return {"door_states": dict(sorted(self.door_states.items())), "map_version": self.map_version,
                "map_ops": list(self.map_ops),
                "last_request": self.last_request, "dropped": self.dropped}

    def restore(self, state: dict[str, Any]) -> None:
        self._reset()
        if state["map_version"] is not None:
            self._apply_map({"version": state["map_version"], "ops": state["map_ops"]})
        self.door_states = {str(k): str(v) for k, v in state["door_states"].items()}
        self.last_request = state["last_request"]
        self.dropped = int(state["dropped"])

    # inputs ------------------------------------------------------------------------------------
    def _apply_doors(self, events: Any) -> bool:
        """Apply this tick's set_door events; True when there was at least one."""
        seen = False
        for event in events if isinstance(events, list) else []:
            if not isinstance(event, dict) or event.get("action") != "set_door":
                continue
            seen = True
            name, state = event.get("name"), event.get("state")
            if name in self.door_states and state in ("open", "closed") and set(event) <= {"action", "name", "state"}:
                self.door_states[name] = state
            else:
                self.dropped += 1
        return seen

    def _apply_map(self, entry: Any) -> None:
        if entry is None:
            return
        if not isinstance(entry, dict) or isinstance(entry.get("version"), bool) or \
                not isinstance(entry.get("version"), int) or not isinstance(entry.get("ops"), (list, tuple)):
            self.dropped += 1
            return
        if entry["version"] == self.map_version:
            return
        try:
            new_map = self.base_plan.with_updates(entry["ops"])
        except (ValueError, TypeError):
            self.dropped += 1
            self.map_version = entry["version"]     # counted once, not on every later request
            return
        grid, _ = self.planner.grid.updated(self.plan_map, new_map)
        self.planner, self.plan_map = self.planner.with_grid(grid), new_map
        self.map_version, self.map_ops = entry["version"], list(entry["ops"])

    # the step ----------------------------------------------------------------------------------
    def step(self, tick: int, bb) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if bb.changed(self.events_key) and self._apply_doors(bb.get(self.events_key)):
            out["doors"] = {"states": dict(sorted(self.door_states.items())), "dropped": self.dropped}
        if not bb.changed(self.request_key):
            return out
        request = bb.get(self.request_key)
        request_id = request.get("request_id") if isinstance(request, dict) else None
        start, goal = (_point(request.get("start_m")), _point(request.get("goal_m"))) if isinstance(request, dict) \
            else (None, None)
        if isinstance(request_id, bool) or not isinstance(request_id, int) or start is None or goal is None:
            self.dropped += 1
            return out
        if request_id == self.last_request:
            return out
        self._apply_map(bb.get(self.map_key))
        self.last_request = request_id
        plan = self.planner.plan(start, goal, self.door_states)
        out["plan"] = plan.entry(request_id, goal)
        return out

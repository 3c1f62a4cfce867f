"""Load a scenario's [maps] section: plan (DXF or map_server YAML), regions, topology; check bounds."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from bus.errors import ScenarioError
from maps.dxf import SOLID_LAYERS, WALL_LAYERS, load_regions, load_walls
from maps.image import load_ros_map
from maps.polygon_map import PolygonMap, Wall
from maps.regions import Regions
from maps.topology import Topology, load_topology

_FIELDS = {"plan", "regions", "topology", "units", "wall_layers", "solid_layers", "clearance_m", "cell_m",
           "bounds_m", "wall_thickness_m"}
BOUNDS_TOLERANCE_M = 0.05


@dataclass(frozen=True)
class MapSet:
    """The control system's maps of one scenario: the polygonal plan, its regions and topology (optional)."""

    plan: PolygonMap
    regions: Regions | None
    topology: Topology | None


def thicken(walls: list[Wall], thickness_m: float) -> list[Wall]:
    """Walls drawn as centre lines (every edge of a non-solid wall) -> closed solid boxes of the given
    thickness, lengthened by half the thickness at each end (the world's extrusion)."""
    out: list[Wall] = []
    half = thickness_m / 2
    for wall in walls:
        if wall.solid:
            out.append(wall)
            continue
        for k, (x0, y0, x1, y1) in enumerate(wall.segments()):
            length = math.hypot(x1 - x0, y1 - y0)
            ux, uy = (x1 - x0) / length, (y1 - y0) / length
            nx, ny = -uy * half, ux * half
            ax, ay, bx, by = x0 - ux * half, y0 - uy * half, x1 + ux * half, y1 + uy * half
            pts = np.array([[ax + nx, ay + ny], [bx + nx, by + ny], [bx - nx, by - ny], [ax - nx, ay - ny]])
            out.append(Wall(f"{wall.id}" if k == 0 else f"{wall.id}.{k}", pts, closed=True, solid=True))
    return out


def _number(file: str, field: str, value: Any, minimum: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < minimum:
        raise ScenarioError(file, field, f"expected a number >= {minimum}, got {value!r}", "fix the value")
    return float(value)


def load_maps(scenario: Any, section: Mapping[str, Any] | None = None) -> MapSet:
    """The maps named in the scenario's [maps] section (paths relative to the scenario file).

    Fields: plan (required: .dxf or map_server .yaml), regions (.dxf), topology (.txt), units ('m', 'cm',
    'mm', overriding the DXF header), wall_layers, solid_layers, clearance_m (free-space margin kept off
    the walls, default 0), cell_m (free grid cell, default 0.01), bounds_m ([xmin, ymin, xmax, ymax] the
    plan must match within 5 cm), wall_thickness_m (walls drawn as centre lines get this thickness).
    """
    file = str(scenario.path)
    maps = scenario.section("maps") if section is None else section
    unknown = set(maps) - _FIELDS
    if unknown:
        raise ScenarioError(file, f"maps.{sorted(unknown)[0]}", "unknown field", f"the [maps] fields are {sorted(_FIELDS)}")
    if "plan" not in maps or not isinstance(maps["plan"], str):
        raise ScenarioError(file, "maps.plan", "missing", "add plan = \"plan.dxf\" to [maps]")
    units = maps.get("units")
    clearance = _number(file, "maps.clearance_m", maps.get("clearance_m", 0.0), 0.0)
    cell = _number(file, "maps.cell_m", maps.get("cell_m", 0.01), 1e-4)
    thickness = _number(file, "maps.wall_thickness_m", maps.get("wall_thickness_m", 0.0), 0.0)
    plan_path = scenario.resolve(maps["plan"])
    if plan_path.suffix.lower() in (".yaml", ".yml"):
        plan = load_ros_map(plan_path, clearance)
    else:
        walls = load_walls(plan_path, tuple(maps.get("wall_layers", WALL_LAYERS)),
                           tuple(maps.get("solid_layers", SOLID_LAYERS)), units)
        if thickness > 0:
            walls = thicken(walls, thickness)
        plan = PolygonMap(walls, clearance, cell, source=str(plan_path))
        if plan.enclosed().is_empty:
            raise ScenarioError(str(plan_path), "maps.plan", "the walls enclose no area",
                                "close the outer boundary of the plan")
    bounds = plan.bounds_m
    if "bounds_m" in maps:
        want = maps["bounds_m"]
        if len(want) != 4:
            raise ScenarioError(file, "maps.bounds_m", "expected [xmin, ymin, xmax, ymax]", "give four numbers")
        if max(abs(float(a) - b) for a, b in zip(want, bounds)) > BOUNDS_TOLERANCE_M + thickness:
            raise ScenarioError(str(plan_path), "maps.bounds_m",
                                f"plan spans {tuple(round(b, 3) for b in bounds)} m, scenario says {tuple(want)}",
                                "check the drawing units ($INSUNITS) or fix bounds_m")
    regions = None
    if "regions" in maps:
        regions_path = scenario.resolve(maps["regions"])
        regions = load_regions(regions_path, units)
        pts = np.vstack([r.points_m for r in regions.regions])
        slack = BOUNDS_TOLERANCE_M + thickness
        if (pts[:, 0].min() < bounds[0] - slack or pts[:, 1].min() < bounds[1] - slack
                or pts[:, 0].max() > bounds[2] + slack or pts[:, 1].max() > bounds[3] + slack):
            raise ScenarioError(str(regions_path), "maps.regions", "regions reach outside the plan's bounds",
                                "draw regions in the plan's units and frame")
    topology = load_topology(scenario.resolve(maps["topology"])) if "topology" in maps else None
    if topology is not None and regions is not None:
        missing = sorted(set(n.id for n in topology.nodes) - set(regions.ids))
        if missing:
            raise ScenarioError(file, "maps.topology", f"regions {missing} of the topology have no outline",
                                "draw them in the regions DXF")
        extra = sorted(set(regions.ids) - set(n.id for n in topology.nodes))
        if extra:
            raise ScenarioError(str(scenario.resolve(maps["regions"])), "maps.regions",
                                f"regions {extra} of the regions DXF are not in the topology",
                                "add a 'region <id> <type> <state> <name>' line and an adjacency row for each, "
                                "or delete the outlines")
    return MapSet(plan, regions, topology)

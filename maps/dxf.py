"""Read walls and regions from DXF files (ezdxf): LINE / LWPOLYLINE / POLYLINE in metres."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from bus.errors import ScenarioError
from maps.polygon_map import Wall
from maps.regions import Region, Regions

WALL_LAYERS = ("WALLS",)
SOLID_LAYERS = ("FURNITURE",)
REGION_LAYER_PREFIX = "REGION_"
#: $INSUNITS code -> metres per drawing unit
UNIT_SCALE = {4: 0.001, 5: 0.01, 6: 1.0}
UNIT_NAMES = {"mm": 4, "cm": 5, "m": 6}


def _read(path: Path, field: str):
    import ezdxf  # here, not at import: the roles that only look this module up do not load ezdxf
    file = str(path)
    if not Path(path).is_file():
        raise ScenarioError(file, field, "file not found", "check the file name in the scenario's [maps] section")
    try:
        return ezdxf.readfile(path)
    except (OSError, ezdxf.DXFError) as exc:
        raise ScenarioError(file, field, f"not a readable DXF ({exc})", "save the drawing as DXF R2000 or newer") from exc


def _scale(doc, file: str, field: str, units: str | None) -> float:
    code = UNIT_NAMES.get(units) if units else int(doc.header.get("$INSUNITS", 0))
    if units and code is None:
        raise ScenarioError(file, "maps.units", f"unknown unit {units!r}", "use 'm', 'cm' or 'mm'")
    if code not in UNIT_SCALE:
        raise ScenarioError(file, f"{field} $INSUNITS", f"drawing units code {code} is not metres, cm or mm",
                            "set $INSUNITS = 6 (metres) in the drawing, or units = \"m\" in [maps]")
    return UNIT_SCALE[code]


def _polyline_points(entity) -> tuple[np.ndarray, bool]:
    kind = entity.dxftype()
    if kind == "LWPOLYLINE":
        pts = np.array([(p[0], p[1]) for p in entity.get_points("xy")], dtype=np.float64)
        return pts, bool(entity.closed)
    pts = np.array([(v.dxf.location.x, v.dxf.location.y) for v in entity.vertices], dtype=np.float64)
    return pts, bool(entity.is_closed)


def _strip_repeat(pts: np.ndarray, closed: bool) -> tuple[np.ndarray, bool]:
    if pts.shape[0] > 2 and np.array_equal(pts[0], pts[-1]):
        return pts[:-1], True
    return pts, closed


def load_walls(path: Path, wall_layers: Sequence[str] = WALL_LAYERS, solid_layers: Sequence[str] = SOLID_LAYERS,
               units: str | None = None) -> list[Wall]:
    """Walls of a plan DXF: entities on `wall_layers` are walls, closed ones on `solid_layers` are solid.

    Wall ids are `wall_<i>` / `furniture_<i>`, i counting the layer's entities in file order from 0 (the
    world's object names, docs/scenario-format.md). Raises ScenarioError for a missing/unreadable file, unknown
    units, an entity type that is not LINE/LWPOLYLINE/POLYLINE, a degenerate or non-finite wall, an
    open polyline on a solid layer, or no wall at all.
    """
    file = str(path)
    doc = _read(path, "maps.plan")
    scale = _scale(doc, file, "maps.plan", units)
    walls: list[Wall] = []
    wanted = {layer.upper() for layer in wall_layers} | {layer.upper() for layer in solid_layers}
    solid = {layer.upper() for layer in solid_layers}
    counts = {"wall": 0, "furniture": 0}
    for entity in doc.modelspace():
        layer = entity.dxf.layer.upper()
        if layer not in wanted:
            continue
        kind = entity.dxftype()
        where = f"entity {entity.dxf.handle} ({kind} on layer {entity.dxf.layer})"
        if kind == "LINE":
            pts = np.array([[entity.dxf.start.x, entity.dxf.start.y], [entity.dxf.end.x, entity.dxf.end.y]])
            closed = False
        elif kind in ("LWPOLYLINE", "POLYLINE"):
            pts, closed = _strip_repeat(*_polyline_points(entity))
        else:
            raise ScenarioError(file, where, "walls must be LINE, LWPOLYLINE or POLYLINE",
                                "explode blocks, arcs and splines into lines")
        pts = pts * scale
        if not np.all(np.isfinite(pts)) or pts.shape[0] < 2 or np.all(pts == pts[0]):
            raise ScenarioError(file, where, "degenerate wall (fewer than two distinct points)", "delete or fix it")
        is_solid = layer in solid
        if kind != "LINE" and not closed:
            raise ScenarioError(file, where, "non-closed plan: a polyline wall or footprint must be closed",
                                "close the polyline, or draw open walls as LINE entities")
        prefix = "furniture" if is_solid else "wall"
        walls.append(Wall(f"{prefix}_{counts[prefix]}", pts, closed=closed, solid=is_solid))
        counts[prefix] += 1
    if not walls:
        raise ScenarioError(file, "maps.plan", f"no walls on layers {sorted(wanted)}",
                            "draw walls as LINE/LWPOLYLINE on layer WALLS, or set wall_layers in [maps]")
    return walls


def load_regions(path: Path, units: str | None = None) -> Regions:
    """Regions of a regions DXF: one closed LWPOLYLINE per region on layer REGION_<id>.

    Raises ScenarioError for an open outline, a bad layer name, duplicate ids or no region.
    """
    file = str(path)
    doc = _read(path, "maps.regions")
    scale = _scale(doc, file, "maps.regions", units)
    regions: list[Region] = []
    for entity in doc.modelspace():
        layer = entity.dxf.layer
        if not layer.upper().startswith(REGION_LAYER_PREFIX) or entity.dxftype() not in ("LWPOLYLINE", "POLYLINE"):
            continue
        where = f"entity {entity.dxf.handle} on layer {layer}"
        try:
            region_id = int(layer[len(REGION_LAYER_PREFIX):])
        except ValueError:
            raise ScenarioError(file, where, "region layer names are REGION_<integer id>", "rename the layer") from None
        pts, closed = _strip_repeat(*_polyline_points(entity))
        if not closed:
            raise ScenarioError(file, where, "region outline is not closed", "close the polyline")
        if pts.shape[0] < 3 or not np.all(np.isfinite(pts)):
            raise ScenarioError(file, where, "a region needs at least three finite points", "fix the outline")
        if any(r.id == region_id for r in regions):
            raise ScenarioError(file, where, f"duplicate region id {region_id}", "one outline per region layer")
        regions.append(Region(region_id, pts * scale))
    if not regions:
        raise ScenarioError(file, "maps.regions", "no region outlines", "draw closed LWPOLYLINEs on REGION_<id> layers")
    return Regions(tuple(regions))

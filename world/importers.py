"""Build world solids from files: DXF floor plans, ROS map_server maps (PGM/PNG + YAML), mesh files.

Every importer raises ScenarioError naming the file, the scenario field that named it and the fix.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString, MultiLineString

from bus.errors import ScenarioError
from world.floorplans import FURNITURE_LAYER, WALL_LAYER
from world.shapes import Solid, prism, wall

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")


def _require_file(path: Path, field: str, what: str) -> None:
    if not path.is_file():
        raise ScenarioError(str(path), field, f"{what} not found", f"check the path in {field} (relative to the scenario)")


Segment = tuple[tuple[float, float], tuple[float, float]]


def plan_walls(path: Path, field: str) -> tuple[list[Segment], list[np.ndarray]]:
    """A DXF plan -> (wall segments ((x0, y0), (x1, y1)) in m, furniture footprints (n, 2) in m)."""
    import ezdxf
    _require_file(path, field, "DXF plan")
    try:
        doc = ezdxf.readfile(path)
    except (IOError, ezdxf.DXFStructureError) as exc:
        raise ScenarioError(str(path), field, f"not a readable DXF file ({exc})", "export the plan as DXF R12 or later") from exc
    units = doc.header.get("$INSUNITS", 0)
    if units not in (0, 6):
        raise ScenarioError(str(path), f"{field}: $INSUNITS", f"drawing units are code {units}, not metres (6)",
                            "scale the drawing to metres and set $INSUNITS = 6")
    segments, furniture = [], []
    for i, e in enumerate(doc.modelspace()):
        layer = e.dxf.layer.upper()
        if layer not in (WALL_LAYER, FURNITURE_LAYER):
            continue
        kind = e.dxftype()
        if kind == "LINE" and layer == WALL_LAYER:
            a, b = (float(e.dxf.start.x), float(e.dxf.start.y)), (float(e.dxf.end.x), float(e.dxf.end.y))
            if a != b:
                segments.append((a, b))
        elif kind == "LWPOLYLINE":
            pts = [(float(p[0]), float(p[1])) for p in e.get_points("xy")]
            closed = e.closed or (len(pts) > 2 and pts[0] == pts[-1])
            if not closed:
                raise ScenarioError(str(path), f"{field}: entity #{i} (LWPOLYLINE on layer {e.dxf.layer}, handle {e.dxf.handle})",
                                    "the plan has a polyline that is not closed",
                                    "close the polyline (set its 'closed' flag) or draw the walls as LINEs")
            if pts[0] == pts[-1]:
                pts = pts[:-1]
            if layer == WALL_LAYER:
                edges = [(pts[k], pts[(k + 1) % len(pts)]) for k in range(len(pts))]
                segments += [(a, b) for a, b in edges if a != b]
            else:
                furniture.append(np.asarray(pts, dtype=np.float64))
    if not segments and not furniture:
        raise ScenarioError(str(path), field, f"no LINE/LWPOLYLINE on layers {WALL_LAYER} or {FURNITURE_LAYER}",
                            f"put the walls on a layer named {WALL_LAYER}")
    return segments, furniture


def plan_solids(path: Path, field: str, thickness_m: float, wall_height_m: float,
                furniture_height_m: float) -> list[tuple[str, Solid]]:
    """A DXF plan -> named solids `wall_<i>` and `furniture_<i>` in world coordinates."""
    segments, furniture = plan_walls(path, field)
    out = [(f"wall_{i}", wall(a, b, thickness_m, wall_height_m)) for i, (a, b) in enumerate(segments)]
    for i, pts in enumerate(furniture):
        try:
            out.append((f"furniture_{i}", prism(pts, 0.0, furniture_height_m)))
        except ValueError as exc:
            raise ScenarioError(str(path), f"{field}: furniture #{i}", str(exc), "draw a simple closed footprint") from exc
    return out


def ros_map_solid(yaml_path: Path, field: str, wall_height_m: float) -> Solid:
    """A ROS map_server map (YAML + PGM/PNG image) -> one solid: every occupied cell extruded.

    Cells with occupancy p > occupied_thresh are walls (p = (255 - value) / 255, or value / 255 with
    negate: 1); row 0 of the image is the top (largest y); `origin` is the lower-left cell's corner.
    """
    import yaml
    from PIL import Image
    _require_file(yaml_path, field, "ROS map YAML")
    try:
        meta = yaml.safe_load(yaml_path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ScenarioError(str(yaml_path), field, f"not readable YAML ({exc})", "fix the YAML syntax") from exc
    if not isinstance(meta, dict):
        raise ScenarioError(str(yaml_path), field, "not a map_server YAML mapping", "give image, resolution, origin")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise ScenarioError(str(yaml_path), key, "missing", f"add {key} (see ROS map_server)")
    resolution = meta["resolution"]
    if not isinstance(resolution, (int, float)) or not resolution > 0:
        raise ScenarioError(str(yaml_path), "resolution", f"{resolution!r} is not a positive number of metres per cell",
                            "write resolution: 0.05")
    origin = meta["origin"]
    if not (isinstance(origin, list) and len(origin) == 3 and all(isinstance(v, (int, float)) for v in origin)):
        raise ScenarioError(str(yaml_path), "origin", f"{origin!r} is not [x, y, yaw]", "write origin: [0.0, 0.0, 0.0]")
    if origin[2] != 0:
        raise ScenarioError(str(yaml_path), "origin", "a rotated map origin is not supported", "use yaw 0")
    image_path = (yaml_path.parent / str(meta["image"])).resolve()
    _require_file(image_path, f"{yaml_path.name}: image", "map image")
    try:
        pixels = np.asarray(Image.open(image_path).convert("L"), dtype=np.float64)
    except OSError as exc:
        raise ScenarioError(str(image_path), "image", f"not a readable image ({exc})", "give a PGM or PNG file") from exc
    occupancy = pixels / 255.0 if meta.get("negate", 0) else (255.0 - pixels) / 255.0
    occupied = occupancy > float(meta.get("occupied_thresh", 0.65))
    rows = occupied.shape[0]
    res, ox, oy = float(resolution), float(origin[0]), float(origin[1])
    boxes = []
    for r in range(rows):
        line = np.concatenate([[False], occupied[r], [False]])
        edges = np.flatnonzero(line[1:] != line[:-1])
        y0 = oy + (rows - 1 - r) * res
        for c0, c1 in zip(edges[0::2], edges[1::2]):
            boxes.append((ox + c0 * res, y0, ox + c1 * res, y0 + res))
    if not boxes:
        raise ScenarioError(str(image_path), "image", "no occupied cell", "check occupied_thresh and negate")
    vertices, faces, outlines = [], [], []
    for x0, y0, x1, y1 in boxes:
        s = prism(np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1)]), 0.0, wall_height_m)
        faces.append(s.faces + sum(v.shape[0] for v in vertices))
        vertices.append(s.vertices)
        outlines.append(s.outline)
    return Solid(np.vstack(vertices), np.vstack(faces), shapely.unary_union(outlines))


def section_segments(vertices: np.ndarray, faces: np.ndarray, z_m: float) -> MultiLineString:
    """The mesh's cut by the plane z = z_m as 2D segments (vertices on the plane count as above it)."""
    tri = vertices[faces]
    s = tri[:, :, 2] - z_m
    above = s >= 0
    crossing = above.any(axis=1) & ~above.all(axis=1)
    tri, above = tri[crossing], above[crossing]
    points = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        cut = above[:, i] != above[:, j]
        # the same cut point, bit for bit, for both triangles sharing an edge: order its ends
        a, b = tri[:, i], tri[:, j]
        same_x, same_xy = a[:, 0] == b[:, 0], (a[:, 0] == b[:, 0]) & (a[:, 1] == b[:, 1])
        swap = (a[:, 0] > b[:, 0]) | (same_x & (a[:, 1] > b[:, 1])) | (same_xy & (a[:, 2] > b[:, 2]))
        lo, hi = np.where(swap[:, None], b, a), np.where(swap[:, None], a, b)
        s_lo, s_hi = lo[:, 2] - z_m, hi[:, 2] - z_m
        f = s_lo / np.where(cut, s_lo - s_hi, 1.0)
        points.append((cut, lo[:, :2] + (hi[:, :2] - lo[:, :2]) * f[:, None]))
    lines = []
    for k in range(tri.shape[0]):
        ends = [tuple(float(v) for v in p[k]) for cut, p in points if cut[k]]
        if len(ends) == 2 and ends[0] != ends[1]:
            lines.append(LineString(ends))
    return MultiLineString(lines)


def mesh_solid(path: Path, field: str, section_z_m: float) -> Solid:
    """A mesh file (OBJ, STL, PLY, GLB/glTF, OFF; z up, metres) -> a solid; its outline is the mesh's
    cross-section at height section_z_m (closed loops as polygons, plus the cut segments themselves)."""
    import trimesh
    _require_file(path, field, "mesh file")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ScenarioError(str(path), field, f"unsupported mesh type {path.suffix!r}",
                            f"use one of {', '.join(MESH_SUFFIXES)}")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # noqa: BLE001 - trimesh raises many types on bad files
        raise ScenarioError(str(path), field, f"not a readable mesh ({exc})", "export it again as OBJ/STL/PLY/GLB") from exc
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ScenarioError(str(path), field, "holds no triangles", "export a triangle mesh")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces, dtype=np.int64)
    segments = section_segments(vertices, faces, section_z_m)
    parts = list(shapely.polygonize(list(segments.geoms)).geoms) + [segments] if len(segments.geoms) else []
    outline = shapely.unary_union(parts) if parts else MultiLineString()
    return Solid(vertices, faces, outline)

"""ROS map_server maps (YAML + PGM/PNG occupancy image) converted to wall segments and a free grid."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from bus.errors import ScenarioError
from maps.polygon_map import FreeGrid, PolygonMap, Wall


def _runs(edge: np.ndarray) -> list[tuple[int, int, int]]:
    """(rows, cols) bool -> (row, start col, end col exclusive) of each horizontal run of True."""
    out = []
    padded = np.zeros((edge.shape[0], edge.shape[1] + 2), dtype=np.int8)
    padded[:, 1:-1] = edge
    diff = np.diff(padded, axis=1)
    for r in range(edge.shape[0]):
        starts = np.flatnonzero(diff[r] == 1)
        ends = np.flatnonzero(diff[r] == -1)
        out.extend((r, int(s), int(e)) for s, e in zip(starts, ends))
    return out


def occupancy_to_walls(occupied: np.ndarray, resolution_m: float, origin_m: tuple[float, float]) -> list[Wall]:
    """(nx, ny) bool occupancy (x right, y up, cell (0, 0) at origin_m) -> boundary segments of occupied cells,
    merged into maximal horizontal and vertical runs."""
    occ = np.pad(occupied.astype(bool), 1)
    walls: list[Wall] = []
    x0, y0 = origin_m
    # boundaries between cell (i, j) and (i, j+1): horizontal lines at y = j+1
    horiz = occ[1:-1, :-1] != occ[1:-1, 1:]           # (nx, ny+1) : edge at y index j
    for j, s, e in _runs(horiz.T):
        y = y0 + j * resolution_m
        walls.append(Wall(f"h{len(walls)}", np.array([[x0 + s * resolution_m, y], [x0 + e * resolution_m, y]])))
    vert = occ[:-1, 1:-1] != occ[1:, 1:-1]             # (nx+1, ny) : edge at x index i
    for i, s, e in _runs(vert):
        x = x0 + i * resolution_m
        walls.append(Wall(f"v{len(walls)}", np.array([[x, y0 + s * resolution_m], [x, y0 + e * resolution_m]])))
    return walls


def load_ros_map(yaml_path: Path, clearance_m: float = 0.0) -> PolygonMap:
    """A map_server YAML (image, resolution, origin, negate, occupied_thresh, free_thresh) -> PolygonMap.

    Occupied pixels become walls along their boundary; free pixels (rasterised at the image resolution,
    eroded by clearance_m) are the free grid. Raises ScenarioError for missing fields or files.
    """
    import yaml  # here, not at the top: only a scenario with a ROS map needs YAML and PIL
    from PIL import Image

    file = str(yaml_path)
    try:
        meta = yaml.safe_load(Path(yaml_path).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ScenarioError(file, "map", f"cannot be read as YAML ({exc})", "give a map_server YAML file") from exc
    for key in ("image", "resolution", "origin"):
        if not isinstance(meta, dict) or key not in meta:
            raise ScenarioError(file, key, "missing", "a map_server YAML has image, resolution and origin")
    resolution = float(meta["resolution"])
    origin = meta["origin"]
    if not (resolution > 0 and np.isfinite(resolution)):
        raise ScenarioError(file, "resolution", "must be a positive number of metres per pixel", "fix it")
    if float(origin[2]) != 0.0:
        raise ScenarioError(file, "origin", "rotated map origins are not supported", "set the yaw to 0")
    image_path = Path(yaml_path).parent / meta["image"]
    try:
        pixels = np.asarray(Image.open(image_path).convert("L"), dtype=np.float64) / 255.0
    except OSError as exc:
        raise ScenarioError(str(image_path), "image", f"cannot be read ({exc})", "check the image file name") from exc
    occupancy = pixels if int(meta.get("negate", 0)) else 1.0 - pixels
    occupied = occupancy > float(meta.get("occupied_thresh", 0.65))
    free = occupancy < float(meta.get("free_thresh", 0.196))
    # image row 0 is the top: flip to y up, transpose to (x, y)
    occupied, free = occupied[::-1].T, free[::-1].T
    if clearance_m > 0:
        from scipy.ndimage import binary_erosion
        steps = int(np.ceil(clearance_m / resolution))
        free = binary_erosion(free, iterations=steps, border_value=0)
    walls = occupancy_to_walls(occupied, resolution, (float(origin[0]), float(origin[1])))
    if not walls:
        raise ScenarioError(str(image_path), "image", "no occupied pixels", "the map needs walls")
    grid = FreeGrid((float(origin[0]), float(origin[1])), resolution, free)
    return PolygonMap(walls, clearance_m, resolution, free_grid=grid, source=file)

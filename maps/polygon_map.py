"""A polygonal map: walls as segments in metres, free space as a boolean grid, run-time map updates."""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, MultiLineString, Polygon
from shapely.ops import polygonize, unary_union

MAX_GRID_CELLS = 2_000_000


@dataclass(frozen=True)
class Wall:
    """One wall polyline: id (DXF handle or update id), points_m (k, 2), closed ring or open chain.

    solid: a closed wall whose inside is an obstacle (not free space), e.g. a box or a map update.
    """

    id: str
    points_m: np.ndarray
    closed: bool = False
    solid: bool = False

    def segments(self) -> np.ndarray:
        """(k-1 or k, 4) rows x0, y0, x1, y1."""
        pts = np.asarray(self.points_m, dtype=np.float64)
        if self.closed:
            pts = np.vstack([pts, pts[:1]])
        return np.hstack([pts[:-1], pts[1:]])


class FreeGrid:
    """Free space rasterised on cell centres: origin_m (x0, y0) of cell (0, 0)'s corner, cell_m, mask (nx, ny)."""

    def __init__(self, origin_m: tuple[float, float], cell_m: float, mask: np.ndarray):
        self.origin_m = (float(origin_m[0]), float(origin_m[1]))
        self.cell_m = float(cell_m)
        self.mask = np.ascontiguousarray(mask, dtype=bool)
        self.free_index = np.flatnonzero(self.mask.ravel())   # sorted flat indices of free cells

    @property
    def shape(self) -> tuple[int, int]:
        return self.mask.shape

    @property
    def free_area_m2(self) -> float:
        return float(self.free_index.size) * self.cell_m * self.cell_m

    def cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(n, 2) points -> (ix, iy, inside bounds) as int64, int64, bool arrays of shape (n,)."""
        ix = np.floor((xy[:, 0] - self.origin_m[0]) / self.cell_m).astype(np.int64)
        iy = np.floor((xy[:, 1] - self.origin_m[1]) / self.cell_m).astype(np.int64)
        nx, ny = self.mask.shape
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        return ix, iy, inside

    def is_free(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) points in metres -> (n,) bool: the point's cell is free."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        ix, iy, inside = self.cells(xy)
        if inside.all():
            return self.mask[ix, iy]
        out = np.zeros(xy.shape[0], dtype=bool)
        out[inside] = self.mask[ix[inside], iy[inside]]
        return out

    def sample(self, rng: Any, n: int, within: np.ndarray | None = None) -> np.ndarray:
        """n points uniform over the free cells (or the free cells flagged in `within`, flat (nx*ny,) bool).

        Three R250 uniforms per point: the cell, then the position inside it. Returns (n, 2) metres.
        """
        index = self.free_index if within is None else np.flatnonzero(self.mask.ravel() & within)
        if index.size == 0:
            raise ValueError("no free cell to sample from")
        u = np.asarray(rng.uniform_array(3 * n), dtype=np.float64).reshape(n, 3)
        pick = np.minimum((u[:, 0] * index.size).astype(np.int64), index.size - 1)
        flat = index[pick]
        ny = self.mask.shape[1]
        ix, iy = flat // ny, flat % ny
        x = self.origin_m[0] + (ix + u[:, 1]) * self.cell_m
        y = self.origin_m[1] + (iy + u[:, 2]) * self.cell_m
        return np.stack([x, y], axis=1)

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(nx,) and (ny,) cell-centre coordinates in metres."""
        nx, ny = self.mask.shape
        xs = self.origin_m[0] + (np.arange(nx) + 0.5) * self.cell_m
        ys = self.origin_m[1] + (np.arange(ny) + 0.5) * self.cell_m
        return xs, ys


def grid_cell_for(bounds_m: Sequence[float], cell_m: float) -> float:
    """The requested cell size, enlarged so that the grid holds at most MAX_GRID_CELLS cells."""
    width, height = bounds_m[2] - bounds_m[0], bounds_m[3] - bounds_m[1]
    floor = float(np.sqrt(width * height / MAX_GRID_CELLS))
    return max(float(cell_m), floor)


def rasterise(geometry: Any, bounds_m: Sequence[float], cell_m: float) -> FreeGrid:
    """A shapely (multi)polygon -> FreeGrid over bounds_m (xmin, ymin, xmax, ymax): cell centres inside it."""
    x0, y0 = float(bounds_m[0]), float(bounds_m[1])
    nx = max(1, int(np.ceil((bounds_m[2] - x0) / cell_m)))
    ny = max(1, int(np.ceil((bounds_m[3] - y0) / cell_m)))
    xs = x0 + (np.arange(nx) + 0.5) * cell_m
    ys = y0 + (np.arange(ny) + 0.5) * cell_m
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    shapely.prepare(geometry)
    mask = shapely.contains_xy(geometry, gx.ravel(), gy.ravel()).reshape(nx, ny)
    return FreeGrid((x0, y0), cell_m, mask)


class PolygonMap:
    """Walls in metres, the free space they enclose, and run-time updates.

    Free space = the union of the faces the walls enclose, minus solid walls, minus a band of
    clearance_m around every wall (so sampled poses keep the robot off the walls). When free_grid is
    given (maps from occupancy images) it is used instead. `segments_m` is (S, 4): x0, y0, x1, y1.
    """

    def __init__(self, walls: Iterable[Wall], clearance_m: float = 0.0, cell_m: float = 0.01,
                 free_grid: FreeGrid | None = None, source: str = ""):
        self.walls: tuple[Wall, ...] = tuple(walls)
        self.clearance_m = float(clearance_m)
        self.cell_m = float(cell_m)
        self.source = source
        parts = [w.segments() for w in self.walls]
        self.segments_m = np.ascontiguousarray(np.vstack(parts) if parts else np.zeros((0, 4)), dtype=np.float64)
        self._given_grid = free_grid
        self._free_grid: FreeGrid | None = free_grid
        self._free_polygon = None
        self._inside_grid: FreeGrid | None = None

    # --- geometry -----------------------------------------------------------------------------
    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of all walls."""
        if self.segments_m.shape[0] == 0:
            return (0.0, 0.0, 0.0, 0.0)
        xs = self.segments_m[:, [0, 2]]
        ys = self.segments_m[:, [1, 3]]
        return (float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max()))

    @property
    def digest(self) -> str:
        """SHA-256 (hex) of the segments: identifies the geometry for caches."""
        return hashlib.sha256(self.segments_m.tobytes()).hexdigest()

    def enclosed(self) -> Any:
        """The shapely area enclosed by the walls, solids removed (no clearance band)."""
        lines = [LineString(w.points_m.tolist() + ([w.points_m[0].tolist()] if w.closed else []))
                 for w in self.walls]
        noded = unary_union(MultiLineString(lines)) if lines else MultiLineString()
        faces = list(polygonize(noded))
        area = unary_union(faces) if faces else Polygon()
        solids = [Polygon(w.points_m) for w in self.walls if w.closed and w.solid]
        if solids:
            area = area.difference(unary_union(solids))
        return area

    def free_polygon(self) -> Any:
        """The free space as a shapely geometry: enclosed area minus the clearance band."""
        if self._free_polygon is None:
            area = self.enclosed()
            if self.clearance_m > 0 and self.walls:
                band = unary_union([LineString(w.points_m.tolist() + ([w.points_m[0].tolist()] if w.closed else []))
                                    for w in self.walls]).buffer(self.clearance_m)
                area = area.difference(band)
            self._free_polygon = area
        return self._free_polygon

    @property
    def free_grid(self) -> FreeGrid:
        if self._free_grid is None:
            bounds = self.bounds_m
            self._free_grid = rasterise(self.free_polygon(), bounds, grid_cell_for(bounds, self.cell_m))
        return self._free_grid

    @property
    def inside_grid(self) -> FreeGrid:
        """The enclosed area (walls' faces minus solids, no clearance band) on the same grid."""
        if self._inside_grid is None:
            if self._given_grid is not None:
                self._inside_grid = self._given_grid
            else:
                bounds = self.bounds_m
                self._inside_grid = rasterise(self.enclosed(), bounds, grid_cell_for(bounds, self.cell_m))
        return self._inside_grid

    def is_free(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) metres -> (n,) bool."""
        return self.free_grid.is_free(xy)

    def sample_free(self, rng: Any, n: int) -> np.ndarray:
        """(n, 2) points uniform over the free space (R250 uniforms)."""
        return self.free_grid.sample(rng, n)

    # --- updates ------------------------------------------------------------------------------
    def with_updates(self, ops: Sequence[Mapping[str, Any]]) -> "PolygonMap":
        """A new map with update ops applied in order.

        An op is {"op": "add", "id": str, "points_m": (k, 2), "closed": bool} (a closed added polygon is
        solid) or {"op": "remove", "id": str} (any wall, from the file or added). Raises ValueError for
        a malformed op or an unknown id.
        """
        walls = {w.id: w for w in self.walls}
        order = [w.id for w in self.walls]
        for i, op in enumerate(ops):
            kind = op.get("op") if isinstance(op, Mapping) else None
            wall_id = op.get("id") if isinstance(op, Mapping) else None
            if not isinstance(wall_id, str):
                raise ValueError(f"map update {i}: 'id' must be a string")
            if kind == "add":
                pts = np.asarray(op.get("points_m"), dtype=np.float64)
                closed = bool(op.get("closed", True))
                if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < (3 if closed else 2) \
                        or not np.all(np.isfinite(pts)):
                    raise ValueError(f"map update {i}: points_m must be a finite (k, 2) array "
                                     f"with k >= {3 if closed else 2}")
                if wall_id not in walls:
                    order.append(wall_id)
                walls[wall_id] = Wall(wall_id, pts, closed=closed, solid=closed)
            elif kind == "remove":
                if wall_id not in walls:
                    raise ValueError(f"map update {i}: no wall with id {wall_id!r} to remove")
                del walls[wall_id]
                order.remove(wall_id)
            else:
                raise ValueError(f"map update {i}: 'op' must be 'add' or 'remove', got {kind!r}")
        return PolygonMap([walls[k] for k in order], self.clearance_m, self.cell_m,
                          free_grid=self._given_grid, source=self.source)

"""The matrix layer: an occupancy grid generated from the polygonal map, with a cell size and an inflation."""
from __future__ import annotations

from typing import Sequence

import numpy as np
import shapely
from shapely.ops import unary_union
from shapely.geometry import Polygon

from maps.polygon_map import PolygonMap, Wall


def _near_segments(segments_m: np.ndarray, xs: np.ndarray, ys: np.ndarray, inflation_m: float) -> np.ndarray:
    """(len(xs), len(ys)) bool: the cell centre (xs[i], ys[j]) lies within inflation_m (<=) of a segment.

    Exact point-to-segment distances, only + - * / and comparisons (no sqrt: squared distances are
    compared), each segment over the cells of its bounding box grown by the inflation.
    """
    out = np.zeros((xs.size, ys.size), dtype=bool)
    r2 = inflation_m * inflation_m
    for x0, y0, x1, y1 in segments_m:
        i0 = int(np.searchsorted(xs, min(x0, x1) - inflation_m, side="left"))
        i1 = int(np.searchsorted(xs, max(x0, x1) + inflation_m, side="right"))
        j0 = int(np.searchsorted(ys, min(y0, y1) - inflation_m, side="left"))
        j1 = int(np.searchsorted(ys, max(y0, y1) + inflation_m, side="right"))
        if i0 >= i1 or j0 >= j1:
            continue
        px = xs[i0:i1, None] - x0
        py = ys[None, j0:j1] - y0
        dx, dy = x1 - x0, y1 - y0
        length2 = dx * dx + dy * dy
        if length2 > 0:
            t = np.clip((px * dx + py * dy) / length2, 0.0, 1.0)
        else:
            t = np.zeros((i1 - i0, j1 - j0))
        ex, ey = px - t * dx, py - t * dy
        out[i0:i1, j0:j1] |= ex * ex + ey * ey <= r2
    return out


def _solids(walls: Sequence[Wall]):
    polys = [Polygon(w.points_m) for w in walls if w.closed and w.solid]
    return unary_union(polys) if polys else Polygon()


class OccupancyGrid:
    """Cells of cell_m over the map's bounds; cell (ix, iy) has its centre at origin + (ix + 1/2, iy + 1/2) cell_m.

    occupied (nx, ny) bool: the centre lies outside the enclosed area, inside a solid, or within
    inflation_m (<=) of any wall or object outline. outside (nx, ny) bool: the centre is off the map
    (neither in the enclosed area nor in a solid).
    """

    def __init__(self, origin_m: tuple[float, float], cell_m: float, inflation_m: float,
                 occupied: np.ndarray, outside: np.ndarray):
        self.origin_m = (float(origin_m[0]), float(origin_m[1]))
        self.cell_m = float(cell_m)
        self.inflation_m = float(inflation_m)
        self.occupied = occupied
        self.outside = outside

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(nx,) and (ny,) cell-centre coordinates in metres."""
        nx, ny = self.shape
        return (self.origin_m[0] + (np.arange(nx) + 0.5) * self.cell_m,
                self.origin_m[1] + (np.arange(ny) + 0.5) * self.cell_m)

    def cell_of(self, xy: Sequence[float]) -> tuple[int, int] | None:
        """The (ix, iy) cell holding the point (metres), None off the grid."""
        ix = int(np.floor((float(xy[0]) - self.origin_m[0]) / self.cell_m))
        iy = int(np.floor((float(xy[1]) - self.origin_m[1]) / self.cell_m))
        nx, ny = self.shape
        return (ix, iy) if 0 <= ix < nx and 0 <= iy < ny else None

    def centre_of(self, cells: np.ndarray) -> np.ndarray:
        """(k, 2) integer cells -> (k, 2) float64 centres in metres."""
        cells = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
        return np.stack([self.origin_m[0] + (cells[:, 0] + 0.5) * self.cell_m,
                         self.origin_m[1] + (cells[:, 1] + 0.5) * self.cell_m], axis=1)

    # --- generation ---------------------------------------------------------------------------
    @classmethod
    def from_map(cls, plan: PolygonMap, cell_m: float, inflation_m: float) -> "OccupancyGrid":
        """The grid of a polygonal map over its bounds (plan.bounds_m)."""
        x0, y0, x1, y1 = plan.bounds_m
        nx = max(1, int(np.ceil((x1 - x0) / cell_m)))
        ny = max(1, int(np.ceil((y1 - y0) / cell_m)))
        grid = cls((x0, y0), cell_m, inflation_m, np.ones((nx, ny), dtype=bool), np.ones((nx, ny), dtype=bool))
        grid._fill(plan, slice(0, nx), slice(0, ny))
        return grid

    def _fill(self, plan: PolygonMap, sx: slice, sy: slice) -> None:
        """Recompute the cells [sx, sy] from the map."""
        xs, ys = self.centres()
        xs, ys = xs[sx], ys[sy]
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        area, solids = plan.enclosed(), _solids(plan.walls)
        shapely.prepare(area)
        inside = shapely.contains_xy(area, gx.ravel(), gy.ravel()).reshape(gx.shape)
        in_solid = np.zeros_like(inside)
        if not solids.is_empty:
            shapely.prepare(solids)
            in_solid = shapely.intersects_xy(solids, gx.ravel(), gy.ravel()).reshape(gx.shape)
        near = _near_segments(plan.segments_m, xs, ys, self.inflation_m)
        self.outside[sx, sy] = ~inside & ~in_solid
        self.occupied[sx, sy] = ~inside | near

    def updated(self, old: PolygonMap, new: PolygonMap) -> tuple["OccupancyGrid", int]:
        """The grid of `new`, a map derived from `old` by updates; returns it and the number of cells
        recomputed. When only closed solids changed (added, removed or replaced: the usual map
        update), only the cells within the inflation of their bounding boxes are recomputed; any other
        change (an open wall, a changed outline of the plan) regenerates the whole grid."""
        before = {w.id: w for w in old.walls}
        after = {w.id: w for w in new.walls}
        changed = [before[k] for k in before if k not in after or not _same(before[k], after[k])]
        changed += [after[k] for k in after if k not in before or not _same(before[k], after[k])]
        nx, ny = self.shape
        if new.bounds_m != old.bounds_m or any(not (w.closed and w.solid) for w in changed):
            return OccupancyGrid.from_map(new, self.cell_m, self.inflation_m), nx * ny
        grid = OccupancyGrid(self.origin_m, self.cell_m, self.inflation_m, self.occupied.copy(), self.outside.copy())
        xs, ys = self.centres()
        count = 0
        for wall in changed:
            pts = np.asarray(wall.points_m)
            r = self.inflation_m + self.cell_m
            sx = slice(int(np.searchsorted(xs, pts[:, 0].min() - r)), int(np.searchsorted(xs, pts[:, 0].max() + r)))
            sy = slice(int(np.searchsorted(ys, pts[:, 1].min() - r)), int(np.searchsorted(ys, pts[:, 1].max() + r)))
            grid._fill(new, sx, sy)
            count += (sx.stop - sx.start) * (sy.stop - sy.start)
        return grid, count


def _same(a: Wall, b: Wall) -> bool:
    return a.closed == b.closed and a.solid == b.solid and np.array_equal(a.points_m, b.points_m)

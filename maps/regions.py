"""Functional regions (rooms, doors, furniture) as closed polygons with ids, and point membership."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon

from maps.polygon_map import FreeGrid


@dataclass(frozen=True)
class Region:
    """One region: integer id and its outline (k, 2) in metres (closed ring, first point not repeated)."""

    id: int
    points_m: np.ndarray

    @property
    def polygon(self) -> Polygon:
        return Polygon(self.points_m)


class Regions:
    """The regions of a map, in file order."""

    def __init__(self, regions: tuple[Region, ...]):
        self.regions = tuple(regions)
        self.ids = tuple(r.id for r in self.regions)
        self._polygons = [r.polygon for r in self.regions]
        for p in self._polygons:
            shapely.prepare(p)
        self._boxes = [tuple(float(v) for v in (*r.points_m.min(axis=0), *r.points_m.max(axis=0)))
                       for r in self.regions]            # (x_min, y_min, x_max, y_max) m

    def __len__(self) -> int:
        return len(self.regions)

    def region(self, region_id: int) -> Region:
        for r in self.regions:
            if r.id == region_id:
                return r
        raise KeyError(region_id)

    def membership(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) metres -> (n, len(self)) bool: point inside each region (boundary counts as inside)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        out = np.zeros((xy.shape[0], len(self.regions)), dtype=bool)
        for j, poly in enumerate(self._polygons):
            out[:, j] = shapely.intersects_xy(poly, xy[:, 0], xy[:, 1])
        return out

    def holding(self, x_m: float, y_m: float) -> list[int]:
        """The ids (file order) of the regions holding one point (boundary counts as inside), as
        `membership` gives them; only the regions whose bounding box holds the point are tested."""
        return [r.id for r, poly, (x0, y0, x1, y1) in zip(self.regions, self._polygons, self._boxes)
                if x0 <= x_m <= x1 and y0 <= y_m <= y1 and shapely.intersects_xy(poly, x_m, y_m)]

    def region_of(self, xy: np.ndarray) -> np.ndarray:
        """(n, 2) metres -> (n,) int64: id of the first region (file order) holding each point, -1 for none."""
        member = self.membership(xy)
        ids = np.asarray(self.ids + (-1,), dtype=np.int64)
        first = np.where(member.any(axis=1), member.argmax(axis=1), len(self.regions))
        return ids[first]

    def cells_within(self, region_id: int, grid: FreeGrid) -> np.ndarray:
        """Flat (nx*ny,) bool mask of the grid cells whose centre lies in the region."""
        xs, ys = grid.centres()
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        poly = self.region(region_id).polygon
        return shapely.intersects_xy(poly, gx.ravel(), gy.ravel())


class RegionRaster:
    """The regions on a grid of cell centres xs (nx,), ys (ny,): each region's cells as a bounding-box slice
    and a boolean mask of that box (a centre on the outline counts as inside)."""

    def __init__(self, regions: Regions, xs: np.ndarray, ys: np.ndarray):
        self.ids = regions.ids
        self.shape = (xs.size, ys.size)
        self._boxes: dict[int, tuple[slice, slice, np.ndarray]] = {}
        for region in regions.regions:
            pts = region.points_m
            sx = slice(int(np.searchsorted(xs, pts[:, 0].min())), int(np.searchsorted(xs, pts[:, 0].max(), "right")))
            sy = slice(int(np.searchsorted(ys, pts[:, 1].min())), int(np.searchsorted(ys, pts[:, 1].max(), "right")))
            gx, gy = np.meshgrid(xs[sx], ys[sy], indexing="ij")
            inside = shapely.intersects_xy(region.polygon, gx.ravel(), gy.ravel()).reshape(gx.shape)
            self._boxes[region.id] = (sx, sy, inside)
        self.covered = self.mask(self.ids)

    def mask(self, ids) -> np.ndarray:
        """(nx, ny) bool: the cells of any of the regions `ids`."""
        out = np.zeros(self.shape, dtype=bool)
        for region_id in ids:
            sx, sy, inside = self._boxes[region_id]
            out[sx, sy] |= inside
        return out

    def regions_at(self, ix: int, iy: int) -> tuple[int, ...]:
        """Ids (file order) of the regions holding cell (ix, iy)'s centre."""
        out = []
        for region_id in self.ids:
            sx, sy, inside = self._boxes[region_id]
            if sx.start <= ix < sx.stop and sy.start <= iy < sy.stop and inside[ix - sx.start, iy - sy.start]:
                out.append(region_id)
        return tuple(out)

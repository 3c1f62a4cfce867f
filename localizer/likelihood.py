"""A likelihood field for the map: distance from every grid cell centre to the nearest wall (exact)."""
from __future__ import annotations

import math

import numpy as np

from maps.polygon_map import grid_cell_for


class DistanceField:
    """dist[ix, iy] = distance in metres from the centre of cell (ix, iy) to the nearest segment, capped at cap_m."""

    def __init__(self, segments_m: np.ndarray, bounds_m: tuple, cell_m: float = 0.01, cap_m: float = 1.0):
        self.cell_m = grid_cell_for(bounds_m, cell_m)
        self.origin_m = (float(bounds_m[0]), float(bounds_m[1]))
        self.nx = max(1, int(math.ceil((bounds_m[2] - bounds_m[0]) / self.cell_m)))
        self.ny = max(1, int(math.ceil((bounds_m[3] - bounds_m[1]) / self.cell_m)))
        self.cap_m = float(cap_m)
        xs = self.origin_m[0] + (np.arange(self.nx) + 0.5) * self.cell_m
        ys = self.origin_m[1] + (np.arange(self.ny) + 0.5) * self.cell_m
        d2 = np.full((self.nx, self.ny), self.cap_m * self.cap_m)
        for ax, ay, bx, by in np.asarray(segments_m, dtype=np.float64):
            i0 = max(0, int(math.floor((min(ax, bx) - self.cap_m - self.origin_m[0]) / self.cell_m)))
            i1 = min(self.nx, int(math.ceil((max(ax, bx) + self.cap_m - self.origin_m[0]) / self.cell_m)) + 1)
            j0 = max(0, int(math.floor((min(ay, by) - self.cap_m - self.origin_m[1]) / self.cell_m)))
            j1 = min(self.ny, int(math.ceil((max(ay, by) + self.cap_m - self.origin_m[1]) / self.cell_m)) + 1)
            if i0 >= i1 or j0 >= j1:
                continue
            ex, ey = bx - ax, by - ay
            length2 = ex * ex + ey * ey
            px, py = xs[i0:i1, None] - ax, ys[None, j0:j1] - ay
            t = np.clip((px * ex + py * ey) / length2, 0.0, 1.0) if length2 > 0 else np.zeros((1, 1))
            dx, dy = px - t * ex, py - t * ey
            view = d2[i0:i1, j0:j1]
            np.minimum(view, dx * dx + dy * dy, out=view)
        self.dist = np.sqrt(d2)
        self._flat = self.dist.reshape(-1)

    @property
    def memory_bytes(self) -> int:
        return int(self.dist.nbytes)

    def lookup(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Points (any shape) -> distance to the nearest wall in metres; cap_m off the grid."""
        ix = np.floor((x - self.origin_m[0]) / self.cell_m).astype(np.int64)
        iy = np.floor((y - self.origin_m[1]) / self.cell_m).astype(np.int64)
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        index = np.where(inside, ix, 0) * self.ny + np.where(inside, iy, 0)
        return np.where(inside, self._flat[index], self.cap_m)

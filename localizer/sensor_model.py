"""Simulated range sensors on the polygonal map for many particles: exact ray–segment cast and a range table.

A sensor reading is the shortest of its rays (at the centres of n equal parts of the aperture), clipped to
[min_m, max_m]; max_m when no wall is hit. Only + - * / floor on float64 and bus.detmath's sin and cos: the
same bits on every CPU.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bus import detmath

TWO_PI = 2.0 * math.pi
MM_PER_M = 1000.0


@dataclass(frozen=True)
class SensorLayout:
    """Range sensors on the robot, arrays of shape (S,): pose on the robot (x_m, y_m, yaw_rad), aperture_rad,
    n_rays, min_m, max_m, error (relative standard error of a reading), error_m (absolute standard error;
    None: 0). A reading's standard error is error * d + error_m."""

    x_m: np.ndarray
    y_m: np.ndarray
    yaw_rad: np.ndarray
    aperture_rad: np.ndarray
    n_rays: np.ndarray
    min_m: np.ndarray
    max_m: np.ndarray
    error: np.ndarray
    error_m: np.ndarray | None = None

    @property
    def abs_error_m(self) -> np.ndarray:
        """(S,) absolute standard error of each sensor's readings in metres."""
        return np.zeros(self.n_sensors) if self.error_m is None else np.asarray(self.error_m, dtype=np.float64)

    @property
    def span2_m2(self) -> np.ndarray:
        """(S,) squared span (max_m - min_m) ** 2 of each sensor: W_max's terms in the thesis's similarity."""
        return (self.max_m - self.min_m) ** 2

    @property
    def n_sensors(self) -> int:
        return int(self.x_m.shape[0])

    @property
    def ray_sensor(self) -> np.ndarray:
        """(R,) int64: the sensor of each ray; rays of one sensor are contiguous."""
        return np.repeat(np.arange(self.n_sensors), self.n_rays.astype(np.int64))

    @property
    def ray_offset_rad(self) -> np.ndarray:
        """(R,) each ray's direction relative to the robot heading: sensor yaw + its place in the aperture."""
        out = []
        for s in range(self.n_sensors):
            n = int(self.n_rays[s])
            frac = (np.arange(n) + 0.5) / n - 0.5     # the centres of n equal parts of the cone
            out.append(self.yaw_rad[s] + frac * self.aperture_rad[s])
        return np.concatenate(out)

    @property
    def ray_starts(self) -> np.ndarray:
        """(S,) index of each sensor's first ray (for np.minimum.reduceat)."""
        counts = self.n_rays.astype(np.int64)
        return np.concatenate([[0], np.cumsum(counts)[:-1]])

    @staticmethod
    def ring(n: int = 16, radius_m: float = 0.0, aperture_rad: float = math.radians(30), n_rays: int = 5,
             min_m: float = 0.01, max_m: float = 1.0, error: float = 0.05) -> "SensorLayout":
        """n sensors evenly around the robot (the thesis's ring: 16 sonars every 22.5°)."""
        yaw = np.arange(n) * (TWO_PI / n)
        return SensorLayout(radius_m * detmath.cos(yaw), radius_m * detmath.sin(yaw), yaw, np.full(n, aperture_rad),
                            np.full(n, n_rays, dtype=np.int64), np.full(n, min_m), np.full(n, max_m),
                            np.full(n, error))


def thesis_similarity(readings_m: np.ndarray, simulated_m: np.ndarray, span2_m2: np.ndarray) -> np.ndarray:
    """The thesis's similarity 1 − W / W_max (localizer.mcl) of readings (S,) or (N, S) (NaN: unusable) to (N, S)
    predictions, on every usable sensor, with span2_m2 (S,) (SensorLayout.span2_m2) -> (N,) in [0, 1] (0 when no
    sensor is usable)."""
    usable = np.isfinite(readings_m)
    diff = np.where(usable, readings_m - simulated_m, 0.0)
    w_max = np.sqrt(np.where(usable, span2_m2, 0.0).sum(axis=-1))
    w = np.sqrt((diff * diff).sum(axis=1))
    return np.where(w_max > 0, np.clip(1.0 - w / np.where(w_max > 0, w_max, 1.0), 0.0, 1.0), 0.0)


def sensor_origins(poses: np.ndarray, layout: SensorLayout) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) poses (x_m, y_m, theta_rad) -> sensor origins x, y of shape (N, S) in metres."""
    s, c = detmath.sincos(poses[:, 2])
    s, c = s[:, None], c[:, None]
    ox = poses[:, 0:1] + c * layout.x_m[None, :] - s * layout.y_m[None, :]
    oy = poses[:, 1:2] + s * layout.x_m[None, :] + c * layout.y_m[None, :]
    return ox, oy


def sensor_origins_by_sensor(poses: np.ndarray, layout: SensorLayout) -> tuple[np.ndarray, np.ndarray]:
    """`sensor_origins` transposed: (N, 3) poses -> sensor origins x, y of shape (S, N) in metres (the same
    numbers, sensor-major, so the passes over them run along the particles)."""
    s, c = detmath.sincos(np.ascontiguousarray(poses[:, 2]))
    lx, ly = layout.x_m[:, None], layout.y_m[:, None]
    ox = np.multiply(c, lx)
    np.add(poses[None, :, 0], ox, out=ox)          # (x + c lx) - s ly, in sensor_origins' order
    ox -= s * ly
    oy = np.multiply(s, lx)
    np.add(poses[None, :, 1], oy, out=oy)          # (y + s lx) + c ly
    oy += c * ly
    return ox, oy


def cast_segments(ox: np.ndarray, oy: np.ndarray, angle_rad: np.ndarray, segments_m: np.ndarray,
                  max_m: float, chunk: int = 1 << 21) -> np.ndarray:
    """Exact ray–segment cast: rays (R,) from (ox, oy) at angle_rad -> (R,) distance to the first wall,
    max_m when none is hit within it. segments_m (M, 4). Works in chunks of `chunk` ray–segment pairs."""
    n = ox.shape[0]
    out = np.full(n, float(max_m))
    if segments_m.shape[0] == 0 or n == 0:
        return out
    ax, ay = segments_m[:, 0][None, :], segments_m[:, 1][None, :]
    ex, ey = (segments_m[:, 2] - segments_m[:, 0])[None, :], (segments_m[:, 3] - segments_m[:, 1])[None, :]
    dys, dxs = detmath.sincos(angle_rad)
    step = max(1, chunk // segments_m.shape[0])
    for a in range(0, n, step):
        b = min(n, a + step)
        dx, dy = dxs[a:b, None], dys[a:b, None]
        wx, wy = ax - ox[a:b, None], ay - oy[a:b, None]
        denom = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wx * ey - wy * ex) / denom
            u = (wx * dy - wy * dx) / denom
        hit = (denom != 0) & (t >= 0) & (u >= 0) & (u <= 1)
        t = np.where(hit, t, np.inf)
        out[a:b] = np.minimum(t.min(axis=1), max_m)
    return out


_FLOAT_MOD_LIMIT_RAD = 1e6   # ray angles below this many radians take RangeTable's float mod


class RangeTable:
    """Precomputed ray lengths over (x, y, theta): table[ix, iy, k] = distance in mm (uint16) from the centre
    of cell (ix, iy) along angle k * 2π / n_theta to the first wall, capped at max_m.

    Built exactly (the distance is linear in the cell centre for a fixed angle and segment), once per map;
    with disk_cache, read from (or kept in) the on-disk cache of localizer.table_cache instead.
    cache_status: "hit" (read from disk), "built" (built and kept) or "off" (built, not kept).
    """

    def __init__(self, segments_m: np.ndarray, bounds_m: tuple[float, float, float, float], max_m: float,
                 cell_m: float = 0.01, n_theta: int = 360, disk_cache: bool = False):
        if max_m * MM_PER_M >= 65535:
            raise ValueError(f"max range {max_m} m does not fit the uint16 millimetre table (< 65.5 m)")
        self.cell_m, self.n_theta, self.max_m = float(cell_m), int(n_theta), float(max_m)
        self.origin_m = (float(bounds_m[0]), float(bounds_m[1]))
        self.nx = max(1, int(math.ceil((bounds_m[2] - bounds_m[0]) / cell_m)))
        self.ny = max(1, int(math.ceil((bounds_m[3] - bounds_m[1]) / cell_m)))
        segments = np.asarray(segments_m, dtype=np.float64)
        if disk_cache:
            from localizer.table_cache import load_or_build
            self.table, self.cache_status = load_or_build(
                segments, bounds_m, self.max_m, self.cell_m, self.n_theta, (self.nx, self.ny, self.n_theta),
                lambda: self._build(segments), RangeTable._build)
        else:
            self.table, self.cache_status = self._build(segments), "off"
        self._flat = self.table.reshape(-1)

    @property
    def memory_bytes(self) -> int:
        return int(self.table.nbytes)

    def _build(self, segments: np.ndarray) -> np.ndarray:
        xs = self.origin_m[0] + (np.arange(self.nx) + 0.5) * self.cell_m
        ys = self.origin_m[1] + (np.arange(self.ny) + 0.5) * self.cell_m
        cap = self.max_m
        table = np.empty((self.nx, self.ny, self.n_theta), dtype=np.uint16)
        plane = np.empty((self.nx, self.ny))
        for k in range(self.n_theta):
            angle = k * TWO_PI / self.n_theta
            dy, dx = detmath.sincos(angle)
            plane.fill(cap)
            for ax, ay, bx, by in segments:
                ex, ey = bx - ax, by - ay
                denom = dx * ey - dy * ex
                if denom == 0.0:
                    continue
                # cells whose ray can reach the segment within max range: bbox of segment swept back along -d
                lo_x = min(ax, bx, ax - cap * dx, bx - cap * dx)
                hi_x = max(ax, bx, ax - cap * dx, bx - cap * dx)
                lo_y = min(ay, by, ay - cap * dy, by - cap * dy)
                hi_y = max(ay, by, ay - cap * dy, by - cap * dy)
                i0 = max(0, int(math.floor((lo_x - self.origin_m[0]) / self.cell_m)))
                i1 = min(self.nx, int(math.ceil((hi_x - self.origin_m[0]) / self.cell_m)) + 1)
                j0 = max(0, int(math.floor((lo_y - self.origin_m[1]) / self.cell_m)))
                j1 = min(self.ny, int(math.ceil((hi_y - self.origin_m[1]) / self.cell_m)) + 1)
                if i0 >= i1 or j0 >= j1:
                    continue
                px, py = xs[i0:i1, None], ys[None, j0:j1]
                wx, wy = ax - px, ay - py
                t = (wx * ey - wy * ex) / denom
                u = (wx * dy - wy * dx) / denom
                hit = (t >= 0) & (u >= 0) & (u <= 1)
                view = plane[i0:i1, j0:j1]
                np.minimum(view, np.where(hit, t, cap), out=view)
            table[:, :, k] = np.floor(plane * MM_PER_M + 0.5).astype(np.uint16)
        return table

    def lookup(self, ox: np.ndarray, oy: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
        """Rays from (ox, oy) at angle_rad (same shape) -> distances in metres; 0 for origins off the table."""
        ix = np.floor((ox - self.origin_m[0]) / self.cell_m).astype(np.int64)
        iy = np.floor((oy - self.origin_m[1]) / self.cell_m).astype(np.int64)
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        k = np.floor(angle_rad * (self.n_theta / TWO_PI) + 0.5).astype(np.int64) % self.n_theta
        index = (np.where(inside, ix, 0) * self.ny + np.where(inside, iy, 0)) * self.n_theta + k
        return np.where(inside, self._flat[index] / MM_PER_M, 0.0)

    def lookup_sensors(self, ox: np.ndarray, oy: np.ndarray, ray_sensor: np.ndarray, angle_rad: np.ndarray,
                       scratch: "Scratch") -> np.ndarray:
        """Sensor origins (N, S), the (R,) sensor of each ray and ray angles (N, R) -> (N, R) distances in
        metres, the bits of `lookup` on the rays' origins: the cell is found once per sensor, not per ray.
        The result lives in `scratch` (overwritten by the next call)."""
        ix = np.floor((ox - self.origin_m[0]) / self.cell_m).astype(np.int64)
        iy = np.floor((oy - self.origin_m[1]) / self.cell_m).astype(np.int64)
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        everywhere = bool(inside.all())
        if not everywhere:
            ix, iy = np.where(inside, ix, 0), np.where(inside, iy, 0)
        cell = (ix * self.ny + iy) * self.n_theta
        shape = angle_rad.shape
        k_float, index = scratch.get("k_float", shape, np.float64), scratch.get("index", shape, np.int64)
        np.multiply(angle_rad, self.n_theta / TWO_PI, out=k_float)
        np.add(k_float, 0.5, out=k_float)
        np.floor(k_float, out=k_float)
        if k_float.size and np.maximum.reduce(np.abs(angle_rad), axis=None) < _FLOAT_MOD_LIMIT_RAD:
            self._mod_float(k_float, scratch.get("turns", shape, np.float64))
            index[...] = k_float
        else:
            index[...] = k_float
            np.remainder(index, self.n_theta, out=index)
        np.add(index, cell[:, ray_sensor], out=index)
        mm, out = scratch.get("mm", shape, np.uint16), scratch.get("distance_m", shape, np.float64)
        np.take(self._flat, index, out=mm)
        np.divide(mm, MM_PER_M, out=out)
        if not everywhere:
            np.copyto(out, 0.0, where=~inside[:, ray_sensor])
        return out


    def _mod_float(self, k_float: np.ndarray, turns: np.ndarray) -> None:
        """k_float (integer-valued) -> k mod n_theta in place, in float64 (faster than an int64 remainder):
        floor(k / n) is exact while |k| is far below 2**52 / n, which _FLOAT_MOD_LIMIT_RAD keeps it."""
        np.divide(k_float, self.n_theta, out=turns)
        np.floor(turns, out=turns)
        np.multiply(turns, self.n_theta, out=turns)
        np.subtract(k_float, turns, out=k_float)

    def shortest_sensors(self, ox: np.ndarray, oy: np.ndarray, theta_rad: np.ndarray, offset_rad: np.ndarray,
                         scratch: "Scratch") -> np.ndarray:
        """Sensor origins (S, N) (sensor-major), headings (N,) and every sensor's ray offsets (S, K) -> (N, S)
        the shortest ray of each sensor in metres (0 for origins off the table): the bits of `lookup_sensors`
        at the angles theta + offset followed by the minimum over each sensor's rays (the millimetres'
        minimum is taken before the division, which is monotonic, so it is the same number). The work
        arrays are (S, K, N), particles innermost, so every pass runs over contiguous memory. A new array."""
        ix = np.floor((ox - self.origin_m[0]) / self.cell_m).astype(np.int64)
        iy = np.floor((oy - self.origin_m[1]) / self.cell_m).astype(np.int64)
        everywhere = bool(ix.size == 0 or (np.minimum.reduce(ix, axis=None) >= 0 and np.maximum.reduce(ix, axis=None) < self.nx
                                           and np.minimum.reduce(iy, axis=None) >= 0 and np.maximum.reduce(iy, axis=None) < self.ny))
        if not everywhere:
            inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
            ix, iy = np.where(inside, ix, 0), np.where(inside, iy, 0)
        cell = ix * self.ny
        cell += iy
        cell *= self.n_theta
        (s, k), n = offset_rad.shape, theta_rad.shape[0]
        shape = (s, k, n)
        k_float, turns = scratch.get("k_float", shape, np.float64), scratch.get("turns", shape, np.float64)
        index = scratch.get("index", shape, np.int64)
        np.add(offset_rad[:, :, None], theta_rad[None, None, :], out=k_float)   # the ray angles theta + offset
        np.multiply(k_float, self.n_theta / TWO_PI, out=k_float)
        np.add(k_float, 0.5, out=k_float)
        np.floor(k_float, out=k_float)
        if n and np.maximum.reduce(np.abs(theta_rad)) + np.abs(offset_rad).max() < _FLOAT_MOD_LIMIT_RAD:
            self._mod_float(k_float, turns)
            index[...] = k_float
        else:
            index[...] = k_float
            np.remainder(index, self.n_theta, out=index)
        np.add(index, cell[:, None, :], out=index)
        mm = scratch.get("mm", shape, np.uint16)
        np.take(self._flat, index, out=mm)
        shortest = np.minimum(mm[:, 0], mm[:, 1]) if k > 1 else mm[:, 0].copy()
        for j in range(2, k):
            np.minimum(shortest, mm[:, j], out=shortest)
        out = np.empty((n, s))
        np.divide(shortest.T, MM_PER_M, out=out)
        if not everywhere:
            np.copyto(out, 0.0, where=~inside.T)
        return out


class Scratch:
    """Work arrays kept between calls, one per name, reallocated only when the shape or dtype changes."""

    def __init__(self) -> None:
        self._arrays: dict[str, np.ndarray] = {}

    def get(self, name: str, shape: tuple, dtype) -> np.ndarray:
        array = self._arrays.get(name)
        if array is None or array.shape != shape or array.dtype != dtype:
            array = self._arrays[name] = np.empty(shape, dtype=dtype)
        return array


_TABLE_CACHE: dict[tuple, RangeTable] = {}


def cached_table(segments_m: np.ndarray, bounds_m: tuple, max_m: float, cell_m: float, n_theta: int) -> RangeTable:
    """A RangeTable shared by every model on the same geometry and resolution in this process, read from
    the disk cache when an earlier run kept it (localizer.table_cache)."""
    import hashlib
    key = (hashlib.sha256(np.ascontiguousarray(segments_m).tobytes()).hexdigest(), tuple(bounds_m),
           float(max_m), float(cell_m), int(n_theta))
    table = _TABLE_CACHE.get(key)
    if table is None:
        table = _TABLE_CACHE[key] = RangeTable(segments_m, bounds_m, max_m, cell_m, n_theta, disk_cache=True)
    return table


class SensorModel:
    """Simulates the layout's sensors for many poses on a map's segments.

    method "table": a RangeTable of the base segments (plus an exact cast against `extra_segments_m`, the
    walls added at run time); method "exact": the plain vectorised ray–segment cast.
    """

    def __init__(self, segments_m: np.ndarray, bounds_m: tuple, layout: SensorLayout, method: str = "table",
                 cell_m: float = 0.01, n_theta: int = 360, extra_segments_m: np.ndarray | None = None):
        if method not in ("table", "exact"):
            raise ValueError(f"sensor model method {method!r}: use 'table' or 'exact'")
        self.layout, self.method = layout, method
        self.segments_m = np.ascontiguousarray(segments_m, dtype=np.float64)
        self.extra_segments_m = np.zeros((0, 4)) if extra_segments_m is None else np.asarray(extra_segments_m)
        self.max_m = float(layout.max_m.max())
        self._ray_sensor = layout.ray_sensor
        self._ray_offset = layout.ray_offset_rad
        self._starts = layout.ray_starts
        self._ray_max = layout.max_m[self._ray_sensor]
        self.table = cached_table(self.segments_m, bounds_m, self.max_m, cell_m, n_theta) if method == "table" else None
        self._scratch = Scratch()
        counts = np.unique(layout.n_rays)
        self._rays_each = int(counts[0]) if counts.shape[0] == 1 else None  # every sensor's ray count, if equal

    @property
    def memory_bytes(self) -> int:
        return 0 if self.table is None else self.table.memory_bytes

    @property
    def n_rays(self) -> int:
        return int(self._ray_sensor.shape[0])

    def rays(self, poses: np.ndarray, spread: np.ndarray | None = None) -> np.ndarray:
        """(N, 3) poses -> (N, R) ray lengths in metres (capped at each sensor's max range). spread (N, R) in
        [0, 1), when given, places every ray at random in its sensor's cone instead of at its part's centre."""
        return self._ray_lengths(poses, spread).copy()

    def _ray_lengths(self, poses: np.ndarray, spread: np.ndarray | None = None) -> np.ndarray:
        """`rays` in a work array of this model (overwritten by the next call)."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        ox, oy = sensor_origins(poses, self.layout)
        rs = self._ray_sensor
        if spread is None:
            angle = poses[:, 2:3] + self._ray_offset[None, :]
        else:
            lay = self.layout
            angle = poses[:, 2:3] + lay.yaw_rad[rs][None, :] + (spread - 0.5) * lay.aperture_rad[rs][None, :]
        if self.table is not None:
            out = self.table.lookup_sensors(ox, oy, rs, angle, self._scratch)
        else:
            rx, ry = ox[:, rs], oy[:, rs]
            out = cast_segments(rx.ravel(), ry.ravel(), angle.ravel(), self.segments_m, self.max_m).reshape(rx.shape)
        if self.extra_segments_m.shape[0]:
            rx, ry = ox[:, rs], oy[:, rs]
            extra = cast_segments(rx.ravel(), ry.ravel(), angle.ravel(), self.extra_segments_m, self.max_m)
            np.minimum(out, extra.reshape(rx.shape), out=out)
        return np.minimum(out, self._ray_max[None, :], out=out)

    def _table_shortest(self, poses: np.ndarray) -> np.ndarray:
        """`_shortest(_ray_lengths(poses))` for a table model with equal ray counts and no extra walls, the
        minimum over each sensor's rays taken on the table's millimetres (the same numbers). A new array."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        ox, oy = sensor_origins_by_sensor(poses, self.layout)
        offsets = self._ray_offset.reshape(self.layout.n_sensors, self._rays_each)
        out = self.table.shortest_sensors(ox, oy, np.ascontiguousarray(poses[:, 2]), offsets, self._scratch)
        return np.minimum(out, self.layout.max_m[None, :], out=out)

    def _shortest(self, rays: np.ndarray) -> np.ndarray:
        """(N, R) ray lengths -> (N, S) the shortest of each sensor's rays (a new array). With equal ray
        counts, a running np.minimum over strided views: the same values as np.minimum.reduceat, faster."""
        k = self._rays_each
        if k is None or k == 1:
            return np.minimum.reduceat(rays, self._starts, axis=1)
        per_sensor = rays.reshape(rays.shape[0], -1, k)
        out = np.minimum(per_sensor[:, :, 0], per_sensor[:, :, 1])
        for j in range(2, k):
            np.minimum(out, per_sensor[:, :, j], out=out)
        return out

    def simulate(self, poses: np.ndarray) -> np.ndarray:
        """(N, 3) poses -> (N, S) simulated readings in metres: min over each sensor's rays, in [min_m, max_m]."""
        if self.table is not None and self._rays_each is not None and not self.extra_segments_m.shape[0]:
            readings = self._table_shortest(poses)
        else:
            readings = self._shortest(self._ray_lengths(poses))
        return np.clip(readings, self.layout.min_m[None, :], self.layout.max_m[None, :], out=readings)

    def sense(self, poses: np.ndarray, rng) -> np.ndarray:
        """(N, 3) poses -> (N, S) readings as the robot's sensors would give them there: each ray at random in
        its cone, the shortest plus Gaussian error (error * d + error_m), clipped; max_m when nothing is hit.
        Draws N * (R + S) numbers from rng (an R250 stream)."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        n, lay = poses.shape[0], self.layout
        spread = np.asarray(rng.uniform_array(n * self.n_rays), dtype=np.float64).reshape(n, self.n_rays)
        shortest = self._shortest(self._ray_lengths(poses, spread))
        normals = np.asarray(rng.normal_array(n * lay.n_sensors, 0.0, 1.0), dtype=np.float64).reshape(n, lay.n_sensors)
        seen = shortest < lay.max_m[None, :]
        noisy = shortest + normals * (lay.error[None, :] * shortest + lay.abs_error_m[None, :])
        return np.where(seen, np.clip(noisy, lay.min_m[None, :], lay.max_m[None, :]), lay.max_m[None, :])

"""Range sensors as the thesis models them (§5.4.2.4): random rays in a cone, shortest hit plus error."""
from __future__ import annotations

import numpy as np

from bus import detmath
from world.kinematics import trig

from scenarios.robot import RangeSensorConfig


class RangeModel:
    """All range sensors of one robot, as arrays: ray layout, range limits and error.

    Per reading, each sensor draws its n_rays directions uniformly at random inside its cone: a planar
    fan (angle uniform in [-a/2, a/2] about the sensor axis, horizontal) — the cone's cut at the sensor
    height, the way the map-based sensor models of the control system see it.
    """

    def __init__(self, sensors: tuple[RangeSensorConfig, ...]):
        self.sensors = sensors
        self.n_sensors = len(sensors)
        self.ray_sensor = np.repeat(np.arange(self.n_sensors), [s.n_rays for s in sensors]).astype(np.int64)
        self.n_rays = int(self.ray_sensor.shape[0])
        pick = lambda attr: np.array([getattr(s, attr) for s in sensors], dtype=np.float64)  # noqa: E731
        self.x_m, self.y_m, self.z_m, self.yaw_rad = pick("x_m"), pick("y_m"), pick("z_m"), pick("yaw_rad")
        self.half_aperture_rad = pick("aperture_rad") / 2
        self.min_range_m, self.max_range_m = pick("min_range_m"), pick("max_range_m")
        self.error_rel, self.error_m = pick("error_rel"), pick("error_m")
        self.starts = np.concatenate([[0], np.cumsum([s.n_rays for s in sensors])]).astype(np.int64)
        i = self.ray_sensor      # each ray's sensor's values, (n_rays,)
        self._ray_x_m, self._ray_y_m, self._ray_z_m = self.x_m[i], self.y_m[i], self.z_m[i]
        self._ray_yaw_rad, self._ray_half_aperture_rad = self.yaw_rad[i], self.half_aperture_rad[i]

    def rays(self, pose: tuple[float, float, float], uniforms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray origins and unit directions (n_rays, 3) in the world for the robot at pose, from n_rays
        uniforms in [0, 1)."""
        x, y, th = pose
        c, s = trig(th)
        ox = x + c * self._ray_x_m - s * self._ray_y_m
        oy = y + s * self._ray_x_m + c * self._ray_y_m
        angle = th + self._ray_yaw_rad + (2.0 * uniforms - 1.0) * self._ray_half_aperture_rad
        origins = np.column_stack([ox, oy, self._ray_z_m])
        sin_a, cos_a = detmath.sincos(angle)
        directions = np.column_stack([cos_a, sin_a, np.zeros(self.n_rays)])
        return origins, directions

    def readings(self, distances: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Per-sensor readings (n_sensors,) m from ray hit distances (n_rays,) (inf = no hit) and
        n_sensors standard normals: the shortest hit plus Gaussian error of std error_rel * d + error_m,
        clipped to [min_range_m, max_range_m]; no hit within max_range_m reads max_range_m."""
        if self.n_sensors == 0:
            return np.zeros(0)
        shortest = np.minimum.reduceat(distances, self.starts[:-1]) if self.n_rays else np.full(self.n_sensors, np.inf)
        seen = shortest <= self.max_range_m
        d = np.where(seen, shortest, self.max_range_m)
        noisy = d + normals * (self.error_rel * d + self.error_m)
        return np.where(seen, np.clip(noisy, self.min_range_m, self.max_range_m), self.max_range_m)

"""A small stand-in world for exercising the filters without the world role: a robot driven along
waypoints on a segment map, noisy encoders and sonar readings from the exact ray cast."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bus.r250 import R250
from localizer.motion import wrap
from localizer.sensor_model import SensorLayout, cast_segments, sensor_origins


@dataclass
class SyntheticRobot:
    """Ackermann robot (pose = rear-axle midpoint) following `waypoints_m` (K, 2) at speed_mps on segments_m.

    Each `tick()` moves the robot over dt_s and returns (encoders dict, (S,) readings in metres), with
    relative errors: actuator 1 %, encoders 10 %, sonar per the layout (Gaussian, relative std).
    """

    segments_m: np.ndarray
    layout: SensorLayout
    waypoints_m: np.ndarray
    pose: np.ndarray
    seed: int = 1
    speed_mps: float = 0.04
    wheelbase_m: float = 0.06
    max_steer_rad: float = math.radians(30)
    dt_s: float = 0.05
    encoder_error: float = 0.10
    actuator_error: float = 0.01
    loop: bool = True

    def __post_init__(self):
        self.rng = R250(self.seed)
        self.pose = np.asarray(self.pose, dtype=np.float64).copy()
        self.target = 0

    def steer(self) -> float:
        tx, ty = self.waypoints_m[self.target]
        if math.hypot(tx - self.pose[0], ty - self.pose[1]) < 0.08:
            self.target = (self.target + 1) % len(self.waypoints_m) if self.loop else \
                min(self.target + 1, len(self.waypoints_m) - 1)
            tx, ty = self.waypoints_m[self.target]
        bearing = math.atan2(ty - self.pose[1], tx - self.pose[0]) - self.pose[2]
        bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
        return max(-self.max_steer_rad, min(self.max_steer_rad, 2.0 * bearing))

    def tick(self) -> tuple[dict, np.ndarray]:
        steer = self.steer()
        n = self.rng.normal_array(4, 0.0, 1.0)
        d = self.speed_mps * self.dt_s * (1 + self.actuator_error * n[0])
        s = steer * (1 + self.actuator_error * n[1])
        dtheta = d * math.tan(s) / self.wheelbase_m
        mid = self.pose[2] + dtheta / 2
        self.pose = np.array([self.pose[0] + d * math.cos(mid), self.pose[1] + d * math.sin(mid),
                              float(wrap(np.array([self.pose[2] + dtheta]))[0])])
        encoders = {"speed_mps": d / self.dt_s * (1 + self.encoder_error * n[2]),
                    "steer_rad": s * (1 + self.encoder_error * n[3])}
        return encoders, self.ranges()

    def ranges(self) -> np.ndarray:
        """(S,) sonar readings at the current pose: min over random rays in each cone, plus relative noise."""
        lay = self.layout
        ox, oy = sensor_origins(self.pose[None, :], lay)
        rs = lay.ray_sensor
        spread = (np.asarray(self.rng.uniform_array(rs.size)) - 0.5) * lay.aperture_rad[rs]
        angle = self.pose[2] + lay.yaw_rad[rs] + spread
        rays = cast_segments(ox[0, rs], oy[0, rs], angle, self.segments_m, float(lay.max_m.max()))
        exact = np.minimum.reduceat(rays, lay.ray_starts)
        noisy = exact * (1 + lay.error * np.asarray(self.rng.normal_array(lay.n_sensors, 0.0, 1.0)))
        hit = exact < lay.max_m
        return np.where(hit, np.clip(noisy, lay.min_m, lay.max_m), lay.max_m)

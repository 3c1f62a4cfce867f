"""The vital layer's five behaviours (thesis §6.2.4.1): Stop, Wander, AvoidObstacles, GoToTarget, Reverse.

Pure code: sensor readings, poses and the R250 stream in, direction vectors and reverse commands out.
Every vector is in the robot frame (x forward, y left) and is either a unit vector or zero; the
arbiter (layers.arbiter) fuses them and turns the result into an actuator command.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bus import detmath
from bus.r250 import R250

Vector = tuple[float, float]
ZERO: Vector = (0.0, 0.0)


def unit(x: float, y: float) -> Vector:
    """(x, y) scaled to length 1; the zero vector stays zero."""
    norm = math.sqrt(x * x + y * y)
    return ZERO if norm == 0.0 else (x / norm, y / norm)


def angle_of(v: Vector) -> float:
    """The direction of v in radians, (-pi, pi]; 0 for the zero vector."""
    return 0.0 if v == ZERO else float(detmath.atan2(v[1], v[0]))


@dataclass(frozen=True)
class SensorRing:
    """Where the range sensors look, in the robot frame (arrays of shape (n_sensors,)).

    yaw_rad: each sensor's axis; cos_yaw, sin_yaw: its unit direction; body_m: the distance along that
    axis from the sensor to the edge of the footprint, so `reading - body_m` is the obstacle's clearance
    from the robot's body; max_range_m: a reading at or beyond it saw nothing.
    """

    yaw_rad: np.ndarray
    cos_yaw: np.ndarray
    sin_yaw: np.ndarray
    body_m: np.ndarray
    max_range_m: np.ndarray

    @classmethod
    def of_robot(cls, robot) -> "SensorRing":
        """From a scenarios.robot.RobotConfig: its sensors and its footprint rectangle."""
        yaw = np.array([detmath.wrap_angle(s.yaw_rad) for s in robot.sensors], dtype=np.float64)
        cos_yaw = np.asarray(detmath.cos(yaw), dtype=np.float64)
        sin_yaw = np.asarray(detmath.sin(yaw), dtype=np.float64)
        hl, hw, cx = robot.length_m / 2, robot.width_m / 2, robot.center_x_m
        body = []
        for s, c, si in zip(robot.sensors, cos_yaw, sin_yaw):
            exits = []                      # distance along the axis to the rectangle's edges
            if c > 1e-12:
                exits.append((cx + hl - s.x_m) / c)
            if c < -1e-12:
                exits.append((cx - hl - s.x_m) / c)
            if si > 1e-12:
                exits.append((hw - s.y_m) / si)
            if si < -1e-12:
                exits.append((-hw - s.y_m) / si)
            body.append(max(0.0, min(exits)))
        return cls(yaw, cos_yaw, sin_yaw, np.array(body, dtype=np.float64),
                   np.array([s.max_range_m for s in robot.sensors], dtype=np.float64))

    @property
    def n_sensors(self) -> int:
        return int(self.yaw_rad.shape[0])

    def clearances_m(self, ranges_m: np.ndarray) -> np.ndarray:
        """Readings (n_sensors,) -> clearance from the body (n_sensors,); +inf where nothing was seen."""
        seen = ranges_m < self.max_range_m
        return np.where(seen, np.maximum(ranges_m - self.body_m, 0.0), np.inf)

    def sector(self, half_angle_rad: float, rear: bool = False) -> np.ndarray:
        """Mask (n_sensors,) of the sensors within half_angle of straight ahead (or straight behind)."""
        off = np.abs(self.yaw_rad) if not rear else np.pi - np.abs(self.yaw_rad)
        return off <= half_angle_rad + 1e-9


def stop() -> Vector:
    """Stop: no direction; the arbiter keeps the actuators still."""
    return ZERO


def avoid_obstacles(ring: SensorRing, clearances_m: np.ndarray, influence_m: float, gain: float,
                    sector_rad: float) -> Vector:
    """AvoidObstacles (the thesis's vector potential field, Fig. 6.3): DR, normalized.

    Every sensor within `sector_rad` of straight ahead (the front and side sensors) whose clearance is
    below `influence_m` gives a repulsive vector opposite to its axis of length
    `gain * (1 - clearance / influence)`; their sum plus the robot's heading D = (1, 0) is DR.
    """
    near = ring.sector(sector_rad) & (clearances_m < influence_m)
    strength = np.where(near, gain * (1.0 - np.minimum(clearances_m, influence_m) / influence_m), 0.0)
    x = 1.0 - math.fsum(strength * ring.cos_yaw)       # fsum: exactly rounded, the same on every CPU
    y = -math.fsum(strength * ring.sin_yaw)
    return unit(x, y)


@dataclass(frozen=True)
class Pose:
    """An estimated pose (m, m, rad) with its heading's cosine and sine, computed once."""

    x_m: float
    y_m: float
    theta_rad: float
    cos: float
    sin: float

    @classmethod
    def of(cls, x_m: float, y_m: float, theta_rad: float) -> "Pose":
        sin, cos = detmath.sincos(theta_rad)              # the bits of detmath.sin and detmath.cos
        return cls(x_m, y_m, theta_rad, float(cos), float(sin))

    def to_map(self, v: Vector) -> Vector:
        """A robot-frame vector in the map frame."""
        return (self.cos * v[0] - self.sin * v[1], self.sin * v[0] + self.cos * v[1])


def go_to_target(pose: Pose, target_m: tuple[float, float]) -> Vector:
    """GoToTarget: A, the unit vector from the estimated pose to the target (robot frame)."""
    dx, dy = target_m[0] - pose.x_m, target_m[1] - pose.y_m
    return unit(pose.cos * dx + pose.sin * dy, -pose.sin * dx + pose.cos * dy)


@dataclass(frozen=True)
class WanderParams:
    """Wander's draws: heading within +-turn_rad of the current one, duration in [min_s, max_s]."""

    turn_rad: float
    min_s: float
    max_s: float


class Wander:
    """Wander: a heading and a duration drawn from R250, followed until the time is up, then drawn again.

    The heading lives in the frame of `heading_rad`, the heading the arbiter dead-reckons from its own
    commands while Wander is enabled (the robot is not localized while it wanders, so the estimate's
    heading means nothing); when Wander is enabled again it draws anew.
    Each renewal draws two uniforms, heading first, then duration.
    """

    def __init__(self, params: WanderParams, dt_s: float):
        self.params, self.dt_s = params, dt_s
        self.goal_rad = 0.0
        self.ticks_left = 0
        self.draws = 0

    def reset(self) -> None:
        """Draw anew at the next step (Wander was inhibited: the old draw's frame is gone)."""
        self.ticks_left = 0

    def step(self, rng: R250, heading_rad: float) -> Vector:
        """One tick: renew the draw when due, then the unit vector toward the drawn heading (robot frame)."""
        if self.ticks_left <= 0:
            p = self.params
            self.goal_rad = heading_rad + (2.0 * rng.uniform() - 1.0) * p.turn_rad
            seconds = p.min_s + rng.uniform() * (p.max_s - p.min_s)
            self.ticks_left = max(1, round(seconds / self.dt_s))
            self.draws += 1
        self.ticks_left -= 1
        off = self.goal_rad - heading_rad
        s, c = detmath.sincos(off)
        return unit(float(c), float(s))

    def state(self) -> dict:
        return {"goal_rad": self.goal_rad, "ticks_left": self.ticks_left, "draws": self.draws}

    def restore(self, state: dict) -> None:
        self.goal_rad = float(state["goal_rad"])
        self.ticks_left = int(state["ticks_left"])
        self.draws = int(state["draws"])


@dataclass(frozen=True)
class ReverseParams:
    """Reverse: done when the target is within ahead_rad of straight ahead; backs up at speed_mps; turns
    forward instead once something is within clearance_m behind (and back again once something is
    within clearance_m in front)."""

    ahead_rad: float
    speed_mps: float
    clearance_m: float


@dataclass(frozen=True)
class ReverseMove:
    """Reverse's output: the traction speed (negative = backwards), the turn side (+1 left, -1 right:
    the sign of the yaw rate wanted) and whether the target is ahead (nothing left to do)."""

    speed_mps: float
    yaw_sign: float
    done: bool


class Reverse:
    """Reverse: backs up in a curve until the target is ahead (a K-turn when the rear is blocked).

    The turn side is the target's side when the behaviour starts, kept until it ends, so a target
    straight behind does not make it hesitate.
    """

    def __init__(self, params: ReverseParams):
        self.params = params
        self.yaw_sign = 0.0
        self.forward = False

    def reset(self) -> None:
        """Forget the latched turn side (the behaviour was inhibited)."""
        self.yaw_sign = 0.0
        self.forward = False

    def step(self, bearing: float, front_m: float, rear_m: float) -> ReverseMove:
        """bearing: the target's direction (rad, robot frame); front_m, rear_m: the least clearance ahead
        and behind (m)."""
        p = self.params
        if abs(bearing) <= p.ahead_rad:
            self.reset()
            return ReverseMove(0.0, 0.0, True)
        if self.yaw_sign == 0.0:
            self.yaw_sign = 1.0 if bearing >= 0.0 else -1.0
        if self.forward and front_m < p.clearance_m:
            self.forward = False
        elif not self.forward and rear_m < p.clearance_m:
            self.forward = True
        if front_m < p.clearance_m and rear_m < p.clearance_m:
            return ReverseMove(0.0, self.yaw_sign, False)
        speed = p.speed_mps if self.forward else -p.speed_mps
        return ReverseMove(speed, self.yaw_sign, False)

    def state(self) -> dict:
        return {"yaw_sign": self.yaw_sign, "forward": self.forward}

    def restore(self, state: dict) -> None:
        self.yaw_sign = float(state["yaw_sign"])
        self.forward = bool(state["forward"])

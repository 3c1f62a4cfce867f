"""Ackermann and differential-drive kinematics at constant speed: exact arcs (thesis §5.2.2).

Trigonometry through bus.detmath, so poses have the same bits on every CPU and libm.
"""
from __future__ import annotations

import math

from bus import detmath

Pose = tuple[float, float, float]


def wrap(theta_rad: float) -> float:
    """An angle in [-pi, pi] (IEEE remainder: exact)."""
    return math.remainder(theta_rad, 2 * math.pi)


def arc(pose: Pose, speed_mps: float, yaw_rate_radps: float, t_s: float) -> Pose:
    """The pose after t_s seconds at constant speed and yaw rate: a straight line or a circular arc.

    With w = yaw rate, r = v / w: x = x0 + r (sin(th0 + w t) - sin th0), y = y0 - r (cos(th0 + w t) - cos th0),
    th = th0 + w t; the thesis's differential-drive equations with r = b (VR + VL) / (2 (VR - VL)).
    """
    x, y, th = pose
    if yaw_rate_radps == 0.0:
        return (x + speed_mps * t_s * detmath.cos(th), y + speed_mps * t_s * detmath.sin(th), th)
    r = speed_mps / yaw_rate_radps
    th1 = th + yaw_rate_radps * t_s
    return (x + r * (detmath.sin(th1) - detmath.sin(th)), y - r * (detmath.cos(th1) - detmath.cos(th)), wrap(th1))


def ackermann_rates(speed_mps: float, steer_rad: float, wheelbase_m: float) -> tuple[float, float]:
    """(speed, yaw rate) of the rear-axle point: turning radius r = wheelbase / tan(steer) (thesis eq. 5.2)."""
    if steer_rad == 0.0:
        return speed_mps, 0.0
    return speed_mps, speed_mps * (detmath.sin(steer_rad) / detmath.cos(steer_rad)) / wheelbase_m


def differential_rates(left_mps: float, right_mps: float, axle_m: float) -> tuple[float, float]:
    """(speed, yaw rate) of the axle midpoint: v = (VR + VL) / 2, w = (VR - VL) / b."""
    return (left_mps + right_mps) / 2, (right_mps - left_mps) / axle_m

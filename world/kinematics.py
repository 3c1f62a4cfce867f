"""Ackermann and differential-drive kinematics at constant speed: exact arcs (thesis §5.2.2).

Trigonometry through bus.detmath, so poses have the same bits on every CPU and libm.
"""
from __future__ import annotations

import math

from bus import detmath

Pose = tuple[float, float, float]
_TRIG_CACHE: dict[float, tuple[float, float]] = {}
_TRIG_CACHE_SIZE = 16


def trig(theta_rad: float) -> tuple[float, float]:
    """(cos, sin) of a scalar angle through bus.detmath, remembering the last few angles (a tick
    asks for the same headings several times)."""
    hit = _TRIG_CACHE.get(theta_rad)
    if hit is None:
        if len(_TRIG_CACHE) >= _TRIG_CACHE_SIZE:
            _TRIG_CACHE.pop(next(iter(_TRIG_CACHE)))
        s, c = detmath.sincos(theta_rad)              # the bits of detmath.cos and detmath.sin
        hit = _TRIG_CACHE[theta_rad] = (float(c), float(s))
    return hit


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
        c, s = trig(th)
        return (x + speed_mps * t_s * c, y + speed_mps * t_s * s, th)
    r = speed_mps / yaw_rate_radps
    th1 = wrap(th + yaw_rate_radps * t_s)
    (c0, s0), (c1, s1) = trig(th), trig(th1)
    return (x + r * (s1 - s0), y - r * (c1 - c0), th1)


def ackermann_rates(speed_mps: float, steer_rad: float, wheelbase_m: float) -> tuple[float, float]:
    """(speed, yaw rate) of the rear-axle point: turning radius r = wheelbase / tan(steer) (thesis eq. 5.2)."""
    if steer_rad == 0.0:
        return speed_mps, 0.0
    c, s = trig(steer_rad)
    return speed_mps, speed_mps * (s / c) / wheelbase_m


def differential_rates(left_mps: float, right_mps: float, axle_m: float) -> tuple[float, float]:
    """(speed, yaw rate) of the axle midpoint: v = (VR + VL) / 2, w = (VR - VL) / b."""
    return (left_mps + right_mps) / 2, (right_mps - left_mps) / axle_m

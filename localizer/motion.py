"""The robot's kinematic models applied to particles, with noise drawn from R250 (thesis 5.2.2)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from bus import detmath


@dataclass(frozen=True)
class Kinematics:
    """kind 'ackermann' (wheelbase_m; the pose is the rear-axle pivot offset by rear_axle_x_m on the robot's x
    axis) or 'differential' (track_m between the wheels).

    Noise per particle and cycle: relative std of the travelled distance (noise_distance) and of the
    steering angle / wheel-speed difference (noise_turn), plus an absolute jitter of position
    (noise_xy_m) and heading (noise_theta_rad) so copies spread.
    """

    kind: str
    wheelbase_m: float = 0.0
    track_m: float = 0.0
    rear_axle_x_m: float = 0.0
    noise_distance: float = 0.10
    noise_turn: float = 0.10
    noise_xy_m: float = 0.0003
    noise_theta_rad: float = 0.0015


def move(particles: np.ndarray, encoders: Mapping[str, float], dt_s: float, kin: Kinematics, rng: Any) -> np.ndarray:
    """(N, >=3) particles (x_m, y_m, theta_rad, ...) moved by one encoder reading over dt_s; a new array.

    Ackermann encoders: speed_mps, steer_rad; differential: left_mps, right_mps. Draws 5 normals per
    particle. Midpoint integration of the arc (exact to O(step · dθ²)); trigonometry through bus.detmath.
    """
    n = particles.shape[0]
    noise = np.asarray(rng.normal_array(5 * n, 0.0, 1.0), dtype=np.float64).reshape(5, n)
    out = particles.copy()
    theta = particles[:, 2]
    if kin.kind == "ackermann":
        distance = float(encoders["speed_mps"]) * dt_s
        steer = float(encoders["steer_rad"])
        d = distance * (1.0 + kin.noise_distance * noise[0])
        s = steer * (1.0 + kin.noise_turn * noise[1])
        sin_s, cos_s = detmath.sincos(s)
        dtheta = d * sin_s / (cos_s * kin.wheelbase_m)
        # rear axle = pose - rear_axle_x_m along the heading; the pivot follows the bicycle model
        rx, ry = particles[:, 0], particles[:, 1]
        if kin.rear_axle_x_m:
            sin_t, cos_t = detmath.sincos(theta)
            rx = rx - kin.rear_axle_x_m * cos_t
            ry = ry - kin.rear_axle_x_m * sin_t
        mid = theta + 0.5 * dtheta
        sin_mid, cos_mid = detmath.sincos(mid)
        rx = rx + d * cos_mid
        ry = ry + d * sin_mid
        new_theta = theta + dtheta
        if kin.rear_axle_x_m:
            sin_n, cos_n = detmath.sincos(new_theta)
            rx = rx + kin.rear_axle_x_m * cos_n
            ry = ry + kin.rear_axle_x_m * sin_n
        out[:, 0], out[:, 1] = rx, ry
    else:
        left = float(encoders["left_mps"]) * dt_s
        right = float(encoders["right_mps"]) * dt_s
        d0, dth0 = 0.5 * (left + right), (right - left) / kin.track_m
        d = d0 * (1.0 + kin.noise_distance * noise[0])
        dtheta = dth0 + kin.noise_turn * (abs(right - left) / kin.track_m) * noise[1]
        mid = theta + 0.5 * dtheta
        sin_mid, cos_mid = detmath.sincos(mid)
        out[:, 0] = particles[:, 0] + d * cos_mid
        out[:, 1] = particles[:, 1] + d * sin_mid
        new_theta = theta + dtheta
    out[:, 0] += kin.noise_xy_m * noise[2]
    out[:, 1] += kin.noise_xy_m * noise[3]
    out[:, 2] = wrap(new_theta + kin.noise_theta_rad * noise[4])
    return out


def wrap(angle_rad: np.ndarray) -> np.ndarray:
    """Angles into [-π, π)."""
    return angle_rad - 2.0 * np.pi * np.floor((angle_rad + np.pi) / (2.0 * np.pi))

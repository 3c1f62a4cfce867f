"""A rival search: a second cloud that searches on its own, and its best pose farther than `radius_m` from the estimate.

The localized rule judges one cloud; a cloud that has gathered on a place that only looks like the robot's
(a mirror image across a wall through the sonars' blur) passes it. The rival cloud runs beside the filter on
the same encoders and readings, resampled in proportion to sim ** k (the calibrated search power) on every
usable reading, with INJECT_SHARE re-drawn uniformly each cycle. Its candidate is the previous cycle's
heaviest rival particle farther than `radius_m` from the estimate, moved with the encoders and scored on this
cycle's readings (chosen on other readings than it is judged on, so the best of many is not favoured by its
own noise).

The evidence for the estimate against the rival, E ← (1 − DECAY) E + clip(k ln(sim(estimate) /
sim(candidate)), ±STEP_MAX) (+STEP_MAX when the candidate has come within `radius_m`: both searches agree),
must exceed localizer.alias.LOG_ODDS for 'localized' (`clear`): a second place that explains the readings as
well keeps E near 0. Below −LOG_ODDS the rival explains them better and the filter takes rival particles in
(`draw`).
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from localizer.alias import LOG_ODDS, STEP_MAX
from localizer.mcl import integer_power
from localizer.motion import Kinematics, move
from localizer.sensor_model import thesis_similarity

TWO_PI = 2.0 * np.pi
#: the share of the rival cloud re-drawn uniformly every cycle
INJECT_SHARE = 0.20
#: the evidence's forgetting per cycle (about the last 1 / DECAY cycles count)
DECAY = 0.05
#: the rival cloud's size as a share of the filter's particles, and its least size
SHARE, MIN_PARTICLES = 0.5, 100


class RivalCloud:
    """(M, 3) rival poses x_m, y_m, theta_rad, the candidate first; model, free, inside and kinematics as the
    filter's; power: k of sim ** k; radius_m: how far a rival must be from the estimate; rng: the role's R250."""

    def __init__(self, model: Any, free: Any, inside: Any, kinematics: Kinematics, n_particles: int, power: float,
                 radius_m: float, rng: Any):
        self.model, self.free, self.inside, self.kinematics, self.rng = model, free, inside, kinematics, rng
        self.n, self.power, self.radius_m = int(n_particles), float(power), float(radius_m)
        self.particles = np.zeros((self.n, 3))
        self.log_odds = 0.0

    @staticmethod
    def size_for(n_particles: int) -> int:
        return max(MIN_PARTICLES, int(SHARE * n_particles))

    @property
    def clear(self) -> bool:
        return self.log_odds > LOG_ODDS

    def _uniform(self, n: int) -> np.ndarray:
        xy = self.free.sample(self.rng, n)
        return np.column_stack([xy, np.asarray(self.rng.uniform_array(n)) * TWO_PI - np.pi])

    def init_uniform(self) -> None:
        self.particles = self._uniform(self.n)
        self.log_odds = 0.0

    def motion(self, encoders: Mapping[str, float], dt_s: float) -> None:
        self.particles = move(self.particles, encoders, dt_s, self.kinematics, self.rng)

    def update(self, readings_m: np.ndarray, pose: np.ndarray) -> bool:
        """One cycle's readings (S,) (NaN unusable) and the filter's estimate (3,): weigh the evidence, resample;
        True when the rival explains the readings better (E under −LOG_ODDS)."""
        readings_m = np.asarray(readings_m, dtype=np.float64)
        poses = np.vstack([np.asarray(pose, dtype=np.float64)[None, :3], self.particles])
        sim = thesis_similarity(readings_m, self.model.simulate(poses), self.model.layout.span2_m2)
        sim[1:] = np.where(self.inside.is_free(self.particles[:, :2]), sim[1:], 0.0)
        own, rival = float(sim[0]), sim[1:]
        far = (self.particles[:, 0] - pose[0]) ** 2 + (self.particles[:, 1] - pose[1]) ** 2 \
            > self.radius_m * self.radius_m
        step = STEP_MAX if not far[0] else \
            self.power * (math.log(max(own, 1e-9)) - math.log(max(float(rival[0]), 1e-9)))
        self.log_odds = (1.0 - DECAY) * self.log_odds + min(STEP_MAX, max(-STEP_MAX, step))
        weight = integer_power(rival, max(1, int(self.power)))
        self._resample(weight, far)
        return self.log_odds < -LOG_ODDS

    def _resample(self, weight: np.ndarray, far: np.ndarray) -> None:
        """Roulette on the weights, the heaviest particle farther than the radius (the candidate) first; INJECT_SHARE
        (all when no weight) re-drawn uniformly."""
        n = self.n
        total = float(weight.sum())
        k = n if not total > 0 else int(round(INJECT_SHARE * n))
        keep = n - k
        out = np.empty((n, 3))
        if keep:
            cumulative = np.cumsum(weight)
            r = np.asarray(self.rng.uniform_array(keep - 1)) * total if keep > 1 else np.zeros(0)
            index = np.minimum(np.searchsorted(cumulative, r, side="right"), n - 1)
            out[0] = self.particles[int(np.argmax(np.where(far, weight, -1.0)))]
            out[1:keep] = self.particles[index]
        if k:
            out[keep:] = self._uniform(k)
        self.particles = out

    def draw(self, n: int) -> np.ndarray:
        """(n, 3) poses from the rival cloud (the candidate and its neighbours first), for the filter to take in."""
        index = np.arange(n) % max(1, self.n - int(round(INJECT_SHARE * self.n)))
        return self.particles[index].copy()

    def replace_map(self, model: Any, plan: Any) -> None:
        self.model, self.free, self.inside = model, plan.free_grid, plan.inside_grid

    def state(self) -> dict:
        return {"particles": self.particles.copy(), "log_odds": self.log_odds}

    def restore(self, state: Mapping[str, Any]) -> None:
        self.particles = np.array(state["particles"], dtype=np.float64).reshape(-1, 3)
        self.log_odds = float(state["log_odds"])

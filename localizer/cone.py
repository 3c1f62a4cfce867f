"""A sonar-cone sensor model for AMCL (`likelihood = "cone"`): the reading's likelihood over the whole cone.

A sonar reads the shortest of n rays cast at random in its cone (world.sensors). Split the cone into B equal
parts and cast one beam at each part's centre; sort the B ranges r_(0) <= ... <= r_(B-1). The shortest of n
uniform rays falls in the part of rank j (the j-th shortest) with probability

    w_j = (1 - j/B)^n - (1 - (j+1)/B)^n            (Σ w_j = 1; n = 1: uniform; n large: all on r_(0))

so the reading z has the mixture density Σ_j w_j N(z; r_(j), σ_hit + error · r_(j)). A single beam at the
cone's axis (the "beam" model) misses walls met at the cone's edge and is over-confident at oblique walls.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from bus import detmath
from localizer.sensor_model import SensorLayout, SensorModel

SQRT_TWO_PI = math.sqrt(2.0 * math.pi)


def rank_weights(n_beams: int, n_rays: np.ndarray) -> np.ndarray:
    """(S,) rays per reading -> (S, B) probability that the shortest of n random rays lies in the part of rank j."""
    j = np.arange(n_beams + 1, dtype=np.float64) / n_beams
    n = np.asarray(n_rays, dtype=np.float64)[:, None]
    survive = (1.0 - j[None, :]) ** n
    return survive[:, :-1] - survive[:, 1:]


class ConeModel:
    """B beams across every sensor's cone on the same range table as `model` (the table cache shares it)."""

    def __init__(self, model: SensorModel, bounds_m: tuple, n_beams: int, cell_m: float, n_theta: int):
        layout = model.layout
        self.layout = layout
        self.n_beams = int(n_beams)
        beams = replace(layout, n_rays=np.full(layout.n_sensors, self.n_beams, dtype=np.int64))
        extra = model.extra_segments_m if model.extra_segments_m.shape[0] else None
        self.beams = SensorModel(model.segments_m, bounds_m, beams, model.method, cell_m, n_theta,
                                 extra_segments_m=extra)
        self.weights = rank_weights(self.n_beams, layout.n_rays)          # (S, B)

    def likelihood(self, readings_m: np.ndarray, poses: np.ndarray, sigma_hit_m: float) -> np.ndarray:
        """(S,) readings (finite), (N, 3) poses -> (N, S) mixture density of each reading (1/m)."""
        lay: SensorLayout = self.layout
        n, s, b = poses.shape[0], lay.n_sensors, self.n_beams
        ranges = np.sort(self.beams.rays(poses).reshape(n, s, b), axis=2)
        ranges = np.clip(ranges, lay.min_m[None, :, None], lay.max_m[None, :, None])
        sigma = sigma_hit_m + lay.error[None, :, None] * ranges + lay.abs_error_m[None, :, None]
        diff = readings_m[None, :, None] - ranges
        gauss = detmath.exp(-(diff * diff) / (2.0 * sigma * sigma)) / (sigma * SQRT_TWO_PI)
        return (gauss * self.weights[None, :, :]).sum(axis=2)

    def shortest(self, poses: np.ndarray) -> np.ndarray:
        """(N, 3) poses -> (N, S) the shortest beam of each cone (what a reading at most is, without noise)."""
        lay = self.layout
        ranges = self.beams.rays(poses).reshape(poses.shape[0], lay.n_sensors, self.n_beams).min(axis=2)
        return np.clip(ranges, lay.min_m[None, :], lay.max_m[None, :])

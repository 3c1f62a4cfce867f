"""The localized rule's thresholds measured at set-up from the map and the sensor model (docs/localizer-calibration.md).

At `n_poses` poses drawn uniformly on the free space (the role's R250 stream), the robot's sensors are
simulated as they read (random rays in each cone, Gaussian error): the thesis's similarity of such a
reading to the model's prediction at the same pose is what a particle at the true pose scores. The same
readings compared with the prediction a distance δ away show how fast the similarity falls off with
position: the resolution is the δ at which the mean falls by one standard deviation of the true-pose
similarity (the sensors can no longer tell the two poses apart closer than that).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bus import detmath
from localizer.alias import half_turn_aliased
from localizer.sensor_model import SensorModel, thesis_similarity

TWO_PI = 2.0 * np.pi
#: displacements tried for the resolution: 5 mm doubling up to 1.28 m
OFFSETS_M = 0.005 * 2.0 ** np.arange(9)


@dataclass(frozen=True)
class Calibration:
    """What the sensors score at the true pose on this map: similarity mean, std and quantiles (q01: 1 %,
    q05: 5 %), the resolution in metres, how many poses were measured, and the share of them whose half-turned
    pose scores like a true pose (localizer.alias)."""

    mean: float
    std: float
    q01: float
    q05: float
    resolution_m: float
    n_poses: int
    half_turn_alike: float = 0.0


def calibrate(model: SensorModel, free: Any, inside: Any, rng: Any, n_poses: int = 256,
              world: SensorModel | None = None) -> Calibration:
    """Measure the true-pose similarity and the resolution on the map (free: where poses are drawn, inside:
    the enclosed area an offset pose must stay in). world: the model the readings are simulated with (an exact
    ray cast, as the world reads; default `model`), so the table's quantisation counts as the sensors' error.
    Draws from rng: 3 n_poses for the poses, the sensors' randomness, n_poses for the offset directions."""
    span2 = model.layout.span2_m2
    xy = free.sample(rng, n_poses)
    theta = np.asarray(rng.uniform_array(n_poses)) * TWO_PI - np.pi
    poses = np.column_stack([xy, theta])
    readings = (model if world is None else world).sense(poses, rng)
    true_sim = thesis_similarity(readings, model.simulate(poses), span2)
    mean, std = float(true_sim.mean()), float(true_sim.std())
    ordered = np.sort(true_sim)
    q01 = float(ordered[int(0.01 * (n_poses - 1))])
    q05 = float(ordered[int(0.05 * (n_poses - 1))])
    direction = np.asarray(rng.uniform_array(n_poses)) * TWO_PI
    dx, dy = detmath.cos(direction), detmath.sin(direction)
    resolution = float(OFFSETS_M[-1])
    previous_delta, previous_drop = 0.0, 0.0
    for delta in OFFSETS_M:
        moved = np.column_stack([poses[:, 0] + delta * dx, poses[:, 1] + delta * dy, poses[:, 2]])
        keep = inside.is_free(moved[:, :2])
        if not keep.any():
            continue
        drop = float((true_sim[keep] - thesis_similarity(readings[keep], model.simulate(moved[keep]), span2)).mean())
        if drop >= std:
            resolution = previous_delta + (delta - previous_delta) * (std - previous_drop) / (drop - previous_drop)
            break
        previous_delta, previous_drop = float(delta), drop
    alike = half_turn_aliased(model, inside, poses, readings, q05)
    return Calibration(mean, std, q01, q05, resolution, n_poses, alike)

"""The estimate must be the peak of the readings' similarity within `radius_m`.

A cloud narrower than the dispersion limit can still sit beside the truth when the sensors resolve the pose
only to a few decimetres (sonars to 5 m: resolution 26 cm): resampling gathers it tighter than the readings
can tell. Every cycle the thesis similarity of the readings is taken at the estimate and at the eight poses
`radius_m` from it (east, north-east, ... at the same heading), each smoothed with `alpha`; 'localized'
(`clear`) needs the estimate's smoothed similarity above all eight: no pose that far scores better. The
smoothing restarts when the estimate jumps further than the robot drove plus `jump_m`.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from localizer.sensor_model import thesis_similarity

_DIAGONAL = math.sqrt(0.5)
#: the eight directions (unit vectors) the estimate is compared in
DIRECTIONS = np.array([[1.0, 0.0], [_DIAGONAL, _DIAGONAL], [0.0, 1.0], [-_DIAGONAL, _DIAGONAL],
                       [-1.0, 0.0], [-_DIAGONAL, -_DIAGONAL], [0.0, -1.0], [_DIAGONAL, -_DIAGONAL]])


class PeakTest:
    """model: the filter's sensor model; inside: the enclosed area (a neighbour off it scores 0); radius_m: how far
    the neighbours are; alpha: the smoothing; jump_m: the estimate's jump beyond the travel that restarts it."""

    def __init__(self, model: Any, inside: Any, radius_m: float, alpha: float, jump_m: float):
        self.model, self.inside = model, inside
        self.offsets_m = np.vstack([np.zeros((1, 2)), float(radius_m) * DIRECTIONS])
        self.alpha, self.jump_m = float(alpha), float(jump_m)
        self.fast: np.ndarray | None = None     # (9,) smoothed similarity: the estimate, then its neighbours
        self.last: tuple[float, float, float] | None = None

    @property
    def clear(self) -> bool:
        return self.fast is not None and bool(self.fast[0] > self.fast[1:].max())

    def update(self, readings_m: np.ndarray, pose: np.ndarray, travel_m: float) -> None:
        """One cycle's readings (S,) (NaN unusable) at the estimate (3,); travel_m: the robot's travel so far."""
        x, y = float(pose[0]), float(pose[1])
        if self.last is not None and math.hypot(x - self.last[0], y - self.last[1]) > \
                self.jump_m + abs(travel_m - self.last[2]):
            self.fast = None
        poses = np.column_stack([x + self.offsets_m[:, 0], y + self.offsets_m[:, 1],
                                 np.full(self.offsets_m.shape[0], float(pose[2]))])
        sim = thesis_similarity(np.asarray(readings_m, dtype=np.float64), self.model.simulate(poses),
                                self.model.layout.span2_m2)
        sim = np.where(self.inside.is_free(poses[:, :2]), sim, 0.0)
        self.fast = sim if self.fast is None else self.fast + self.alpha * (sim - self.fast)
        self.last = (x, y, float(travel_m))

    def replace_map(self, model: Any, plan: Any) -> None:
        self.model, self.inside = model, plan.inside_grid

    def state(self) -> dict:
        return {"fast": None if self.fast is None else self.fast.copy(),
                "last": None if self.last is None else list(self.last)}

    def restore(self, state: dict) -> None:
        self.fast = None if state["fast"] is None else np.array(state["fast"], dtype=np.float64).reshape(-1)
        self.last = None if state["last"] is None else tuple(float(v) for v in state["last"])

"""MIDA, the target indicator (thesis §6.2.5.2): the plan's current waypoint, advanced as each one is reached."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def advance(waypoints_m: np.ndarray, index: int, x_m: float, y_m: float, tolerance_m: float) -> int:
    """(k, 2) waypoints, the current index, the estimated position -> the new index.

    Every waypoint within `tolerance_m` of the position, from `index` on, counts as reached; the
    target moves past the last such one (but never past the final waypoint, the goal).
    """
    last = int(waypoints_m.shape[0]) - 1
    reached = index
    for k in range(index, last):
        dx, dy = float(waypoints_m[k, 0]) - x_m, float(waypoints_m[k, 1]) - y_m
        if math.sqrt(dx * dx + dy * dy) <= tolerance_m:
            reached = k + 1
    return min(reached, last)


@dataclass
class TargetIndicator:
    """The waypoints of the plan being followed (k, 2) and the index of the current target."""

    tolerance_m: float
    waypoints_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    index: int = 0
    request_id: int = -1

    def follow(self, waypoints_m: np.ndarray, request_id: int) -> None:
        """Start on a new plan's waypoints (k >= 1)."""
        self.waypoints_m = np.asarray(waypoints_m, dtype=np.float64).reshape(-1, 2)
        self.index, self.request_id = 0, int(request_id)

    def clear(self) -> None:
        """No plan to follow (a request is out, or the automaton left following_plan)."""
        self.waypoints_m, self.index = np.zeros((0, 2)), 0

    @property
    def has_plan(self) -> bool:
        return self.waypoints_m.shape[0] > 0

    def update(self, x_m: float, y_m: float) -> None:
        """Advance the target past the waypoints reached from the estimated position."""
        if self.has_plan:
            self.index = advance(self.waypoints_m, self.index, x_m, y_m, self.tolerance_m)

    @property
    def target_m(self) -> np.ndarray | None:
        return self.waypoints_m[self.index].copy() if self.has_plan else None

    def remaining_path_m(self, x_m: float, y_m: float) -> np.ndarray:
        """(j, 2) the path still to drive: the position, then the waypoints from the target on."""
        if not self.has_plan:
            return np.zeros((0, 2))
        return np.vstack([[[x_m, y_m]], self.waypoints_m[self.index:]])

    def entry(self) -> dict:
        """The `functional/target` entry."""
        target = self.target_m
        return {"target_m": None if target is None else target, "waypoint_index": int(self.index),
                "request_id": int(self.request_id),
                "final": bool(self.has_plan and self.index == self.waypoints_m.shape[0] - 1)}

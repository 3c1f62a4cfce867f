"""Moving obstacles on cyclic waypoint paths: the pose is a pure function of time."""
from __future__ import annotations

import math

from bus import detmath
from world.config import MoverSpec


class MoverPath:
    """A mover's path: a closed loop through its waypoints, or there and back when `loop` is false."""

    def __init__(self, spec: MoverSpec):
        pts = list(spec.waypoints)
        pts = pts + [pts[0]] if spec.loop else pts + pts[-2::-1]
        self.spec = spec
        self.points = pts
        self.lengths = [math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2) for a, b in zip(pts, pts[1:])]
        self.headings = [detmath.atan2(b[1] - a[1], b[0] - a[0]) for a, b in zip(pts, pts[1:])]
        self.total_m = sum(self.lengths)

    def pose(self, time_s: float) -> tuple[float, float, float]:
        """(x_m, y_m, heading_rad) at time_s."""
        s = math.fmod(self.spec.start_offset_m + self.spec.speed_mps * time_s, self.total_m)
        for i, length in enumerate(self.lengths):
            if s <= length or i == len(self.lengths) - 1:
                a, b = self.points[i], self.points[i + 1]
                f = min(s / length, 1.0)
                return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), self.headings[i])
            s -= length
        raise AssertionError("unreachable")  # pragma: no cover

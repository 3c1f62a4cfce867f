"""What every localizer reports: dispersion, grouped share, the localized rule, the estimate entry."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LocalizedRule:
    """Thesis §7.1.1: localized when probability > probability, dispersion < dispersion_m and grouped share
    >= grouped held for more than `cycles` cycles in a row. group_similarity / group_radius_m define
    the group (see `dispersion`); the thesis gives no value for the group's similarity threshold, we
    use its distance filter's 95 %."""

    probability: float = 0.90
    dispersion_m: float = 0.02
    grouped: float = 0.90
    cycles: int = 10
    group_similarity: float = 0.95
    group_radius_m: float = 0.05
    match: float = 0.0          # the readings' smoothed similarity at the estimate must exceed it (0: not judged)
    second_mode: float = 1.0    # the heaviest cluster away from the group must weigh less (1: not judged)

    def holds(self, probability: float, dispersion_m: float, grouped: float, match: float = 1.0,
              second: float = 0.0) -> bool:
        return (probability > self.probability and dispersion_m < self.dispersion_m and grouped >= self.grouped
                and (self.match <= 0.0 or match > self.match) and (self.second_mode >= 1.0 or second < self.second_mode))


def dispersion(xy: np.ndarray, similarity: np.ndarray, best: int, rule: LocalizedRule) -> tuple[float, float]:
    """(N, 2) positions, (N,) similarities, index of the best particle -> (dispersion_m, grouped share).

    The group is the particles with similarity >= rule.group_similarity. Dispersion is their mean
    distance to the best particle (an O(N) stand-in for the mean distance among them; all particles
    when the group is empty). Grouped share is the fraction of all N particles within
    rule.group_radius_m of the best particle (the "dispersion area").
    """
    d = np.sqrt((xy[:, 0] - xy[best, 0]) ** 2 + (xy[:, 1] - xy[best, 1]) ** 2)
    group = similarity >= rule.group_similarity
    spread = float(d[group].mean()) if group.any() else float(d.mean())
    grouped = float(np.count_nonzero(d <= rule.group_radius_m)) / xy.shape[0]
    return spread, grouped


def dispersion_about(xy: np.ndarray, similarity: np.ndarray, centre: np.ndarray, rule: LocalizedRule) -> tuple[float, float]:
    """`dispersion` measured about a centre (2,) in metres (the estimate) instead of the best particle."""
    d = np.sqrt((xy[:, 0] - centre[0]) ** 2 + (xy[:, 1] - centre[1]) ** 2)
    group = similarity >= rule.group_similarity
    spread = float(d[group].mean()) if group.any() else float(d.mean())
    grouped = float(np.count_nonzero(d <= rule.group_radius_m)) / xy.shape[0]
    return spread, grouped


def second_mode(xy: np.ndarray, weight: np.ndarray, centre: np.ndarray, radius_m: float) -> float:
    """(N, 2) positions, (N,) weights >= 0, the estimate (2,), the group radius -> the share of the total weight in
    the heaviest 2 x 2 block of radius_m cells among the particles farther than 2 radius_m from the centre: a
    second cluster the cloud has not given up (0 when there is none)."""
    far = (xy[:, 0] - centre[0]) ** 2 + (xy[:, 1] - centre[1]) ** 2 > 4.0 * radius_m * radius_m
    total = float(weight.sum())
    if not far.any() or not total > 0:
        return 0.0
    cells = np.floor(xy[far] / radius_m).astype(np.int64)
    cells -= cells.min(axis=0)
    nx, ny = int(cells[:, 0].max()) + 2, int(cells[:, 1].max()) + 2
    grid = np.bincount(cells[:, 0] * ny + cells[:, 1], weights=weight[far], minlength=nx * ny).reshape(nx, ny)
    blocks = grid[:-1, :-1] + grid[1:, :-1] + grid[:-1, 1:] + grid[1:, 1:]
    return float(blocks.max()) / total


class RuleTracker:
    """Counts the cycles in a row the localized rule has held; 'localized' also needs travel_m >= min_travel_m
    (the distance the robot has driven, kept up by the localizer role)."""

    def __init__(self, rule: LocalizedRule, min_travel_m: float = 0.0):
        self.rule = rule
        self.streak = 0
        self.min_travel_m = float(min_travel_m)
        self.travel_m = 0.0

    def update(self, probability: float, dispersion_m: float, grouped: float, match: float = 1.0,
               second: float = 0.0, clear: bool = True) -> bool:
        """One cycle; `clear`: no alias of the estimate explains the readings as well (localizer.alias)."""
        held = clear and self.rule.holds(probability, dispersion_m, grouped, match, second)
        self.streak = self.streak + 1 if held else 0
        return self.localized

    @property
    def localized(self) -> bool:
        return self.streak > self.rule.cycles and self.travel_m >= self.min_travel_m


def estimate_entry(pose: np.ndarray, probability: float, dispersion_m: float, grouped: float,
                   tracker: RuleTracker) -> dict:
    """The `localizer/estimate` entry (all finite)."""
    return {"x_m": float(pose[0]), "y_m": float(pose[1]), "theta_rad": float(pose[2]),
            "probability": float(probability), "dispersion_m": float(dispersion_m), "grouped": float(grouped),
            "localized": bool(tracker.localized), "cycles_localized": int(tracker.streak)}


def decimate(particles: np.ndarray, limit: int = 500) -> np.ndarray:
    """(N, 4) -> at most `limit` rows, evenly strided (best first when sorted)."""
    if particles.shape[0] <= limit:
        return np.ascontiguousarray(particles, dtype=np.float64)
    index = (np.arange(limit) * particles.shape[0]) // limit
    return np.ascontiguousarray(particles[index], dtype=np.float64)

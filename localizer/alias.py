"""Half-turn aliasing: a floor that looks alike turned half round about its centre (docs/localizer-calibration.md).

The half turn T about the centre of the enclosed area maps a pose P to T(P); a robot at T(P) driving the same
commands follows T of P's path (a mirror would swap left and right turns, so only a rotation can alias a whole
tour). At calibration the readings simulated at the calibration poses are compared with the prediction at T(P):
when at least ALIAS_SHARE of them score like a true pose (at least the true pose's 5 % quantile), the floor is
half-turn aliased. The guard then weighs, cycle by cycle, the estimate against T(estimate) with the filters' own
weight sim ** k: log-odds Σ k ln(sim(P) / sim(T(P))) on every usable reading, each cycle's term within ±STEP_MAX,
the sum within ±2 LOG_ODDS, restarted when the estimate jumps. 'Localized' needs log-odds above LOG_ODDS (20 : 1);
below −LOG_ODDS the cloud sits on the alias and is turned by T, where the readings put the robot.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from localizer.motion import wrap
from localizer.sensor_model import thesis_similarity

#: share of calibration poses whose half-turned pose scores like a true pose, from which a floor is aliased
ALIAS_SHARE = 0.25
#: the log-odds the estimate needs against its half-turned pose (20 : 1), and each cycle's largest term
LOG_ODDS = math.log(20.0)
STEP_MAX = 1.0


def enclosed_centre(inside: Any) -> tuple[float, float]:
    """The centre (x_m, y_m) of the extent of a FreeGrid's free cells."""
    ix, iy = np.nonzero(inside.mask)
    cell = inside.cell_m
    return (inside.origin_m[0] + (int(ix.min()) + int(ix.max()) + 1) * cell / 2,
            inside.origin_m[1] + (int(iy.min()) + int(iy.max()) + 1) * cell / 2)


def half_turn(poses: np.ndarray, centre: tuple[float, float]) -> np.ndarray:
    """(N, >= 3) poses x_m, y_m, theta_rad (further columns kept) turned by π about centre (exact: no trigonometry)."""
    out = np.array(poses, dtype=np.float64, copy=True)
    out[:, 0] = 2.0 * centre[0] - out[:, 0]
    out[:, 1] = 2.0 * centre[1] - out[:, 1]
    out[:, 2] = wrap(out[:, 2] + np.pi)
    return out


def half_turn_aliased(model: Any, inside: Any, poses: np.ndarray, readings_m: np.ndarray, q05: float) -> float:
    """The share of calibration poses (N, 3) whose readings (N, S) score at least q05 at the half-turned pose
    (kept on the enclosed area; a turned pose off it counts as unlike)."""
    centre = enclosed_centre(inside)
    turned = half_turn(poses, centre)
    keep = inside.is_free(turned[:, :2])
    if not keep.any():
        return 0.0
    sim = thesis_similarity(readings_m[keep], model.simulate(turned[keep]), model.layout.span2_m2)
    return float(np.count_nonzero(sim >= q05)) / poses.shape[0]


class AliasGuard:
    """The evidence for the estimate against its half-turned pose (module docstring); `power` is k of sim ** k,
    `jump_m` how far the estimate may move in a cycle beyond the robot's travel before the evidence restarts."""

    def __init__(self, model: Any, inside: Any, power: float, jump_m: float):
        self.model, self.inside, self.power, self.jump_m = model, inside, float(power), float(jump_m)
        self.centre = enclosed_centre(inside)
        self.log_odds = 0.0
        self.last: tuple[float, float, float] | None = None     # (x_m, y_m, travel_m) of the previous cycle

    @property
    def clear(self) -> bool:
        return self.log_odds > LOG_ODDS

    def update(self, readings_m: np.ndarray, pose: np.ndarray, travel_m: float) -> bool:
        """Weigh one cycle's readings at the estimate (3,) against its half turn; True when the cloud should be
        turned (the evidence is then the other way round, about the turned estimate)."""
        if self.last is not None:
            moved = math.hypot(float(pose[0]) - self.last[0], float(pose[1]) - self.last[1])
            if moved > self.jump_m + abs(travel_m - self.last[2]):
                self.log_odds = 0.0
        turned = half_turn(pose[None, :], self.centre)
        sims = thesis_similarity(np.asarray(readings_m, dtype=np.float64),
                                 self.model.simulate(np.vstack([pose[None, :3], turned])), self.model.layout.span2_m2)
        if not self.inside.is_free(turned[:, :2])[0]:
            sims[1] = 0.0
        step = self.power * (math.log(max(float(sims[0]), 1e-9)) - math.log(max(float(sims[1]), 1e-9)))
        self.log_odds = min(2 * LOG_ODDS, max(-2 * LOG_ODDS, self.log_odds + min(STEP_MAX, max(-STEP_MAX, step))))
        flip = self.log_odds < -LOG_ODDS
        if flip:
            self.log_odds = -self.log_odds
            pose = turned[0]
        self.last = (float(pose[0]), float(pose[1]), float(travel_m))
        return flip

    def state(self) -> dict:
        return {"log_odds": self.log_odds, "last": None if self.last is None else list(self.last)}

    def restore(self, state: dict) -> None:
        self.log_odds = float(state["log_odds"])
        self.last = None if state["last"] is None else tuple(float(v) for v in state["last"])

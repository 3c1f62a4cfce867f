"""Metrics that need the ground truth, computed from a recording (never by a control role)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class LocalizationMetrics:
    """How the localizer did against the world's truth: errors in metres, ticks of the run."""

    estimates: int
    first_localized_tick: int | None
    final_error_m: float
    mean_error_after_localized_m: float | None
    max_error_after_localized_m: float | None
    collisions: int


def localization_metrics(run_dir: str | Path) -> LocalizationMetrics | None:
    """Real error of `localizer/estimate` against `world/truth` per tick; None when either is absent."""
    from recorder.reader import RunReader

    reader = RunReader(run_dir, quiet=True)
    truth: dict[int, tuple[float, float]] = {}
    errors: list[tuple[int, float, bool]] = []
    collisions = 0
    for record in reader.ticks():
        writes = dict(record.writes)
        decoded = {k: reader_value(writes[k]) for k in ("world/truth", "localizer/estimate", "world/collisions")
                   if k in writes}
        if "world/truth" in decoded:
            pose = decoded["world/truth"]["pose"]
            truth[record.tick] = (float(pose[0]), float(pose[1]))
        if "world/collisions" in decoded:
            collisions = int(decoded["world/collisions"]["count"])
        estimate = decoded.get("localizer/estimate")
        # The estimate at tick k is made from the sensing of tick k-1 (Jacobi): compare with that truth.
        if estimate is not None and record.tick - 1 in truth:
            x, y = truth[record.tick - 1]
            error = math.hypot(estimate["x_m"] - x, estimate["y_m"] - y)
            errors.append((record.tick, error, bool(estimate["localized"])))
    if not errors:
        return None
    first = next((tick for tick, _, localized in errors if localized), None)
    after = [error for tick, error, _ in errors if first is not None and tick >= first]
    return LocalizationMetrics(len(errors), first, errors[-1][1], sum(after) / len(after) if after else None,
                               max(after) if after else None, collisions)


def reader_value(payload: bytes):
    from bus.codec import Envelope
    return Envelope.decode(payload).v


def plan_summary(run_dir: str | Path) -> list[dict] | None:
    """Every `deliberative/plan` of a recording: {tick, request_id, status, length_m, expanded_cells,
    waypoints, preplanned, fallback}; None when the run has no deliberative role's plans."""
    from recorder.reader import RunReader

    plans = []
    for record in RunReader(run_dir, quiet=True).ticks():
        writes = dict(record.writes)
        if "deliberative/plan" in writes:
            plan = reader_value(writes["deliberative/plan"])
            plans.append({"tick": record.tick, "request_id": plan["request_id"], "status": plan["status"],
                          "length_m": plan["length_m"], "expanded_cells": plan["expanded_cells"],
                          "waypoints": len(plan["waypoints_m"]), "preplanned": plan["preplanned"],
                          "fallback": plan["fallback"]})
    return plans or None

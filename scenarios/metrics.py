"""Metrics that need the ground truth, computed from a recording (never by a control role)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np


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


@dataclass(frozen=True)
class NavigationMetrics:
    """What the control stack did, from a recording: goals reached (tick and the true distance to the goal in
    metres), plan requests by reason, map changes (edits the functional layer made), collisions, last state."""

    goals_reached: tuple[tuple[int, float], ...]
    plan_requests: dict[str, int]
    map_changes: int
    collisions: int
    final_state: str
    final_reason: str


def navigation_metrics(run_dir: str | Path) -> NavigationMetrics | None:
    """The functional layer's record of a run (None when the run has no `functional/state`)."""
    from recorder.reader import RunReader

    truth: tuple[float, float] | None = None
    reached: list[tuple[int, float]] = []
    requests: dict[str, int] = {}
    map_changes = collisions = 0
    state = None
    for record in RunReader(run_dir, quiet=True).ticks():
        writes = dict(record.writes)
        if "world/collisions" in writes:
            collisions = int(reader_value(writes["world/collisions"])["count"])
        if "functional/plan_request" in writes:
            reason = str(reader_value(writes["functional/plan_request"])["reason"])
            requests[reason] = requests.get(reason, 0) + 1
        if "functional/map_updates" in writes:
            map_changes = len(reader_value(writes["functional/map_updates"])["ops"])
        if "functional/state" in writes:
            new = reader_value(writes["functional/state"])
            entered = state is None or (new["state"], new["reason"], new["since_tick"]) != \
                (state["state"], state["reason"], state["since_tick"])
            if entered and new["reason"] == "goal_reached" and truth is not None and state is not None \
                    and state["goal_m"] is not None:
                goal = state["goal_m"]
                reached.append((record.tick, math.hypot(truth[0] - goal[0], truth[1] - goal[1])))
            state = new
        if "world/truth" in writes:   # after the state: the state at tick k saw the world of tick k-1
            pose = reader_value(writes["world/truth"])["pose"]
            truth = (float(pose[0]), float(pose[1]))
    if state is None:
        return None
    return NavigationMetrics(tuple(reached), dict(sorted(requests.items())), map_changes, collisions,
                             str(state["state"]), str(state["reason"]))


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


def plan_timings(run_dir: str | Path, scenario, role: str = "deliberative") -> list[dict] | None:
    """The planning wall time of every recorded plan, timed again after the run (wall time never enters
    a recording): a fresh instance of the scenario's planning role steps through the recorded inputs at
    the ticks it ran. Returns [{tick, request_id, wall_ms, same}] (same: it wrote the recorded bytes), or
    None when the scenario has no such role or the recording no plan."""
    import time

    from bus.codec import encode_value
    from bus.participant import Context, Entry, Snapshot
    from bus.r250 import stream_for
    from recorder.reader import RunReader
    from scenarios.loader import import_impl

    if role not in scenario.role_names:
        return None
    spec = scenario.role(role)
    planner = import_impl(spec.impl, str(scenario.path), f"roles.{role}.impl")()
    planner.setup(Context(role, scenario, spec.params, stream_for(scenario.seed, role), scenario.dt_s, scenario.seed))
    entries: dict = {}
    out = []
    for record in RunReader(run_dir, quiet=True).ticks():
        writes = dict(record.writes)
        recorded = writes.get(f"{role}/plan")
        due = any(key in entries and entries[key].tick == record.tick - 1 for key in planner.wakes_on)
        if due:
            snapshot = Snapshot(role, record.tick, frozenset(planner.reads), dict(entries))
            started = time.perf_counter()
            result = planner.step(record.tick, snapshot)
            wall_ms = 1000 * (time.perf_counter() - started)
            if recorded is not None:
                same = "plan" in result and encode_value(result["plan"]) == encode_value(reader_value(recorded))
                out.append({"tick": record.tick, "request_id": reader_value(recorded)["request_id"],
                            "wall_ms": wall_ms, "same": same})
        for key in planner.reads:
            if key in writes:
                entries[key] = Entry(reader_value(writes[key]), record.tick, 0)
    return out or None


def plan_report(run_dir: str | Path, scenario) -> list[dict] | None:
    """plan_summary with each plan's wall time (plan_timings) as `wall_ms`; the wall times also go to
    the run.json sidecar as `planning`: [{tick, request_id, wall_ms, same}]. None without a
    `deliberative` role or plans."""
    import json

    if "deliberative" not in scenario.role_names:          # no planner: do not read the recording again
        return None
    plans = plan_summary(run_dir)
    if plans is None:
        return None
    timings = plan_timings(run_dir, scenario) or []
    by_tick = {t["tick"]: t for t in timings}
    for plan in plans:
        plan["wall_ms"] = by_tick[plan["tick"]]["wall_ms"] if plan["tick"] in by_tick else None
    sidecar = Path(run_dir) / "run.json"
    try:
        facts = json.loads(sidecar.read_text())
    except (OSError, ValueError):
        facts = {}
    facts["planning"] = timings
    sidecar.write_text(json.dumps(facts, indent=1))
    return plans


@dataclass(frozen=True)
class NavigationTrace:
    """Per tick of a recording (arrays of length n, one row per recorded tick): `tick`; `true_m` (n, 3) the
    world's true pose x, y, theta written at that tick; `estimate_m` (n, 3) the localizer's estimate and
    `localized` (n,) its flag; `state` (n,) the functional state, `reason` (n,) why it entered it,
    `goal_index` (n,) the goal pursued (-1 none); `collisions` (n,) the world's count so far. Values not
    written at a tick repeat the last one (NaN, "" or -1 before the first)."""

    tick: np.ndarray
    true_m: np.ndarray
    estimate_m: np.ndarray
    localized: np.ndarray
    state: np.ndarray
    reason: np.ndarray
    goal_index: np.ndarray
    collisions: np.ndarray

    def error_m(self) -> np.ndarray:
        """(n,) the estimate's position error in metres against the truth it was made from: the estimate at
        tick k comes from the sensing of tick k-1 (Jacobi), so it is compared with the truth of row k-1
        (NaN in row 0)."""
        previous = np.vstack([np.full((1, 3), np.nan), self.true_m[:-1]])
        return np.hypot(self.estimate_m[:, 0] - previous[:, 0], self.estimate_m[:, 1] - previous[:, 1])

    def entered(self, state: str, reason: str | None = None) -> list[int]:
        """Row indices where the functional state becomes `state` (with `reason`, when given)."""
        out = []
        for i in range(len(self.tick)):
            changed = i == 0 or self.state[i] != self.state[i - 1] or self.reason[i] != self.reason[i - 1]
            if changed and self.state[i] == state and (reason is None or self.reason[i] == reason):
                out.append(i)
        return out


def navigation_trace(run_dir: str | Path) -> NavigationTrace:
    """The NavigationTrace of a recorded run (world/truth, localizer/estimate, functional/state)."""
    from recorder.reader import RunReader

    true = [math.nan] * 3
    estimate = [math.nan] * 3
    localized, state, reason, goal, collisions = False, "", "", -1, 0
    rows: list[tuple] = []
    for record in RunReader(run_dir, quiet=True).ticks():
        writes = dict(record.writes)
        if "world/truth" in writes:
            true = [float(v) for v in reader_value(writes["world/truth"])["pose"]]
        if "world/collisions" in writes:
            collisions = int(reader_value(writes["world/collisions"])["count"])
        if "localizer/estimate" in writes:
            e = reader_value(writes["localizer/estimate"])
            estimate, localized = [float(e["x_m"]), float(e["y_m"]), float(e["theta_rad"])], bool(e["localized"])
        if "functional/state" in writes:
            s = reader_value(writes["functional/state"])
            state, reason, goal = str(s["state"]), str(s["reason"]), int(s["goal_index"])
        rows.append((record.tick, *true, *estimate, localized, state, reason, goal, collisions))
    columns = list(zip(*rows)) if rows else [()] * 12
    return NavigationTrace(tick=np.array(columns[0], dtype=np.int64),
                           true_m=np.array(columns[1:4], dtype=np.float64).T.reshape(-1, 3),
                           estimate_m=np.array(columns[4:7], dtype=np.float64).T.reshape(-1, 3),
                           localized=np.array(columns[7], dtype=bool), state=np.array(columns[8], dtype=str),
                           reason=np.array(columns[9], dtype=str), goal_index=np.array(columns[10], dtype=np.int64),
                           collisions=np.array(columns[11], dtype=np.int64))

"""The `functional` role (thesis §6.2.5): the automaton of Tab. 6.1, MMAA, MIDA and MMPT over the blackboard.

Params of `[roles.functional]` (docs/scenario-format.md): `goals = [[x, y], ...]` visited in order
(operator goals from `director/events` are appended), the tolerances and timeouts of the automaton,
the MMAA thresholds (layers.mmaa.MMAAConfig) and the keys it reads. Entries: `state`, `target`,
`region`, `plan_request`, `map_updates`, `mmaa` and `dropped` (docs/control-keys.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

import numpy as np

from bus import detmath
from bus.errors import ScenarioError
from bus.participant import Context, Participant, Snapshot
from layers.automaton import FOLLOWING, PLAN_FAILURES, REVERSING, STOPPED, Inputs, Mode, behaviours, transition
from layers.mida import TargetIndicator
from layers.mmaa import ChangeMonitor, MMAAConfig
from layers.mmpt import RegionMonitor
from localizer.config import sensor_layout
from maps.scenario import load_maps
from scenarios.robot import Fields, robot_config

KEYS = {"estimate_key": "localizer/estimate", "filtered_key": "localizer/filtered", "plan_key": "deliberative/plan",
        "ranges_key": "world/ranges", "events_key": "director/events"}
PLAN_STATUSES = ("ok",) + PLAN_FAILURES
_MMAA_INTS = {"life_readings", "commit_every", "min_hits", "min_cluster_points", "confirm_readings",
              "carve_misses", "removal_evidence"}


@dataclass(frozen=True)
class FunctionalConfig:
    """The role's params. Lengths in metres, angles in radians, times in seconds."""

    goals_m: tuple[tuple[float, float], ...] = ()
    goal_tolerance_m: float = 0.05
    goal_margin_m: float = 0.0
    waypoint_tolerance_m: float = 0.05
    reverse_above_rad: float = math.radians(120.0)
    ahead_below_rad: float = math.radians(45.0)
    imminent_collision_m: float = 0.035
    front_half_angle_rad: float = math.radians(45.0)
    collision_s: float = 1.0
    no_progress_s: float = 8.0
    progress_m: float = 0.03
    max_reverse_s: float = 6.0
    plan_timeout_s: float = 10.0
    lost_after_s: float = 1.0
    mmaa: MMAAConfig = MMAAConfig()
    keys: tuple[tuple[str, str], ...] = tuple(KEYS.items())

    def key(self, name: str) -> str:
        return dict(self.keys)[name]


def _point(file: str, field: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2 or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in value):
        raise ScenarioError(file, field, f"{value!r} is not a point [x_m, y_m]", "write [1.15, 0.68]")
    return float(value[0]), float(value[1])


def parse_config(file: str, params: Mapping[str, Any]) -> FunctionalConfig:
    """`[roles.functional]` -> FunctionalConfig; raises ScenarioError naming the field."""
    base = FunctionalConfig()
    mmaa_names = {f.name for f in fields(MMAAConfig)}
    plain = {"goal_tolerance_m", "waypoint_tolerance_m", "imminent_collision_m", "collision_s", "no_progress_s",
             "progress_m", "max_reverse_s", "plan_timeout_s", "lost_after_s"}
    angles = {"reverse_above", "ahead_below", "front_half_angle"}
    allowed = {"goals", "goal_margin_m"} | plain | {f"{a}_deg" for a in angles} | {f"{a}_rad" for a in angles} | mmaa_names | set(KEYS)
    t = Fields(file, "roles.functional", params, allowed)
    goals = params.get("goals", ())
    if not isinstance(goals, (list, tuple)):
        raise ScenarioError(file, "roles.functional.goals", "must be a list of [x, y]", "write goals = [[1.0, 2.0]]")
    goals_m = tuple(_point(file, f"roles.functional.goals[{i}]", g) for i, g in enumerate(goals))
    values: dict[str, Any] = {name: t.number(name, getattr(base, name), positive=True) for name in plain}
    values["goal_margin_m"] = t.number("goal_margin_m", base.goal_margin_m, non_negative=True)
    if values["goal_margin_m"] >= values["goal_tolerance_m"]:
        raise ScenarioError(file, "roles.functional.goal_margin_m", "must be below goal_tolerance_m",
                            "e.g. goal_tolerance_m = 0.05, goal_margin_m = 0.02")
    for a in angles:
        values[f"{a}_rad"] = t.angle(a, getattr(base, f"{a}_rad"), positive=True, limit_rad=math.pi)
    if values["ahead_below_rad"] >= values["reverse_above_rad"]:
        raise ScenarioError(file, "roles.functional.ahead_below_deg", "must be below reverse_above_deg",
                            "e.g. ahead_below_deg = 45, reverse_above_deg = 120")
    mmaa = {}
    for f in fields(MMAAConfig):
        default = getattr(MMAAConfig(), f.name)
        if f.name in _MMAA_INTS:
            mmaa[f.name] = t.integer(f.name, default, minimum=1)
        elif f.name == "wall_thickness_m":
            mmaa[f.name] = t.number(f.name, default, non_negative=True)
        else:
            mmaa[f.name] = t.number(f.name, default, positive=True)
    keys = []
    for name, default in KEYS.items():
        key = params.get(name, default)
        if not isinstance(key, str) or key.count("/") != 1:
            raise ScenarioError(file, f"roles.functional.{name}", f"{key!r} is not a 'role/entry' key",
                                f"write {name} = \"{default}\"")
        keys.append((name, key))
    return replace(base, goals_m=goals_m, mmaa=MMAAConfig(**mmaa), keys=tuple(keys), **values)


def _finite_float(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    value = float(value)
    return value if math.isfinite(value) else None


class Functional(Participant):
    """The functional layer (`impl = "layers.functional:Functional"`), period 1. See the module docstring."""

    role = "functional"
    period = 1
    reads = tuple(KEYS.values())

    @classmethod
    def check(cls, scenario: Any, spec: Any) -> None:
        file = str(scenario.path)
        parse_config(file, spec.params)
        sensor_layout(file, robot_config(scenario))
        load_maps(scenario)

    def setup(self, ctx: Context) -> None:
        file = str(ctx.scenario.path)
        self.config = parse_config(file, ctx.params)
        self.reads = tuple(self.config.key(name) for name in KEYS)
        self.layout = sensor_layout(file, robot_config(ctx.scenario))
        self.front = np.abs(detmath.wrap_angle(self.layout.yaw_rad)) <= self.config.front_half_angle_rad
        maps = load_maps(ctx.scenario)
        self.regions = RegionMonitor(maps.regions, maps.topology)
        self.dt_s = ctx.dt_s
        self.mmaa = ChangeMonitor(self.config.mmaa, maps.plan.walls)
        self.mida = TargetIndicator(self.config.waypoint_tolerance_m)
        self.goals: list[tuple[float, float]] = list(self.config.goals_m)
        self.goal_index = 0
        self.mode = Mode(STOPPED, "initial")
        self.since_tick = 0
        self.started = False
        self.request_id = 0
        self.request_tick = 0
        self.plan_status: str | None = None
        self.close_ticks = 0
        self.best_remaining_m = math.inf
        self.progress_tick = 0
        self.reverse_tick = 0
        self.region: dict | None = None
        self.failed_cycles = 0
        self.dropped = 0

    # --- reading the blackboard ---------------------------------------------------------------
    def _estimate(self, entry: Any) -> tuple[float, float, float, bool] | None:
        if entry is None:
            return None
        try:
            x, y, theta = (_finite_float(entry[k]) for k in ("x_m", "y_m", "theta_rad"))
            localized = entry["localized"]
        except (KeyError, TypeError):
            self.dropped += 1
            return None
        if x is None or y is None or theta is None or not isinstance(localized, bool):
            self.dropped += 1
            return None
        return x, y, theta, localized

    @staticmethod
    def _rule_failed(entry: Any) -> bool:
        """The localized rule failed in this estimate's cycle (its streak is 0); a streak still growing back
        after one failure (not yet `localized`) is not a failure. An entry without the streak counts as one."""
        try:
            streak = entry["cycles_localized"]
        except (KeyError, TypeError):
            return True
        return isinstance(streak, bool) or not isinstance(streak, int) or streak <= 0

    def _plan(self, entry: Any) -> tuple[str, np.ndarray] | None:
        """The plan answering the current request: (status, (k, 2) waypoints), None for another or a bad one."""
        if entry is None:
            return None
        try:
            request_id, status = entry["request_id"], entry["status"]
            waypoints = np.asarray(entry["waypoints_m"], dtype=np.float64)
        except (KeyError, TypeError, ValueError):
            self.dropped += 1
            return None
        if not isinstance(request_id, int) or isinstance(request_id, bool) or status not in PLAN_STATUSES:
            self.dropped += 1
            return None
        if request_id != self.request_id:
            return None
        if status == "ok" and (waypoints.ndim != 2 or waypoints.shape[0] < 1 or waypoints.shape[1] != 2
                               or not np.all(np.isfinite(waypoints))):
            self.dropped += 1
            return None
        return status, waypoints.reshape(-1, 2) if status == "ok" else np.zeros((0, 2))

    def _ranges(self, entry: Any) -> np.ndarray | None:
        if entry is None:
            return None
        try:
            ranges = np.asarray(entry["ranges_m"], dtype=np.float64).reshape(-1)
        except (KeyError, TypeError, ValueError):
            self.dropped += 1
            return None
        if ranges.shape[0] != self.layout.n_sensors:
            self.dropped += 1
            return None
        return ranges

    def _filtered(self, entry: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        if entry is None:
            return None
        try:
            sensors = np.asarray(entry["sensors"]).reshape(-1)
            readings = np.asarray(entry["readings_m"], dtype=np.float64).reshape(-1)
            points = np.asarray(entry["points"], dtype=np.float64).reshape(-1, 2)
            longer = np.asarray(entry["longer"]).reshape(-1)
        except (KeyError, TypeError, ValueError):
            self.dropped += 1
            return None
        k = sensors.shape[0]
        shapes_ok = readings.shape[0] == k and points.shape[0] == k and longer.shape[0] == k
        types_ok = longer.dtype == bool and (k == 0 or np.issubdtype(sensors.dtype, np.integer))
        if not (shapes_ok and types_ok) or (k and (sensors.min() < 0 or sensors.max() >= self.layout.n_sensors)) \
                or not (np.all(np.isfinite(points)) and np.all(np.isfinite(readings))):
            self.dropped += 1
            return None
        return sensors.astype(np.int64), readings, points, longer

    def _operator_goals(self, entry: Any) -> None:
        if not isinstance(entry, (list, tuple)):
            self.dropped += entry is not None
            return
        for event in entry:
            if not isinstance(event, Mapping) or event.get("action") != "goal":
                continue
            goal = event.get("goal_m")
            ok = isinstance(goal, (list, tuple, np.ndarray)) and len(goal) == 2
            xy = [_finite_float(v) for v in goal] if ok else [None]
            if not ok or None in xy:
                self.dropped += 1
                continue
            self.goals.append((xy[0], xy[1]))

    # --- the tick -----------------------------------------------------------------------------
    def step(self, tick: int, bb: Snapshot) -> dict[str, Any]:
        c = self.config
        if bb.changed(c.key("events_key")):
            self._operator_goals(bb.get(c.key("events_key")))
        estimate = self._estimate(bb.get(c.key("estimate_key")))
        localized = estimate is not None and estimate[3]
        if localized:
            self.failed_cycles = 0
        elif bb.changed(c.key("estimate_key")) and self._rule_failed(bb.get(c.key("estimate_key"))):
            self.failed_cycles += 1
        holding = self.mode.state in (FOLLOWING, REVERSING) and \
            self.failed_cycles < round(c.lost_after_s / self.dt_s)
        ranges = self._ranges(bb.get(c.key("ranges_key"))) if bb.changed(c.key("ranges_key")) else None
        out: dict[str, Any] = {}
        if localized:
            self._monitor(estimate, bb, ranges)
            out["mmaa"] = self.mmaa.entry()
        plan = self._plan(bb.get(c.key("plan_key")))
        plan_new = plan is not None and self.plan_status is None and self.mode.state in (FOLLOWING, REVERSING)
        if plan_new:
            self.plan_status = plan[0]
            if plan[0] == "ok":
                self.mida.follow(plan[1], self.request_id)
                self._reset_progress(tick)
        if estimate is not None and self.mida.has_plan:
            self.mida.update(estimate[0], estimate[1])
        version = self.mmaa.version
        inputs = self._inputs(tick, estimate, localized or holding, ranges, plan_new)
        decision = transition(self.mode, inputs)
        if decision.next_goal:
            self.goal_index += 1
            self.mmaa.commit()                      # the plan ended: what MMAA holds enters the map
        if decision.request is not None:
            if decision.request != "map_changed":
                self.mmaa.commit()
            out["plan_request"] = self._request(tick, estimate, decision.request)
        if decision.mode.state not in (FOLLOWING, REVERSING):
            self.mida.clear()
            self.plan_status = None
        if decision.mode != self.mode:
            if decision.mode.reason == "lost":
                self.mmaa.forget()                  # placed from a pose now known to be wrong
            if decision.mode.state == REVERSING:
                self.reverse_tick = tick
            if self.mode.state == REVERSING:
                self._reset_progress(tick)
            self.mode, self.since_tick = decision.mode, tick
        if self.mmaa.version != version or tick == 0:
            out["map_updates"] = self.mmaa.map_updates()
        out["state"] = self._state_entry()
        out["target"] = self.mida.entry()
        if estimate is not None:
            region = self.regions.entry(estimate[0], estimate[1])
            if region != self.region:
                self.region = region
                out["region"] = region
        out["dropped"] = int(self.dropped)
        self.started = True
        return out

    def _monitor(self, estimate: tuple, bb: Snapshot, ranges: np.ndarray | None) -> None:
        """MMAA's reading of this tick: the filtered points, and free space along every sensor."""
        x, y, theta = estimate[:3]
        s, c = detmath.sincos(theta)                # localizer.sensor_model.sensor_origins for one pose
        lx, ly = self.layout.x_m, self.layout.y_m
        origins = np.column_stack([x + c * lx - s * ly, y + s * lx + c * ly])
        if bb.changed(self.config.key("filtered_key")):
            filtered = self._filtered(bb.get(self.config.key("filtered_key")))
            if filtered is not None:
                sensors, readings, points, longer = filtered
                self.mmaa.observe(points, longer, origins[sensors], self.layout.max_m[sensors], readings)
        if ranges is not None:
            sin_a, cos_a = detmath.sincos(theta + self.layout.yaw_rad)
            direction = np.column_stack([cos_a, sin_a])
            usable = np.isfinite(ranges)
            self.mmaa.carve(origins[usable], direction[usable], ranges[usable], self.layout.max_m[usable],
                            self.layout.aperture_rad[usable])

    def _inputs(self, tick: int, estimate: tuple | None, localized: bool, ranges: np.ndarray | None,
                plan_new: bool) -> Inputs:
        c = self.config
        goal = self.goals[self.goal_index] if self.goal_index < len(self.goals) else None
        pursuing = self.mode.state in (FOLLOWING, REVERSING) and goal is not None and estimate is not None
        reached = behind = ahead = blocked = changed = False
        if pursuing:
            x, y, theta = estimate[:3]
            dx, dy = goal[0] - x, goal[1] - y
            reached = math.sqrt(dx * dx + dy * dy) <= c.goal_tolerance_m - c.goal_margin_m
            target = self.mida.target_m
            if target is not None:
                bearing = abs(float(detmath.wrap_angle(detmath.atan2(target[1] - y, target[0] - x) - theta)))
                behind, ahead = bearing > c.reverse_above_rad, bearing < c.ahead_below_rad
                blocked = self._blocked(tick, x, y, ranges)
                if self.mmaa.near_path(self.mida.remaining_path_m(x, y)):
                    changed = self.mmaa.commit()
        overdue = self.plan_status is None and tick - self.request_tick > round(c.plan_timeout_s / self.dt_s)
        return Inputs(starting=not self.started, localized=localized, goal_left=goal is not None,
                      plan_status=self.plan_status, plan_new=plan_new, plan_overdue=overdue, goal_reached=reached,
                      target_behind=behind, target_ahead=ahead, blocked=blocked, map_changed=changed)

    def _blocked(self, tick: int, x: float, y: float, ranges: np.ndarray | None) -> bool:
        """A collision imminent for collision_s in a row (going forwards), no progress along the plan for
        no_progress_s, or reversing for longer than max_reverse_s."""
        c = self.config
        if self.mode.state == REVERSING:
            return tick - self.reverse_tick > round(c.max_reverse_s / self.dt_s)
        if ranges is not None:
            close = bool((np.where(np.isfinite(ranges), ranges, np.inf)[self.front] < c.imminent_collision_m).any())
            self.close_ticks = self.close_ticks + 1 if close else 0
        remaining = self._remaining_m(x, y)
        if remaining < self.best_remaining_m - c.progress_m:
            self.best_remaining_m, self.progress_tick = remaining, tick
        return (self.close_ticks >= round(c.collision_s / self.dt_s)
                or tick - self.progress_tick > round(c.no_progress_s / self.dt_s))

    def _remaining_m(self, x: float, y: float) -> float:
        path = self.mida.remaining_path_m(x, y)
        d = np.diff(path, axis=0)
        return float(np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]).sum())

    def _reset_progress(self, tick: int) -> None:
        self.best_remaining_m, self.progress_tick, self.close_ticks = math.inf, tick, 0

    def _request(self, tick: int, estimate: tuple | None, reason: str) -> dict:
        self.request_id += 1
        self.request_tick = tick
        self.plan_status = None
        self.mida.clear()
        self._reset_progress(tick)
        goal = self.goals[self.goal_index]
        start = [estimate[0], estimate[1]] if estimate is not None else [math.nan, math.nan]
        return {"request_id": self.request_id, "start_m": np.array(start, dtype=np.float64),
                "goal_m": np.array(goal, dtype=np.float64), "reason": reason}

    def _state_entry(self) -> dict:
        goal = self.goals[self.goal_index] if self.goal_index < len(self.goals) else None
        return {"state": self.mode.state, "behaviours": behaviours(self.mode, self.mida.has_plan),
                "goal_index": self.goal_index if goal is not None else -1,
                "goal_m": None if goal is None else np.array(goal, dtype=np.float64),
                "reason": self.mode.reason, "since_tick": int(self.since_tick)}

    # --- checkpoint ---------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        return {"goals": [list(g) for g in self.goals], "goal_index": self.goal_index,
                "mode": [self.mode.state, self.mode.reason], "since_tick": self.since_tick, "started": self.started,
                "request_id": self.request_id, "request_tick": self.request_tick, "plan_status": self.plan_status,
                "close_ticks": self.close_ticks, "best_remaining_m": self.best_remaining_m,
                "progress_tick": self.progress_tick, "reverse_tick": self.reverse_tick, "region": self.region,
                "failed_cycles": self.failed_cycles,
                "dropped": self.dropped, "waypoints": self.mida.waypoints_m, "waypoint_index": self.mida.index,
                "plan_request_id": self.mida.request_id, "mmaa": self.mmaa.state()}

    def restore(self, state: dict[str, Any]) -> None:
        self.goals = [(float(g[0]), float(g[1])) for g in state["goals"]]
        self.goal_index = int(state["goal_index"])
        self.mode = Mode(str(state["mode"][0]), str(state["mode"][1]))
        self.since_tick, self.started = int(state["since_tick"]), bool(state["started"])
        self.request_id, self.request_tick = int(state["request_id"]), int(state["request_tick"])
        self.plan_status = state["plan_status"]
        self.close_ticks, self.best_remaining_m = int(state["close_ticks"]), float(state["best_remaining_m"])
        self.progress_tick, self.reverse_tick = int(state["progress_tick"]), int(state["reverse_tick"])
        self.region = None if state["region"] is None else dict(state["region"])
        self.dropped = int(state["dropped"])
        self.failed_cycles = int(state["failed_cycles"])
        self.mida.waypoints_m = np.array(state["waypoints"], dtype=np.float64).reshape(-1, 2)
        self.mida.index, self.mida.request_id = int(state["waypoint_index"]), int(state["plan_request_id"])
        self.mmaa.restore(state["mmaa"])

"""The `vital` role: COHBRA's reactive layer — the five behaviours and the arbiter (thesis §6.2.4).

Reads (each key a param, today's names the defaults, so a second robot's stack can be wired to its own):

* `world/ranges` (`ranges_key`) `{ranges_m (n_sensors,)}` — the real sensors; never `world/truth`;
* `localizer/estimate` (`estimate_key`) `{x_m, y_m, theta_rad, ...}` — the pose GoToTarget and Reverse use;
* `functional/state` (`state_key`) `{behaviours: [name, ...], ...}` — the behaviours the arbiter enables
  (`stop`, `wander`, `avoid`, `goto`, `reverse`), every other one inhibited;
* `functional/target` (`target_key`) `{target_m [x, y] or nil, waypoint_index, request_id, final}`.

Writes every tick `command` (the world's `vital/command`: `drive` for Ackermann, `wheels` for
differential, `stop`), `behaviours` `{active: [name], vectors: {name: [x, y]}, fused: [x, y],
speed_mps}` (vectors in the map frame, rotated by the estimated heading; unit or zero) and `dropped`
(the number of malformed entries ignored so far). Before `functional/state` is written, while it is
malformed, without valid readings, or with `goto`/`reverse` enabled but no estimate or target, the
robot stops. Random numbers: Wander's two uniforms (heading, duration) at each renewal, nothing else.
Params of `[roles.vital]`: docs/scenario-format.md; the scripted driver's own (`path`, `script`, ...)
may stand beside them and are left to it.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from bus.errors import ScenarioError
from bus.keys import GROUND_TRUTH_KEYS, split_key
from bus.participant import Context, Participant
from layers.arbiter import BEHAVIOURS, Arbiter, ArbiterParams, Decision, Target
from layers.behaviours import Pose, Reverse, ReverseParams, SensorRing, Wander, WanderParams
from scenarios.robot import Fields, RobotConfig, robot_config

KEY_DEFAULTS = {"ranges_key": "world/ranges", "estimate_key": "localizer/estimate",
                "state_key": "functional/state", "target_key": "functional/target"}
_NUMBERS = ("cruise_speed_mps", "min_speed_frac", "slow_down_m", "stop_m", "influence_m", "repulsion_gain",
            "avoid_weight", "steer_gain", "turn_gain_per_s", "max_turn_rate_rad_s", "arrive_m", "wander_min_s",
            "wander_max_s", "reverse_speed_mps", "reverse_clearance_m",
            "backoff_m")
_ANGLES = ("front_sector", "avoid_sector", "wander_turn", "reverse_ahead")
_PARAMS = set(_NUMBERS) | set(KEY_DEFAULTS) | {f"{a}_{u}" for a in _ANGLES for u in ("deg", "rad")}
#: The scripted driver's fields (layers.scripted), the role's other implementation: a table written for it
#: is valid here too (and ignored), so a run can be hot-swapped from the scripted tour to the behaviours.
SCRIPTED_DRIVER_PARAMS = frozenset({"script", "path", "speed_mps", "cyclic"})


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def parse_params(file: str, params: Any, robot: RobotConfig, dt_s: float):
    """`[roles.vital]` -> (ArbiterParams, WanderParams, ReverseParams, keys {param: 'role/entry'}).

    Defaults scale with the robot: L = length_m; cruise min(max_speed, L per second), slow_down 2 L,
    stop L / 4, influence 2.5 L, arrive L / 2. Raises ScenarioError."""
    t = Fields(file, "roles.vital", params, _PARAMS | SCRIPTED_DRIVER_PARAMS)
    length = robot.length_m
    cruise = t.number("cruise_speed_mps", min(robot.max_speed_mps, length * 1.0), positive=True)
    if cruise > robot.max_speed_mps:
        raise ScenarioError(file, t.field("cruise_speed_mps"), f"{cruise:g} m/s exceeds the robot's max_speed_mps "
                            f"{robot.max_speed_mps:g}", "lower it or raise [robot].max_speed_mps")
    stop_m = t.number("stop_m", length / 4, positive=True)
    slow_m = t.number("slow_down_m", 2 * length, positive=True)
    if slow_m <= stop_m:
        raise ScenarioError(file, t.field("slow_down_m"), f"{slow_m:g} m is not beyond stop_m {stop_m:g} m",
                            "give slow_down_m > stop_m")
    frac = t.number("min_speed_frac", 0.25, positive=True)
    if frac > 1.0:
        raise ScenarioError(file, t.field("min_speed_frac"), f"{frac:g} is above 1", "give a fraction in (0, 1]")
    wander_min = t.number("wander_min_s", 2.0, positive=True)
    wander_max = t.number("wander_max_s", 6.0, positive=True)
    if wander_max < wander_min:
        raise ScenarioError(file, t.field("wander_max_s"), f"{wander_max:g} s is below wander_min_s {wander_min:g} s",
                            "give wander_min_s <= wander_max_s")
    if wander_min < dt_s:
        raise ScenarioError(file, t.field("wander_min_s"), f"{wander_min:g} s is shorter than a tick ({dt_s:g} s)",
                            "lengthen it")
    reverse_speed = t.number("reverse_speed_mps", cruise / 2, positive=True)
    if reverse_speed > robot.max_speed_mps:
        raise ScenarioError(file, t.field("reverse_speed_mps"), f"{reverse_speed:g} m/s exceeds max_speed_mps",
                            "lower it")
    rear_clearance = t.number("reverse_clearance_m", length / 2, positive=True)
    width = robot.axle_m if robot.kind == "differential" else robot.width_m
    arbiter = ArbiterParams(
        kind=robot.kind, wheelbase_m=robot.wheelbase_m, max_steer_rad=robot.max_steer_rad, axle_m=robot.axle_m,
        cruise_speed_mps=cruise, min_speed_frac=frac, slow_down_m=slow_m, stop_m=stop_m,
        front_rad=t.angle("front_sector", math.radians(30.0), positive=True, limit_rad=math.pi),
        influence_m=t.number("influence_m", 2.5 * length, positive=True),
        repulsion_gain=t.number("repulsion_gain", 1.0, positive=True),
        avoid_sector_rad=t.angle("avoid_sector", math.radians(90.0), positive=True, limit_rad=math.pi),
        avoid_weight=t.number("avoid_weight", 2.0, positive=True),
        steer_gain=t.number("steer_gain", 1.0, positive=True),
        turn_gain_per_s=t.number("turn_gain_per_s", 2.0, positive=True),
        max_turn_rate_rad_s=t.number("max_turn_rate_rad_s", 2 * cruise / width, positive=True),
        arrive_m=t.number("arrive_m", length / 2, positive=True),
        backoff_m=t.number("backoff_m", length, positive=True),
        rear_clearance_m=rear_clearance, backoff_speed_mps=reverse_speed)
    wander = WanderParams(t.angle("wander_turn", math.radians(90.0), positive=True, limit_rad=math.pi),
                          wander_min, wander_max)
    reverse = ReverseParams(t.angle("reverse_ahead", math.radians(20.0), positive=True, limit_rad=math.pi / 2),
                            reverse_speed, rear_clearance)
    keys = {}
    for name, default in KEY_DEFAULTS.items():
        key = params.get(name, default)
        try:
            split_key(key if isinstance(key, str) else "")
        except ValueError:
            raise ScenarioError(file, t.field(name), f"{key!r} is not a blackboard key 'role/entry'",
                                f"write {name} = \"{default}\"") from None
        if key in GROUND_TRUTH_KEYS:
            raise ScenarioError(file, t.field(name), f"{key!r} is the world's ground truth, which a control "
                                "role may not read", f"write {name} = \"{default}\"")
        keys[name] = key
    if not robot.sensors:
        raise ScenarioError(file, "sensors", "the vital layer needs range sensors", "add [sensors] ring = 16")
    return arbiter, wander, reverse, keys


class Malformed(ValueError):
    """An entry another role wrote that this one cannot use."""


def _behaviours_of(value: Any) -> frozenset[str]:
    if not isinstance(value, dict) or not isinstance(value.get("behaviours"), (list, tuple)):
        raise Malformed("no behaviours list")
    names = value["behaviours"]
    if not all(isinstance(n, str) and n in BEHAVIOURS for n in names):
        raise Malformed(f"behaviours are among {BEHAVIOURS}")
    return frozenset(names)


def _target_of(value: Any) -> Target | None:
    """A functional/target value -> Target, or None when it says there is no target."""
    if not isinstance(value, dict) or "target_m" not in value or not isinstance(value.get("final", False), bool):
        raise Malformed("target_m and final expected")
    where = value["target_m"]
    if where is None:
        return None
    if isinstance(where, np.ndarray):
        where = where.tolist()
    if not isinstance(where, (list, tuple)) or len(where) != 2 or not all(_finite(v) for v in where):
        raise Malformed("target_m is [x_m, y_m]")
    return Target(float(where[0]), float(where[1]), bool(value.get("final", False)))


def _pose_of(value: Any) -> Pose:
    if not isinstance(value, dict) or not all(_finite(value.get(k)) for k in ("x_m", "y_m", "theta_rad")):
        raise Malformed("x_m, y_m, theta_rad expected")
    return Pose.of(float(value["x_m"]), float(value["y_m"]), float(value["theta_rad"]))


def _ranges_of(value: Any, n_sensors: int) -> np.ndarray:
    ranges = value.get("ranges_m") if isinstance(value, dict) else None
    if isinstance(ranges, (list, tuple)) and all(_finite(v) for v in ranges):
        ranges = np.array(ranges, dtype=np.float64)
    if not isinstance(ranges, np.ndarray) or ranges.shape != (n_sensors,) or ranges.dtype.kind != "f":
        raise Malformed(f"ranges_m is ({n_sensors},) floats")
    ranges = ranges.astype(np.float64)
    if not (bool(np.all(np.isfinite(ranges))) and bool(np.all(ranges >= 0.0))):
        raise Malformed("ranges are finite and >= 0")
    return ranges


class Vital(Participant):
    """The behaviours and the arbiter as a participant (see the module docstring)."""

    role = "vital"
    period = 1
    reads = tuple(KEY_DEFAULTS.values())
    state_format = "layers.vital/1"  # also rust:vital's (bus/rust/simrob-bus/src/vital)

    @classmethod
    def check(cls, scenario, spec) -> None:
        parse_params(str(scenario.path), spec.params, robot_config(scenario), scenario.dt_s)

    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        robot = robot_config(ctx.scenario)
        arbiter, wander, reverse, self.keys = parse_params(str(ctx.scenario.path), ctx.params, robot, ctx.dt_s)
        self.reads = tuple(self.keys.values())
        self.ring = SensorRing.of_robot(robot)
        self.arbiter = Arbiter(arbiter, self.ring, Wander(wander, ctx.dt_s), Reverse(reverse), ctx.dt_s)
        self.dropped = 0
        self.seen: dict[str, int] = {}       # key -> the tick of the last version counted

    def state(self) -> dict[str, Any]:
        return {"arbiter": self.arbiter.state(), "dropped": self.dropped, "seen": dict(sorted(self.seen.items())),
                "rng": self.ctx.rng.state()}

    def restore(self, state: dict[str, Any]) -> None:
        self.arbiter.restore(state["arbiter"])
        self.dropped = int(state["dropped"])
        self.seen = {str(k): int(v) for k, v in state["seen"].items()}
        self.ctx.rng.restore(state["rng"])

    def _read(self, bb, param: str, parse):
        """The parsed entry, or None when it is absent or malformed (a new malformed version is counted)."""
        key = self.keys[param]
        written = bb.written_at(key)
        if written is None:
            return None
        try:
            return parse(bb.get(key))
        except Malformed:
            if self.seen.get(key) != written:
                self.seen[key] = written
                self.dropped += 1
            return None

    def step(self, tick: int, bb) -> dict[str, Any]:
        enabled = self._read(bb, "state_key", _behaviours_of)
        ranges = self._read(bb, "ranges_key", lambda v: _ranges_of(v, self.ring.n_sensors))
        pose = self._read(bb, "estimate_key", _pose_of)
        target = self._read(bb, "target_key", _target_of)
        clearances = None if ranges is None else self.ring.clearances_m(ranges)
        decision = self.arbiter.step(enabled or frozenset(), clearances, pose, target, self.ctx.rng)
        return {"command": decision.command, "behaviours": self._view(decision, pose),
                "dropped": self.dropped}

    @staticmethod
    def _view(decision: Decision, pose: Pose | None) -> dict[str, Any]:
        """The decision for viewers and tests, its vectors rotated into the map frame (robot frame when
        there is no estimate)."""
        to_map = (lambda v: list(v)) if pose is None else (lambda v: list(pose.to_map(v)))  # noqa: E731
        return {"active": list(decision.active),
                "vectors": {name: to_map(v) for name, v in sorted(decision.vectors.items())},
                "fused": to_map(decision.fused), "speed_mps": decision.speed_mps}

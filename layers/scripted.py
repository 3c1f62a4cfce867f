"""A scripted `vital` role: drives the robot open-loop along a predefined path (thesis §7.1, Fig. 7.3).

Params of `[roles.vital]` (one of `script` and `path`):

* `script = [{for_s = 2.0, speed_mps = 0.1, steer_rad = 0.0}, {for_s = 1.0, stop = true}, ...]` —
  timed actuator states: Ackermann `speed_mps` + `steer_rad` (or `steer_deg`), differential
  `left_mps` + `right_mps`, or `stop = true`; `for_s` is rounded to whole ticks (at least one).
* `path = [{straight_m = 0.4}, {turn_deg = 90.0, radius_m = 0.15}, ...]` with `speed_mps` — straight
  lines and circular arcs (turn_deg > 0 turns left); each piece lasts a whole number of ticks, its
  speed adjusted so the piece's length is exact. The steering angle is atan(wheelbase / radius)
  (Ackermann) or the wheel speeds v -+ w b / 2 (differential; radius_m = 0 spins in place).
  `reverse = true` drives a piece backwards: it retraces the forward piece from its end (a straight
  backs up, an arc keeps its steering and turns the other way).
* `cyclic = false` — repeat the script forever when true; otherwise the robot stops at its end.

It reads nothing and writes `command` (the world's `vital/command` format, see world.participant)
at the first tick of every piece only.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from bus import detmath
from bus.errors import ScenarioError
from bus.participant import Context, Participant
from scenarios.robot import RobotConfig, Fields, robot_config

_PARAMS = {"script", "path", "speed_mps", "cyclic"}
_SCRIPT_FIELDS = {"for_s", "speed_mps", "steer_rad", "steer_deg", "left_mps", "right_mps", "stop"}
_PATH_FIELDS = {"straight_m", "turn_deg", "radius_m", "reverse"}


def _command_of(file: str, field: str, item: Mapping[str, Any], robot: RobotConfig) -> dict[str, Any]:
    t = Fields(file, field, item, _SCRIPT_FIELDS)
    if item.get("stop") is True:
        if set(item) - {"for_s", "stop"}:
            raise ScenarioError(file, field, "a stop piece takes only for_s", "remove the other fields")
        return {"op": "stop"}
    if robot.kind == "ackermann":
        if t.has("left_mps") or t.has("right_mps"):
            raise ScenarioError(file, field, "wheel speeds given to an Ackermann robot", "give speed_mps and steer_rad")
        steer = t.angle("steer", 0.0, limit_rad=robot.max_steer_rad)
        return {"op": "drive", "speed_mps": t.number("speed_mps"), "steer_rad": steer}
    if t.has("speed_mps") or t.has("steer_rad") or t.has("steer_deg"):
        raise ScenarioError(file, field, "speed/steering given to a differential robot", "give left_mps and right_mps")
    return {"op": "wheels", "left_mps": t.number("left_mps"), "right_mps": t.number("right_mps")}


def _ticks(file: str, field: str, seconds: float, dt_s: float) -> int:
    n = round(seconds / dt_s)
    if n < 1:
        raise ScenarioError(file, field, f"{seconds:g} s is shorter than one tick ({dt_s:g} s)", "lengthen it")
    return n


def path_pieces(file: str, path: Any, speed_mps: float, dt_s: float, robot: RobotConfig) -> list[tuple[int, dict]]:
    """A path of straights and arcs -> [(ticks, command)] with exact lengths and angles."""
    pieces = []
    for i, item in enumerate(path):
        field = f"roles.vital.path[{i}]"
        t = Fields(file, field, item, _PATH_FIELDS)
        if t.has("straight_m") == t.has("turn_deg"):
            raise ScenarioError(file, field, "give exactly one of straight_m and turn_deg", "write {straight_m = 0.5}")
        if t.has("straight_m"):
            length, yaw = t.number("straight_m", positive=True), 0.0
            radius = math.inf
        else:
            angle = math.radians(t.number("turn_deg"))
            radius = t.number("radius_m", non_negative=True)
            if angle == 0:
                raise ScenarioError(file, f"{field}.turn_deg", "zero turn", "use straight_m")
            if robot.kind == "ackermann" and radius < robot.wheelbase_m / math.tan(robot.max_steer_rad) - 1e-12:
                raise ScenarioError(file, f"{field}.radius_m", f"{radius:g} m is tighter than the robot can turn",
                                    f"use radius_m >= {robot.wheelbase_m / math.tan(robot.max_steer_rad):.4f}")
            length = abs(angle) * radius if radius > 0 else abs(angle) * robot.axle_m / 2
            yaw = math.copysign(1.0, angle)
        reverse = item.get("reverse", False)
        if not isinstance(reverse, bool):
            raise ScenarioError(file, f"{field}.reverse", f"{reverse!r} is not true/false", "write reverse = true")
        n = max(1, round(length / (speed_mps * dt_s)))
        v = length / (n * dt_s) * (-1.0 if reverse else 1.0)
        if robot.kind == "ackermann":
            steer = 0.0 if yaw == 0.0 else yaw * detmath.atan2(robot.wheelbase_m, radius)
            command = {"op": "drive", "speed_mps": v, "steer_rad": steer}
        else:
            w = 0.0 if yaw == 0.0 else (yaw * v / radius if radius > 0 else yaw * 2 * v / robot.axle_m)
            half = w * robot.axle_m / 2
            mean = 0.0 if radius == 0 and yaw != 0.0 else v
            command = {"op": "wheels", "left_mps": mean - half, "right_mps": mean + half}
        pieces.append((n, command))
    return pieces


def schedule(file: str, params: Mapping[str, Any], dt_s: float, robot: RobotConfig) -> list[tuple[int, dict]]:
    """The driver's params -> [(ticks, command)]; raises ScenarioError."""
    t = Fields(file, "roles.vital", params, _PARAMS)
    if t.has("script") == t.has("path"):
        raise ScenarioError(file, "roles.vital", "give exactly one of script and path", "add script = [...] or path = [...]")
    cyclic = params.get("cyclic", False)
    if not isinstance(cyclic, bool):
        raise ScenarioError(file, "roles.vital.cyclic", f"{cyclic!r} is not true/false", "write cyclic = false")
    items = params.get("script", params.get("path"))
    if not isinstance(items, (list, tuple)) or not items:
        raise ScenarioError(file, "roles.vital", "the script/path is empty", "give at least one piece")
    if t.has("path"):
        return path_pieces(file, items, t.number("speed_mps", positive=True), dt_s, robot)
    if t.has("speed_mps"):
        raise ScenarioError(file, "roles.vital.speed_mps", "only used with path", "put speeds in the script's pieces")
    out = []
    for i, item in enumerate(items):
        field = f"roles.vital.script[{i}]"
        if not isinstance(item, Mapping):
            raise ScenarioError(file, field, "must be a table", "write {for_s = 1.0, speed_mps = 0.1, steer_rad = 0.0}")
        seconds = Fields(file, field, item, _SCRIPT_FIELDS).number("for_s", positive=True)
        out.append((_ticks(file, f"{field}.for_s", seconds, dt_s), _command_of(file, field, item, robot)))
    return out


class ScriptedDriver(Participant):
    """Fills the `vital` role with a timed command list (see the module docstring)."""

    role = "vital"
    period = 1
    reads = ()

    @classmethod
    def check(cls, scenario, spec) -> None:
        schedule(str(scenario.path), spec.params, scenario.dt_s, robot_config(scenario))

    def setup(self, ctx: Context) -> None:
        pieces = schedule(str(ctx.scenario.path), ctx.params, ctx.dt_s, robot_config(ctx.scenario))
        self.cyclic = bool(ctx.params.get("cyclic", False))
        self.starts: dict[int, dict] = {}
        tick = 0
        for n, command in pieces:
            self.starts[tick] = command
            tick += n
        self.total_ticks = tick

    def step(self, tick: int, bb) -> dict[str, Any]:
        local = tick % self.total_ticks if self.cyclic else tick
        if local in self.starts:
            return {"command": dict(self.starts[local])}
        if local == self.total_ticks:
            return {"command": {"op": "stop"}}
        return {}

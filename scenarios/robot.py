"""Robot and range-sensor configuration from a scenario's `[robot]` and `[sensors]` sections.

Shared by the world (which simulates this robot) and the control system (which models its sensors);
it imports nothing from `world`. The format is documented in docs/scenario-format.md.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from bus import detmath
from bus.errors import ScenarioError

KINDS = ("ackermann", "differential")
_UNIT_SUFFIXES = ("m", "cm", "mm", "km", "in", "ft", "rad", "deg", "s", "ms", "mps", "kmh", "rel", "pct")
_TO_SI = {"cm": 0.01, "mm": 0.001, "km": 1000.0, "in": 0.0254, "ft": 0.3048, "deg": math.pi / 180,
          "ms": 0.001, "kmh": 1 / 3.6, "pct": 0.01}


@dataclass(frozen=True)
class SensorPreset:
    """Default model of a range-sensor type (thesis §5.2.3, §5.4.2.4)."""

    aperture_rad: float
    n_rays: int
    error_rel: float          # std of the Gaussian error as a fraction of the distance (0 = none)
    error_m: float            # std of the Gaussian error in metres (0 = none)
    min_range_m: float
    max_range_m: float


PRESETS: Mapping[str, SensorPreset] = {
    # Polaroid sonar: 30 degree cone, 5 rays, 5 % error (thesis p. 5.2.3.2 and the runs of chapter 7)
    "sonar": SensorPreset(math.radians(30.0), 5, 0.05, 0.0, 0.15, 10.0),
    # phase-shift laser: 0.5 degree beam, 1 ray, +-3 mm indoors, 0.3-30 m
    "laser": SensorPreset(math.radians(0.5), 1, 0.0, 0.003, 0.30, 30.0),
    # triangulating infrared (Sharp GP2D12 class): 5 degree beam, 3 rays, 3 %, 0.10-0.80 m
    "infrared": SensorPreset(math.radians(5.0), 3, 0.03, 0.0, 0.10, 0.80),
}


@dataclass(frozen=True)
class RangeSensorConfig:
    """One range sensor: its pose on the robot (robot frame: x forward, y left, z up; metres, yaw in rad),
    cone aperture (full angle, rad), rays per reading, error (relative and/or absolute Gaussian std) and
    range limits (m)."""

    name: str
    preset: str
    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    aperture_rad: float
    n_rays: int
    error_rel: float
    error_m: float
    min_range_m: float
    max_range_m: float


@dataclass(frozen=True)
class RobotConfig:
    """The robot: kinematics kind and dimensions (m), errors (relative std), start pose and sensors.

    The robot frame's origin is the kinematic reference point: the rear-axle midpoint for Ackermann
    (the thesis's pivot P), the wheel-axle midpoint for differential drive; the footprint is a
    `length_m` x `width_m` rectangle centred at (`center_x_m`, 0) in that frame.
    """

    kind: str
    length_m: float
    width_m: float
    height_m: float
    wheel_radius_m: float
    wheelbase_m: float        # Ackermann: axle to axle; 0 for differential
    track_m: float            # Ackermann: distance between the front wheels; 0 for differential
    axle_m: float             # differential: distance between the wheels; 0 for Ackermann
    max_steer_rad: float      # Ackermann: largest mean front-wheel angle; 0 for differential
    max_speed_mps: float
    center_x_m: float
    start_pose: tuple[float, float, float]   # x_m, y_m, theta_rad in the world frame
    actuator_error_rel: float
    encoder_error_rel: float
    steer_encoder_error_rel: float
    sensors: tuple[RangeSensorConfig, ...]

    def footprint(self) -> tuple[tuple[float, float], ...]:
        """The footprint's corners in the robot frame, counter-clockwise: 4 (x_m, y_m) pairs."""
        hl, hw, cx = self.length_m / 2, self.width_m / 2, self.center_x_m
        return ((cx - hl, -hw), (cx + hl, -hw), (cx + hl, hw), (cx - hl, hw))


class Fields:
    """A section being parsed: typed getters that raise ScenarioError naming file and field."""

    def __init__(self, file: str, prefix: str, table: Mapping[str, Any], allowed: set[str]):
        self.file, self.prefix, self.table = file, prefix, table
        if not isinstance(table, Mapping):
            raise ScenarioError(file, prefix, "must be a table", f"write [{prefix}] with key = value lines")
        for key in table:
            if key not in allowed:
                raise ScenarioError(file, f"{prefix}.{key}", *_unknown(key, allowed))

    def field(self, key: str) -> str:
        return f"{self.prefix}.{key}"

    def has(self, key: str) -> bool:
        return key in self.table

    def number(self, key: str, default: float | None = None, *, positive: bool = False,
               non_negative: bool = False) -> float:
        if key not in self.table:
            if default is None:
                raise ScenarioError(self.file, self.field(key), "missing", f"add {key} = <number>")
            return float(default)
        value = self.table[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ScenarioError(self.file, self.field(key), f"expected a finite number, got {value!r}",
                                f"write {key} = <number>")
        value = float(value)
        if positive and value <= 0:
            raise ScenarioError(self.file, self.field(key), f"{value} must be > 0", "give a positive value")
        if non_negative and value < 0:
            raise ScenarioError(self.file, self.field(key), f"{value} must be >= 0", "give a value >= 0")
        return value

    def angle(self, base: str, default_rad: float | None = None, *, positive: bool = False,
              limit_rad: float | None = None) -> float:
        """`<base>_rad` or `<base>_deg` (not both) -> radians."""
        rad_key, deg_key = f"{base}_rad", f"{base}_deg"
        if self.has(rad_key) and self.has(deg_key):
            raise ScenarioError(self.file, self.field(deg_key), f"both {rad_key} and {deg_key} given",
                                "keep one of them")
        if self.has(deg_key):
            value = math.radians(self.number(deg_key, positive=positive))
            key = deg_key
        else:
            value = self.number(rad_key, default_rad, positive=positive)
            key = rad_key
        if limit_rad is not None and abs(value) > limit_rad + 1e-12:
            hint = (f"{key} looks like degrees; write {deg_key} = {self.table[key]}" if key == rad_key
                    else f"keep it within {math.degrees(limit_rad):g} degrees")
            raise ScenarioError(self.file, self.field(key), f"{value:g} rad exceeds {limit_rad:g} rad", hint)
        return value

    def integer(self, key: str, default: int | None = None, *, minimum: int = 1) -> int:
        if key not in self.table:
            if default is None:
                raise ScenarioError(self.file, self.field(key), "missing", f"add {key} = <integer>")
            return default
        value = self.table[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise ScenarioError(self.file, self.field(key), f"expected an integer >= {minimum}, got {value!r}",
                                f"write {key} = <integer>")
        return value

    def string(self, key: str, choices: tuple[str, ...], default: str | None = None) -> str:
        if key not in self.table:
            if default is None:
                raise ScenarioError(self.file, self.field(key), "missing", f"add {key} = one of {', '.join(choices)}")
            return default
        value = self.table[key]
        if value not in choices:
            raise ScenarioError(self.file, self.field(key), f"{value!r} is not one of {', '.join(choices)}",
                                f"write {key} = \"{choices[0]}\"")
        return value

    def pose(self, key: str) -> tuple[float, float, float]:
        value = self.table.get(key)
        if value is None:
            raise ScenarioError(self.file, self.field(key), "missing", f"add {key} = [x_m, y_m, theta_rad]")
        return parse_pose(self.file, self.field(key), value)


def parse_pose(file: str, field: str, value: Any) -> tuple[float, float, float]:
    """[x_m, y_m, theta_rad] -> a tuple of floats, or a ScenarioError."""
    if (not isinstance(value, (list, tuple)) or len(value) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
        raise ScenarioError(file, field, f"expected [x_m, y_m, theta_rad], got {value!r}",
                            "write three numbers: metres, metres, radians")
    return (float(value[0]), float(value[1]), float(value[2]))


def _unknown(key: str, allowed: set[str]) -> tuple[str, str]:
    """(problem, fix) for an unknown key; names the right unit when only the unit suffix is wrong."""
    base, _, suffix = key.rpartition("_")
    if base and suffix in _UNIT_SUFFIXES:
        same = sorted(a for a in allowed if a.rpartition("_")[0] == base)
        if same:
            factor = _TO_SI.get(suffix)
            conv = f" (1 {suffix} = {factor:g} {same[0].rpartition('_')[2]})" if factor else ""
            return (f"wrong unit '{suffix}'", f"write {' or '.join(same)} instead{conv}")
    return ("unknown field", f"the known fields are: {', '.join(sorted(allowed))}")


_ROBOT_COMMON = {"kind", "length_m", "width_m", "height_m", "wheel_radius_m", "max_speed_mps", "center_x_m",
                 "start_pose", "actuator_error_rel", "encoder_error_rel"}
_ROBOT_ACKERMANN = {"wheelbase_m", "track_m", "max_steer_rad", "max_steer_deg", "steer_encoder_error_rel"}
_ROBOT_DIFFERENTIAL = {"axle_m"}
_SENSOR_FIELDS = {"name", "preset", "x_m", "y_m", "z_m", "yaw_rad", "yaw_deg", "aperture_rad", "aperture_deg",
                  "n_rays", "error_rel", "error_m", "min_range_m", "max_range_m"}
_RING_FIELDS = {"ring", "ring_radius_m", "range"} | (_SENSOR_FIELDS - {"name", "x_m", "y_m", "yaw_rad", "yaw_deg"})
_MAX_ROBOT_SIZE_M = 20.0


def parse_robot(file: str, robot: Mapping[str, Any], sensors: Mapping[str, Any]) -> RobotConfig:
    """The `[robot]` and `[sensors]` tables -> RobotConfig; raises ScenarioError (file, field, fix)."""
    if not robot:
        raise ScenarioError(file, "robot", "missing [robot] section",
                            "add [robot] with kind, length_m, width_m, wheel_radius_m, start_pose, ...")
    kind = robot.get("kind")
    if kind not in KINDS:
        raise ScenarioError(file, "robot.kind", f"{kind!r} is not one of {', '.join(KINDS)}",
                            'write kind = "ackermann" or kind = "differential"')
    allowed = _ROBOT_COMMON | (_ROBOT_ACKERMANN if kind == "ackermann" else _ROBOT_DIFFERENTIAL)
    t = Fields(file, "robot", robot, allowed)
    length = t.number("length_m", positive=True)
    width = t.number("width_m", positive=True)
    for key, value in (("length_m", length), ("width_m", width)):
        if value > _MAX_ROBOT_SIZE_M:
            raise ScenarioError(file, f"robot.{key}", f"{value:g} m is not a robot's size",
                                "give the size in metres (e.g. 0.08 for 8 cm)")
    wheel_radius = t.number("wheel_radius_m", positive=True)
    if wheel_radius > max(length, width):
        raise ScenarioError(file, "robot.wheel_radius_m", f"{wheel_radius:g} m is larger than the robot",
                            "give the wheel radius in metres (half the diameter)")
    wheelbase = track = axle = max_steer = 0.0
    if kind == "ackermann":
        wheelbase = t.number("wheelbase_m", positive=True)
        track = t.number("track_m", positive=True)
        max_steer = t.angle("max_steer", math.radians(30.0), positive=True, limit_rad=math.radians(80.0))
        if wheelbase > length or track > width:
            raise ScenarioError(file, "robot.wheelbase_m" if wheelbase > length else "robot.track_m",
                                "wheels outside the footprint", "keep wheelbase_m <= length_m and track_m <= width_m")
        center_default = wheelbase / 2
    else:
        axle = t.number("axle_m", positive=True)
        if axle > width:
            raise ScenarioError(file, "robot.axle_m", "wheels outside the footprint", "keep axle_m <= width_m")
        center_default = 0.0
    config = dict(
        kind=kind, length_m=length, width_m=width, height_m=t.number("height_m", 0.1, positive=True),
        wheel_radius_m=wheel_radius, wheelbase_m=wheelbase, track_m=track, axle_m=axle, max_steer_rad=max_steer,
        max_speed_mps=t.number("max_speed_mps", 1.0, positive=True),
        center_x_m=t.number("center_x_m", center_default), start_pose=t.pose("start_pose"),
        actuator_error_rel=t.number("actuator_error_rel", 0.01, non_negative=True),
        encoder_error_rel=t.number("encoder_error_rel", 0.10, non_negative=True),
        steer_encoder_error_rel=t.number("steer_encoder_error_rel", 0.10, non_negative=True)
        if kind == "ackermann" else 0.0,
    )
    partial = RobotConfig(sensors=(), **config)
    return RobotConfig(sensors=parse_sensors(file, sensors, partial), **config)


def _sensor(file: str, m: Fields, name: str, x: float, y: float, yaw: float) -> RangeSensorConfig:
    preset_name = m.string("preset", tuple(PRESETS), "sonar")
    p = PRESETS[preset_name]
    has_rel, has_abs = m.has("error_rel"), m.has("error_m")
    error_rel = m.number("error_rel", p.error_rel if not has_abs else 0.0, non_negative=True)
    error_m = m.number("error_m", p.error_m if not has_rel else 0.0, non_negative=True)
    sensor = RangeSensorConfig(
        name=name, preset=preset_name, x_m=x, y_m=y, z_m=m.number("z_m", 0.0), yaw_rad=yaw,
        aperture_rad=m.angle("aperture", p.aperture_rad, positive=True, limit_rad=math.pi),
        n_rays=m.integer("n_rays", p.n_rays), error_rel=error_rel, error_m=error_m,
        min_range_m=m.number("min_range_m", p.min_range_m, non_negative=True),
        max_range_m=m.number("max_range_m", p.max_range_m, positive=True))
    if sensor.min_range_m >= sensor.max_range_m:
        raise ScenarioError(file, m.field("min_range_m"), f"min_range_m {sensor.min_range_m:g} >= max_range_m "
                            f"{sensor.max_range_m:g}", "give min_range_m < max_range_m (metres)")
    return sensor


def _inside_footprint(robot: RobotConfig, x: float, y: float) -> bool:
    hl, hw, eps = robot.length_m / 2, robot.width_m / 2, 1e-9
    return abs(x - robot.center_x_m) <= hl + eps and abs(y) <= hw + eps


def parse_sensors(file: str, sensors: Mapping[str, Any], robot: RobotConfig) -> tuple[RangeSensorConfig, ...]:
    """The `[sensors]` table: an optional ring shortcut plus `[[sensors.range]]` entries, ring first."""
    if not sensors:
        return ()
    t = Fields(file, "sensors", sensors, _RING_FIELDS)
    result: list[RangeSensorConfig] = []
    if t.has("ring"):
        n = t.integer("ring", minimum=1)
        radius = t.number("ring_radius_m", min(robot.length_m, robot.width_m) / 2, non_negative=True)
        shared = {k: v for k, v in sensors.items() if k in _SENSOR_FIELDS}
        ring_table = Fields(file, "sensors", shared, _SENSOR_FIELDS)
        for i in range(n):
            yaw = 2 * math.pi * i / n
            x = robot.center_x_m + radius * detmath.cos(yaw)
            y = radius * detmath.sin(yaw)
            preset = shared.get("preset", "sonar")
            result.append(_sensor(file, ring_table, f"{preset}_{i}", x, y, yaw))
    else:
        for key in ("ring_radius_m",) + tuple(k for k in sensors if k in _SENSOR_FIELDS):
            if t.has(key):
                raise ScenarioError(file, f"sensors.{key}", "only meaningful with ring = N",
                                    "add ring = N, or move the field into a [[sensors.range]] entry")
    items = sensors.get("range", ())
    if not isinstance(items, (list, tuple)):
        raise ScenarioError(file, "sensors.range", "must be an array of tables", "write [[sensors.range]] blocks")
    for i, item in enumerate(items):
        st = Fields(file, f"sensors.range[{i}]", item, _SENSOR_FIELDS)
        x, y = st.number("x_m", 0.0), st.number("y_m", 0.0)
        name = item.get("name", f"range_{i}")
        if not isinstance(name, str) or not name:
            raise ScenarioError(file, st.field("name"), f"{name!r} is not a name", "write name = \"front_laser\"")
        result.append(_sensor(file, st, name, x, y, st.angle("yaw", 0.0)))
    names = [s.name for s in result]
    for i, s in enumerate(result):
        field = "sensors" if i < len(result) - len(items) else f"sensors.range[{i - (len(result) - len(items))}]"
        if names.count(s.name) > 1:
            raise ScenarioError(file, field, f"sensor name {s.name!r} used twice", "give every sensor its own name")
        if not _inside_footprint(robot, s.x_m, s.y_m):
            raise ScenarioError(file, field, f"sensor {s.name!r} at ({s.x_m:g}, {s.y_m:g}) m is outside the robot's "
                                f"{robot.length_m:g} x {robot.width_m:g} m footprint",
                                "place it within the footprint (robot frame, metres) or reduce ring_radius_m")
        if not 0.0 <= s.z_m <= robot.height_m + 1e-9:
            raise ScenarioError(file, field,
                                f"sensor {s.name!r} height z_m = {s.z_m:g} m is outside 0..{robot.height_m:g} m",
                                "give z_m in metres within the robot's height_m")
    return tuple(result)


def robot_config(scenario: Any) -> RobotConfig:
    """The scenario's robot and sensors; raises ScenarioError naming the scenario file and field."""
    return parse_robot(str(scenario.path), scenario.section("robot"), scenario.section("sensors"))

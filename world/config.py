"""The `[world]` section and the world's edit actions, parsed into frozen dataclasses and validated."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from bus.errors import ScenarioError
from scenarios.robot import Fields, parse_pose

SHAPES = ("box", "cylinder", "polygon", "mesh")
WORLD_ACTIONS = ("add_object", "remove_object", "move_object", "teleport_robot", "set_door")
DOOR_STATES = ("open", "closed")
_WORLD_FIELDS = {"plan", "map_yaml", "mesh", "wall_height_m", "wall_thickness_m", "furniture_height_m",
                 "objects", "movers"}
_OBJECT_FIELDS = {"name", "shape", "size_m", "radius_m", "height_m", "points", "file", "pose"}
_MOVER_FIELDS = {"name", "radius_m", "height_m", "waypoints", "speed_mps", "loop", "start_offset_m"}


@dataclass(frozen=True)
class ObjectSpec:
    """A named solid: shape box (size_m = (l, w, h)), cylinder (radius_m, height_m), polygon (points in
    its own frame, height_m) or mesh (file); placed at pose (x_m, y_m, theta_rad)."""

    name: str
    shape: str
    pose: tuple[float, float, float]
    size_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius_m: float = 0.0
    height_m: float = 0.0
    points: tuple[tuple[float, float], ...] = ()
    file: Path | None = None


@dataclass(frozen=True)
class MoverSpec:
    """A moving cylinder following waypoints (m) at speed_mps: a closed loop (loop = true) or back and
    forth; start_offset_m is its arc-length position along the path at time 0."""

    name: str
    radius_m: float
    height_m: float
    waypoints: tuple[tuple[float, float], ...]
    speed_mps: float
    loop: bool
    start_offset_m: float


@dataclass(frozen=True)
class WorldConfig:
    """Where the world's geometry comes from and what stands in it."""

    plan: Path | None
    map_yaml: Path | None
    mesh: Path | None
    wall_height_m: float
    wall_thickness_m: float
    furniture_height_m: float
    objects: tuple[ObjectSpec, ...]
    movers: tuple[MoverSpec, ...]


def _points(file: str, field: str, value: Any, minimum: int) -> tuple[tuple[float, float], ...]:
    ok = isinstance(value, (list, tuple)) and len(value) >= minimum and all(
        isinstance(p, (list, tuple)) and len(p) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in p) for p in value)
    if not ok:
        raise ScenarioError(file, field, f"expected at least {minimum} [x_m, y_m] points, got {value!r}",
                            "write e.g. [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]")
    return tuple((float(p[0]), float(p[1])) for p in value)


def parse_object(file: str, field: str, table: Mapping[str, Any], directory: Path,
                 extra: frozenset[str] = frozenset()) -> ObjectSpec:
    """One `[[world.objects]]` entry or an `add_object` event (extra = the event's other allowed keys)."""
    t = Fields(file, field, {k: v for k, v in table.items() if k not in extra}, _OBJECT_FIELDS)
    name = table.get("name")
    if not isinstance(name, str) or not name:
        raise ScenarioError(file, f"{field}.name", "missing", "give the object a name = \"...\"")
    shape = t.string("shape", SHAPES)
    pose = parse_pose(file, f"{field}.pose", table.get("pose", (0.0, 0.0, 0.0)))
    needed = {"box": {"size_m"}, "cylinder": {"radius_m", "height_m"}, "polygon": {"points", "height_m"},
              "mesh": {"file"}}[shape]
    for key in sorted(set(table) & (_OBJECT_FIELDS - needed - {"name", "shape", "pose"})):
        raise ScenarioError(file, f"{field}.{key}", f"not used by shape {shape!r}", f"remove it, or use fields {sorted(needed)}")
    spec = dict(name=name, shape=shape, pose=pose)
    if shape == "box":
        size = table.get("size_m")
        if not (isinstance(size, (list, tuple)) and len(size) == 3
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 for v in size)):
            raise ScenarioError(file, f"{field}.size_m", f"expected [length_m, width_m, height_m] > 0, got {size!r}",
                                "write size_m = [0.1, 0.1, 0.2]")
        spec["size_m"] = tuple(float(v) for v in size)
    elif shape == "cylinder":
        spec["radius_m"] = t.number("radius_m", positive=True)
        spec["height_m"] = t.number("height_m", positive=True)
    elif shape == "polygon":
        spec["points"] = _points(file, f"{field}.points", table.get("points"), 3)
        spec["height_m"] = t.number("height_m", positive=True)
    else:
        value = table.get("file")
        if not isinstance(value, str):
            raise ScenarioError(file, f"{field}.file", f"{value!r} is not a path", "write file = \"chair.obj\"")
        path = (directory / value).resolve()
        if not path.is_file():
            raise ScenarioError(str(path), f"{field}.file", "mesh file not found", "check the path (relative to the scenario)")
        spec["file"] = path
    return ObjectSpec(**spec)


def parse_mover(file: str, field: str, table: Mapping[str, Any]) -> MoverSpec:
    t = Fields(file, field, table, _MOVER_FIELDS)
    name = table.get("name")
    if not isinstance(name, str) or not name:
        raise ScenarioError(file, f"{field}.name", "missing", "give the mover a name = \"...\"")
    loop = table.get("loop", True)
    if not isinstance(loop, bool):
        raise ScenarioError(file, f"{field}.loop", f"{loop!r} is not true/false", "write loop = true")
    waypoints = _points(file, f"{field}.waypoints", table.get("waypoints"), 2)
    for a, b in zip(waypoints, waypoints[1:] + ((waypoints[0],) if loop else ())):
        if a == b:
            raise ScenarioError(file, f"{field}.waypoints", f"repeated waypoint {a}", "remove the duplicate")
    return MoverSpec(name=name, radius_m=t.number("radius_m", positive=True), height_m=t.number("height_m", positive=True),
                     waypoints=waypoints, speed_mps=t.number("speed_mps", non_negative=True), loop=loop,
                     start_offset_m=t.number("start_offset_m", 0.0, non_negative=True))


def _path(file: str, field: str, value: Any, directory: Path) -> Path | None:
    if value is None:
        return None
    if not isinstance(value, str):
        raise ScenarioError(file, field, f"{value!r} is not a path", f"write {field.split('.')[-1]} = \"file\"")
    path = (directory / value).resolve()
    if not path.is_file():
        raise ScenarioError(str(path), field, "file not found", "check the path (relative to the scenario file)")
    return path


def parse_world(file: str, table: Mapping[str, Any], directory: Path) -> WorldConfig:
    """The `[world]` table -> WorldConfig (files are checked to exist; they are read by the environment)."""
    t = Fields(file, "world", table, _WORLD_FIELDS)
    objects = table.get("objects", ())
    movers = table.get("movers", ())
    for key, value in (("objects", objects), ("movers", movers)):
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(file, f"world.{key}", "must be an array of tables", f"write [[world.{key}]] blocks")
    config = WorldConfig(
        plan=_path(file, "world.plan", table.get("plan"), directory),
        map_yaml=_path(file, "world.map_yaml", table.get("map_yaml"), directory),
        mesh=_path(file, "world.mesh", table.get("mesh"), directory),
        wall_height_m=t.number("wall_height_m", 0.30, positive=True),
        wall_thickness_m=t.number("wall_thickness_m", 0.02, positive=True),
        furniture_height_m=t.number("furniture_height_m", 0.20, positive=True),
        objects=tuple(parse_object(file, f"world.objects[{i}]", o, directory) for i, o in enumerate(objects)),
        movers=tuple(parse_mover(file, f"world.movers[{i}]", m) for i, m in enumerate(movers)),
    )
    if config.plan is None and config.map_yaml is None and config.mesh is None and not config.objects:
        raise ScenarioError(file, "world", "no geometry", "give plan = \"plan.dxf\", map_yaml, mesh or [[world.objects]]")
    names = [o.name for o in config.objects] + [m.name for m in config.movers]
    for name in names:
        if names.count(name) > 1:
            raise ScenarioError(file, "world", f"object name {name!r} used twice", "give every object its own name")
    return config


def parse_edit(file: str, field: str, event: Mapping[str, Any], directory: Path) -> dict[str, Any]:
    """Validate one world edit `{action, ...}`; returns it normalised (ObjectSpec for add_object)."""
    action = event.get("action")
    if action == "add_object":
        return {"action": action, "object": parse_object(file, field, event, directory, frozenset({"action"}))}
    allowed = {"remove_object": {"name"}, "move_object": {"name", "pose"}, "teleport_robot": {"pose"},
               "set_door": {"name", "state"}}[action]
    for key in event:
        if key != "action" and key not in allowed:
            raise ScenarioError(file, f"{field}.{key}", f"unknown field of {action}", f"its fields are {sorted(allowed)}")
    out: dict[str, Any] = {"action": action}
    if "name" in allowed:
        name = event.get("name")
        if not isinstance(name, str) or not name:
            raise ScenarioError(file, f"{field}.name", "missing", "name the object")
        out["name"] = name
    if "pose" in allowed:
        out["pose"] = parse_pose(file, f"{field}.pose", event.get("pose"))
    if "state" in allowed:
        if event.get("state") not in DOOR_STATES:
            raise ScenarioError(file, f"{field}.state", f"{event.get('state')!r} is not a door state",
                                "write state = \"open\" or \"closed\"")
        out["state"] = event["state"]
    return out

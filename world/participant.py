"""The `world` role: SimRob3D's ground truth — robot motion, collisions, range sensors and encoders.

Reads `vital/command` (the actuator command) and `director/events` (run-time edits); every tick it
applies the edits published in the previous tick and the latest new command, advances the physics
by dt_s, senses, and writes:

* `ranges`: `{"ranges_m": float64 (n_sensors,)}` — one reading per range sensor in scenario order
  (`scenarios.robot.RobotConfig.sensors`); no hit within max range reads exactly `max_range_m`.
* `encoders`: Ackermann `{"speed_mps": float, "steer_rad": float}`; differential
  `{"left_mps": float, "right_mps": float}` — measured (noisy) values of the tick just simulated.
* `collisions`: `{"count": int, "events": [{"tick": int, "object": str}, ...]}` — the total number of
  collisions so far and this tick's new ones. A collision stops the robot at its last free pose; it
  is counted once per contact (pushing on against the same object adds no event).
* `truth`: `{"pose": float64 [x_m, y_m, theta_rad], "obstacles": {name: [x_m, y_m, theta_rad]},
  "collided": bool, "dropped": int}` — the robot's true pose at the end of the tick, every mover and
  named object (not plan walls), whether the robot was blocked this tick, and the number of malformed
  commands and edits dropped so far. Control roles may not read it.

`vital/command` (the thesis's Appendix B command set; a new command is applied once, the one
written at tick k from the world's step at k + 1; the actuator state persists until changed):

* `{"op": "stop"}` — traction speed 0 (Ackermann keeps its steering angle; differential wheels 0);
* `{"op": "speed", "speed_mps": v}` — traction speed (differential: mean wheel speed, turn kept);
* `{"op": "turn_relative", "steer_rad": d}` — Ackermann: steering angle += d;
* `{"op": "turn_absolute", "steer_rad": d}` — Ackermann: steering angle = d;
* `{"op": "drive", "speed_mps": v, "steer_rad": d}` — Ackermann: the whole actuator state;
* `{"op": "wheels", "left_mps": l, "right_mps": r}` — differential: the whole actuator state.

Steering is clamped to +-max_steer_rad, speeds to +-max_speed_mps. Each tick the applied speed and
steering (or both wheel speeds) get a relative Gaussian actuator error (std actuator_error_rel).

`director/events` edits owned by the world (other actions are ignored):

* `{"action": "add_object", "name", "shape": box|cylinder|polygon|mesh, "size_m" | "radius_m" +
  "height_m" | "points" + "height_m" | "file", "pose": [x, y, theta]}`;
* `{"action": "remove_object", "name"}` — any object, plan walls (`wall_<i>`) and movers included;
* `{"action": "move_object", "name", "pose": [x, y, theta]}` — plan walls' frame is the world frame,
  so for them the pose is a displacement; movers cannot be moved (they follow their path);
* `{"action": "teleport_robot", "pose": [x, y, theta]}` — also clears the contact state;
* `{"action": "set_door", "name", "state": "open" | "closed"}` — a door of the topology: closed, its
  region's outline stands as a solid `door:<name>` of wall height; open, the solid is gone. The
  doors are the `door` regions of the topology file named in `[maps]`, their outlines from its
  regions DXF, read by `world.doors` (the world does not use the control system's maps package);
  a door marked closed there starts closed.

Random numbers per tick, all from the role's R250 stream: one normal_array call of 4 + n_sensors
values (2 actuator, n_sensors range errors, 2 encoder), then one uniform per ray.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from shapely.geometry import Polygon

from bus.errors import ScenarioError
from bus.participant import Context, Participant
from scenarios.robot import RobotConfig, robot_config
from world import kinematics, shapes
from world.config import WORLD_ACTIONS, ObjectSpec, WorldConfig, parse_edit, parse_world
from world.doors import DoorSpec, load_doors
from world.movers import MoverPath
from world.sensors import RangeModel

if TYPE_CHECKING:  # trimesh, Embree and ezdxf load when a world is built, not when the role is looked up
    from world.environment import Environment


def object_solid(spec: ObjectSpec, section_z_m: float, field: str) -> shapes.Solid:
    """The solid of an object spec, in its own frame."""
    if spec.shape == "box":
        return shapes.box(*spec.size_m)
    if spec.shape == "cylinder":
        return shapes.cylinder(spec.radius_m, spec.height_m)
    if spec.shape == "polygon":
        try:
            return shapes.prism(np.asarray(spec.points), 0.0, spec.height_m)
        except ValueError as exc:
            raise ScenarioError(spec.name, f"{field}.points", str(exc), "give a simple polygon") from exc
    from world.importers import mesh_solid
    return mesh_solid(spec.file, field, section_z_m)


def build_environment(config: WorldConfig, robot: RobotConfig) -> tuple[Environment, dict[str, MoverPath]]:
    """The world at time 0: plan walls and furniture, ROS map, mesh, named objects and movers."""
    from world.environment import Environment
    from world.importers import mesh_solid, plan_solids, ros_map_solid
    env = Environment()
    section_z = robot.height_m / 2
    if config.plan is not None:
        for name, solid in plan_solids(config.plan, "world.plan", config.wall_thickness_m, config.wall_height_m,
                                       config.furniture_height_m):
            env.add(name, solid)
    if config.map_yaml is not None:
        env.add("map", ros_map_solid(config.map_yaml, "world.map_yaml", config.wall_height_m))
    if config.mesh is not None:
        env.add("mesh", mesh_solid(config.mesh, "world.mesh", section_z))
    for i, spec in enumerate(config.objects):
        env.add(spec.name, object_solid(spec, section_z, f"world.objects[{i}]"), spec.pose)
    movers = {}
    for spec in config.movers:
        path = MoverPath(spec)
        env.add_cylinder(spec.name, spec.radius_m, spec.height_m, path.pose(0.0))
        movers[spec.name] = path
    return env, movers


def door_solid(door: DoorSpec, height_m: float) -> shapes.Solid:
    """The solid of a closed door: its outline as a prism from the floor to height_m."""
    return shapes.prism(np.asarray(door.outline_m), 0.0, height_m)


def _finite(value: Any) -> float | None:
    """A command field as a float, None when it is not a finite number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


def footprint_at(robot: RobotConfig, pose: tuple[float, float, float]) -> Polygon:
    """The robot's footprint polygon in the world at pose."""
    x, y, th = pose
    c, s = kinematics.trig(th)
    return shapely.polygons(np.array([(x + c * px - s * py, y + s * px + c * py) for px, py in robot.footprint()]))


class World(Participant):
    """SimRob3D as a participant (see the module docstring for the entries it reads and writes)."""

    role = "world"
    period = 1
    reads = ("vital/command", "director/events")

    @classmethod
    def check(cls, scenario, spec) -> None:
        file = str(scenario.path)
        robot = robot_config(scenario)
        config = parse_world(file, scenario.section("world"), scenario.directory)
        env, movers = build_environment(config, robot)
        blocker = env.collision(footprint_at(robot, robot.start_pose))
        if blocker is not None:
            raise ScenarioError(file, "robot.start_pose", f"the robot's footprint overlaps {blocker!r} at the start",
                                "move the start pose into free space")
        names = set(env.names)
        doors = load_doors(scenario)
        for i, event in enumerate(scenario.events):
            if event.action not in WORLD_ACTIONS:
                continue
            field = f"events[{i}]"
            edit = parse_edit(file, field, {"action": event.action, **event.fields}, scenario.directory)
            if edit["action"] == "set_door":
                if edit["name"] not in doors:
                    raise ScenarioError(file, f"{field}.name", f"no door named {edit['name']!r} in the topology",
                                        f"use one of: {', '.join(sorted(doors)) or '(none: [maps] has no topology)'}")
            elif edit["action"] == "add_object":
                name = edit["object"].name
                if name in names:
                    raise ScenarioError(file, f"{field}.name", f"object {name!r} already exists", "choose a new name")
                object_solid(edit["object"], robot.height_m / 2, field)
                names.add(name)
            elif edit["action"] in ("remove_object", "move_object"):
                if edit["name"] not in names:
                    raise ScenarioError(file, f"{field}.name", f"no object named {edit['name']!r} at that time",
                                        f"use one of: {', '.join(sorted(names)[:12])}...")
                if edit["action"] == "move_object" and edit["name"] in movers:
                    raise ScenarioError(file, f"{field}.name", f"{edit['name']!r} is a mover and follows its path",
                                        "edit its [[world.movers]] entry instead")
                if edit["action"] == "remove_object":
                    names.discard(edit["name"])

    # lifecycle -----------------------------------------------------------------------------------
    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        self.file = str(ctx.scenario.path)
        self.robot = robot_config(ctx.scenario)
        self.config = parse_world(self.file, ctx.scenario.section("world"), ctx.scenario.directory)
        self.sensors = RangeModel(self.robot.sensors)
        self.doors = load_doors(ctx.scenario)
        self._reset()

    def _reset(self) -> None:
        self.env, self.movers = build_environment(self.config, self.robot)
        self.static_objects = {o.name for o in self.config.objects}
        for door in self.doors.values():
            if door.closed:
                self.env.add(door.solid_name, door_solid(door, self.config.wall_height_m))
        self.pose = self.robot.start_pose
        self._solids_free: tuple | None = None   # (pose, environment, solids_version) known free of solids
        self._last_footprint: tuple = (None, None)   # (pose, its footprint polygon)
        self.actuator = (0.0, 0.0)         # (speed_mps, steer_rad) or (left_mps, right_mps)
        self.command_tick: int | None = None   # the tick of the last command applied
        self.contact = ""
        self.count = 0
        self.dropped = 0
        self.edits: list[dict[str, Any]] = []

    def state(self) -> dict[str, Any]:
        return {"pose": list(self.pose), "actuator": list(self.actuator), "command_tick": self.command_tick,
                "contact": self.contact, "count": self.count, "dropped": self.dropped,
                "edits": [dict(e) for e in self.edits], "rng": self.ctx.rng.packed_state()}

    def restore(self, state: dict[str, Any]) -> None:
        self._reset()
        for edit in state["edits"]:
            self._apply_edit(edit)
        self.pose = tuple(float(v) for v in state["pose"])
        self.actuator = tuple(float(v) for v in state["actuator"])
        self.command_tick = None if state["command_tick"] is None else int(state["command_tick"])
        self.contact = str(state["contact"])
        self.count = int(state["count"])
        self.dropped = int(state["dropped"])
        rng = dict(state["rng"])                 # the ring as packed_state() gives it, a (250,) uint32 array
        rng["ring"] = [int(word) for word in rng["ring"]]
        self.ctx.rng.restore(rng)

    # inputs ------------------------------------------------------------------------------------
    def _apply_edit(self, event: dict[str, Any]) -> bool:
        """Apply one world edit; False (and nothing changed) when it is malformed or names no object."""
        try:
            edit = parse_edit(self.file, "director/events", event, self.ctx.scenario.directory)
            action = edit["action"]
            if action == "add_object":
                spec = edit["object"]
                if spec.name in self.env:
                    return False
                self.env.add(spec.name, object_solid(spec, self.robot.height_m / 2, "director/events"), spec.pose)
                self.static_objects.add(spec.name)
            elif action == "set_door":
                door = self.doors.get(edit["name"])
                if door is None:
                    return False
                if edit["state"] == "closed" and door.solid_name not in self.env:
                    self.env.add(door.solid_name, door_solid(door, self.config.wall_height_m))
                elif edit["state"] == "open" and door.solid_name in self.env:
                    self.env.remove(door.solid_name)
            elif action == "teleport_robot":
                self.pose = edit["pose"]
                self.contact = ""
            elif edit["name"] not in self.env or (action == "move_object" and edit["name"] in self.movers):
                return False
            elif action == "remove_object":
                self.env.remove(edit["name"])
                self.movers.pop(edit["name"], None)
                self.static_objects.discard(edit["name"])
            else:
                self.env.move(edit["name"], edit["pose"])
        except (ScenarioError, TypeError, ValueError, KeyError):
            return False
        self.edits.append(dict(event))
        return True

    def _apply_command(self, command: Any) -> bool:
        """Update the actuator state from one `vital/command`; False when it is malformed."""
        if not isinstance(command, dict):
            return False
        op = command.get("op")
        number = lambda key: _finite(command.get(key))  # noqa: E731
        r = self.robot
        clamp_v = lambda v: max(-r.max_speed_mps, min(r.max_speed_mps, v))  # noqa: E731
        clamp_d = lambda d: max(-r.max_steer_rad, min(r.max_steer_rad, d))  # noqa: E731
        a, b = self.actuator
        ackermann = r.kind == "ackermann"
        if op == "stop":
            self.actuator = (0.0, b) if ackermann else (0.0, 0.0)
        elif op == "speed" and number("speed_mps") is not None:
            v = clamp_v(number("speed_mps"))
            self.actuator = (v, b) if ackermann else (clamp_v(v - (b - a) / 2), clamp_v(v + (b - a) / 2))
        elif ackermann and op == "turn_relative" and number("steer_rad") is not None:
            self.actuator = (a, clamp_d(b + number("steer_rad")))
        elif ackermann and op == "turn_absolute" and number("steer_rad") is not None:
            self.actuator = (a, clamp_d(number("steer_rad")))
        elif ackermann and op == "drive" and number("speed_mps") is not None and number("steer_rad") is not None:
            self.actuator = (clamp_v(number("speed_mps")), clamp_d(number("steer_rad")))
        elif not ackermann and op == "wheels" and number("left_mps") is not None and number("right_mps") is not None:
            self.actuator = (clamp_v(number("left_mps")), clamp_v(number("right_mps")))
        else:
            return False
        return True

    # physics -----------------------------------------------------------------------------------
    def _rates(self, a: float, b: float) -> tuple[float, float]:
        if self.robot.kind == "ackermann":
            return kinematics.ackermann_rates(a, b, self.robot.wheelbase_m)
        return kinematics.differential_rates(a, b, self.robot.axle_m)

    def _footprint(self, pose: tuple[float, float, float]) -> Polygon:
        """footprint_at(robot, pose), remembering the last one (a step starts where the last one ended)."""
        if self._last_footprint[0] != pose:
            self._last_footprint = (pose, footprint_at(self.robot, pose))
        return self._last_footprint[1]

    def _collision(self, pose: tuple[float, float, float], half_diag_m: float, solids_free: bool) -> str | None:
        """The object the footprint at pose touches (Environment.collision), None when free. solids_free: known
        free of the solids; so is a footprint (within half_diag_m of the pose) far from every solid."""
        solids_free = solids_free or self.env.clear_of_solids(pose[0], pose[1], half_diag_m)
        if solids_free and not self.env.has_cylinders:
            return None
        return self.env.collision(self._footprint(pose), solids_free=solids_free)

    def _move(self, v: float, w: float, dt: float) -> tuple[float, str | None]:
        """Advance the pose along the exact arc, stopping before the first collision; returns the
        fraction of dt travelled and the object hit (None when free)."""
        r = self.robot
        # the pose the last step ended on was tested against the solids then: unless they changed since,
        # only the cylinders (which move every tick) are tested again
        half_diag = math.sqrt((r.length_m / 2 + abs(r.center_x_m)) ** 2 + (r.width_m / 2) ** 2)
        free = self._solids_free == (self.pose, id(self.env), self.env.solids_version)
        blocker = self._collision(self.pose, half_diag, free)
        if blocker is not None:
            return 0.0, blocker
        reach = abs(v) * dt + abs(w) * dt * half_diag
        n = max(1, math.ceil(reach / (0.25 * min(r.length_m, r.width_m))))
        start = self.pose
        for k in range(1, n + 1):
            candidate = kinematics.arc(start, v, w, dt * k / n)
            blocker = self._collision(candidate, half_diag, False)
            if blocker is not None:
                return (k - 1) / n, blocker
            self.pose = candidate
        self._solids_free = (self.pose, id(self.env), self.env.solids_version)
        return 1.0, None

    def step(self, tick: int, bb) -> dict[str, Any]:
        rng, r, dt = self.ctx.rng, self.robot, self.ctx.dt_s
        if bb.changed("director/events"):
            events = bb.get("director/events")
            for event in events if isinstance(events, list) else []:
                if isinstance(event, dict) and event.get("action") in WORLD_ACTIONS and not self._apply_edit(event):
                    self.dropped += 1
        written = bb.written_at("vital/command")
        if written is not None and written != self.command_tick:
            self.command_tick = written
            if not self._apply_command(bb.get("vital/command")):
                self.dropped += 1
        end_s = (tick + 1) * dt
        for name, path in self.movers.items():
            self.env.move(name, path.pose(end_s))

        ns = self.sensors.n_sensors
        noise = rng.normal_array(4 + ns, 0.0, 1.0)
        a = self.actuator[0] * (1.0 + r.actuator_error_rel * float(noise[0]))
        b = self.actuator[1] * (1.0 + r.actuator_error_rel * float(noise[1]))
        v, w = self._rates(a, b)
        fraction, blocker = self._move(v, w, dt)
        events = []
        if blocker is not None and blocker != self.contact:
            self.count += 1
            events.append({"tick": tick, "object": blocker})
        self.contact = blocker or ""

        uniforms = rng.uniform_array(self.sensors.n_rays)  # after the normals: fixed stream layout
        origins, directions = self.sensors.rays(self.pose, uniforms)
        distances, _ = self.env.cast(origins, directions)
        ranges = self.sensors.readings(distances, noise[2:2 + ns])

        enc = noise[2 + ns:]
        if r.kind == "ackermann":
            encoders = {"speed_mps": a * fraction * (1.0 + r.encoder_error_rel * float(enc[0])),
                        "steer_rad": b * (1.0 + r.steer_encoder_error_rel * float(enc[1]))}
        else:
            encoders = {"left_mps": a * fraction * (1.0 + r.encoder_error_rel * float(enc[0])),
                        "right_mps": b * fraction * (1.0 + r.encoder_error_rel * float(enc[1]))}
        obstacles = {name: list(self.env.pose(name)) for name in self.env.names
                     if name in self.movers or name in self.static_objects}
        return {
            "ranges": {"ranges_m": ranges},
            "encoders": encoders,
            "collisions": {"count": self.count, "events": events},
            "truth": {"pose": np.array(self.pose, dtype=np.float64), "obstacles": obstacles,
                      "collided": blocker is not None, "dropped": self.dropped},
        }

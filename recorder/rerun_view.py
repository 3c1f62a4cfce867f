"""Rerun views of a run: maps, mesh, true and estimated pose, particles, rays, metrics on the sim-time timeline."""
from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from bus.codec import Envelope
from bus.errors import ScenarioError

APPLICATION = "simrob"
RRD_NAME = "run.rrd"
Z_MAP_M, Z_ROBOT_M = 0.0, 0.05


def _xyz(xy: np.ndarray, z_m: float) -> np.ndarray:
    """(n, 2) -> (n, 3) at height z_m."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return np.hstack([xy, np.full((len(xy), 1), z_m)])


def probability_colors(p: np.ndarray) -> np.ndarray:
    """(n,) weights -> (n, 3) uint8 colours from blue (least probable) to red (most probable)."""
    p = np.asarray(p, dtype=np.float64)
    span = float(p.max() - p.min()) if p.size else 0.0
    t = (p - p.min()) / span if span > 0 else np.ones_like(p)
    return np.stack([255 * t, 40 + 0 * t, 255 * (1 - t)], axis=1).astype(np.uint8)


def _pose(value: Any) -> tuple[float, float, float] | None:
    if isinstance(value, Mapping) and "pose" in value:
        x, y, theta = (float(v) for v in list(value["pose"])[:3])
        return x, y, theta
    if isinstance(value, Mapping) and {"x_m", "y_m", "theta_rad"} <= set(value):
        return float(value["x_m"]), float(value["y_m"]), float(value["theta_rad"])
    return None


class RerunLogger:
    """Logs a run tick by tick to a Rerun recording stream (a file sink or a live viewer).

    Static: the world's mesh at time 0 (from [world]), the control system's walls and regions (from
    [maps]). Known entries: world/truth {"pose": [x, y, theta]}, world/ranges {"ranges_m": (n,)} (rays drawn
    from the scenario's [sensors] when there is one reading per sensor), world/mesh {"vertices_m":
    (v, 3), "triangles": (t, 3)}, localizer/estimate {x_m, y_m, theta_rad, probability, dispersion_m},
    localizer/particles (n, 4) [x, y, theta, p]; any entry with "path_m" or "waypoints_m" (k, 2) is
    drawn as a line, any with "points" (k, 2) (e.g. localizer/filtered: where the filtered readings
    hit the map) as points, any with a string "state" goes to a text log, numeric top-level fields of
    every dict entry become time series under entries/<role>/<entry>/<field>.
    """

    def __init__(self, stream: rr.RecordingStream, scenario=None):
        self.rec = stream
        self.notes: list[str] = []
        self.truth: tuple[float, float, float] | None = None
        self.states: dict[str, str] = {}
        self.sensors = ()
        self.footprint: np.ndarray | None = None
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        if scenario is not None:
            self._static(scenario)

    def _static(self, scenario) -> None:
        if scenario.section("maps"):
            try:
                from maps.scenario import load_maps

                maps = load_maps(scenario)
            except (ScenarioError, ImportError, OSError) as exc:
                self.notes.append(f"control system map not shown: {exc}")
            else:
                strips = [_xyz(np.vstack([w.points_m, w.points_m[:1]]) if w.closed else w.points_m, Z_MAP_M)
                          for w in maps.plan.walls]
                self.rec.log("world/map/walls", rr.LineStrips3D(strips, colors=[[200, 200, 200]]), static=True)
                if maps.regions is not None:
                    outlines = [_xyz(np.vstack([r.points_m, r.points_m[:1]]), Z_MAP_M) for r in maps.regions.regions]
                    labels = [str(r.id) for r in maps.regions.regions]
                    self.rec.log("world/map/regions", rr.LineStrips3D(outlines, colors=[[90, 160, 90]], labels=labels),
                                 static=True)
        if scenario.section("world"):
            try:
                from scenarios.robot import robot_config
                from world.config import parse_world
                from world.participant import build_environment

                config = parse_world(str(scenario.path), scenario.section("world"), scenario.directory)
                mesh = build_environment(config, robot_config(scenario))[0].mesh()
            except (ScenarioError, ImportError, OSError) as exc:
                self.notes.append(f"world mesh not shown: {exc}")
            else:
                self.rec.log("world/mesh", rr.Mesh3D(vertex_positions=np.asarray(mesh.vertices, dtype=np.float32),
                                                     triangle_indices=np.asarray(mesh.faces, dtype=np.uint32),
                                                     albedo_factor=[150, 150, 170, 120]), static=True)
        if scenario.section("robot") or scenario.section("sensors"):
            try:
                from scenarios.robot import robot_config

                robot = robot_config(scenario)
                self.sensors, self.footprint = robot.sensors, np.asarray(robot.footprint(), dtype=np.float64)
            except (ScenarioError, ImportError) as exc:
                self.notes.append(f"sensor rays not shown: {exc}")

    def log_tick(self, tick: int, sim_ns: int, values: Mapping[str, Any]) -> None:
        """One tick's decoded writes {"role/entry": value} at sim time sim_ns."""
        self.rec.set_time("tick", sequence=tick)
        self.rec.set_time("sim", duration=sim_ns * 1e-9)
        if "world/truth" in values:
            self.truth = _pose(values["world/truth"])
        for key in sorted(values):
            self._entry(key, values[key])

    def _robot(self, path: str, pose: tuple[float, float, float], color: list[int]) -> None:
        x, y, theta = pose
        self.rec.log(path, rr.Arrows3D(origins=[[x, y, Z_ROBOT_M]], vectors=[[0.3 * math.cos(theta),
                                                                             0.3 * math.sin(theta), 0.0]],
                                       colors=[color]))

    def _entry(self, key: str, value: Any) -> None:
        if key == "world/truth" and self.truth is not None:
            self._robot("world/robot/truth", self.truth, [40, 200, 40])
            if self.footprint is not None:
                x, y, theta = self.truth
                c, s = math.cos(theta), math.sin(theta)
                corners = np.vstack([self.footprint, self.footprint[:1]])
                xy = np.stack([x + c * corners[:, 0] - s * corners[:, 1], y + s * corners[:, 0] + c * corners[:, 1]], 1)
                self.rec.log("world/robot/footprint", rr.LineStrips3D([_xyz(xy, Z_ROBOT_M)], colors=[[40, 200, 40]]))
        elif key == "world/mesh" and isinstance(value, Mapping) and "vertices_m" in value:
            self.rec.log("world/mesh", rr.Mesh3D(vertex_positions=np.asarray(value["vertices_m"], dtype=np.float32),
                                                 triangle_indices=np.asarray(value["triangles"], dtype=np.uint32)),
                         static=True)
        elif key == "localizer/particles" and isinstance(value, np.ndarray) and value.ndim == 2 and value.shape[1] >= 4:
            self.rec.log("world/localizer/particles", rr.Points3D(_xyz(value[:, :2], Z_ROBOT_M), radii=0.02,
                                                                  colors=probability_colors(value[:, 3])))
        elif key == "localizer/estimate" and _pose(value) is not None:
            pose = _pose(value)
            self._robot("world/robot/estimate", pose, [230, 120, 30])
            if self.truth is not None:
                error_m = math.hypot(pose[0] - self.truth[0], pose[1] - self.truth[1])
                self.rec.log("metrics/error_m", rr.Scalars(error_m))
            for field, path in (("probability", "metrics/probability"), ("dispersion_m", "metrics/dispersion_m")):
                if isinstance(value.get(field), (int, float)):
                    self.rec.log(path, rr.Scalars(float(value[field])))
        if isinstance(value, Mapping):
            self._generic(key, value)

    def _generic(self, key: str, value: Mapping[str, Any]) -> None:
        ranges = value.get("ranges_m")
        if isinstance(ranges, np.ndarray) and self.truth is not None and len(ranges) == len(self.sensors) > 0:
            x, y, theta = self.truth
            c, s = math.cos(theta), math.sin(theta)
            strips = []
            for sensor, range_m in zip(self.sensors, ranges.tolist()):
                sx, sy = x + c * sensor.x_m - s * sensor.y_m, y + s * sensor.x_m + c * sensor.y_m
                heading = theta + sensor.yaw_rad
                strips.append([[sx, sy, Z_ROBOT_M], [sx + range_m * math.cos(heading),
                                                     sy + range_m * math.sin(heading), Z_ROBOT_M]])
            self.rec.log(f"world/rays/{key}", rr.LineStrips3D(strips, colors=[[240, 80, 80]], radii=0.005))
        points = value.get("points")
        if isinstance(points, np.ndarray) and points.ndim == 2 and points.shape[1] == 2:
            self.rec.log(f"world/{key}", rr.Points3D(_xyz(points, Z_ROBOT_M), radii=0.01, colors=[[240, 200, 40]]))
        for field in ("path_m", "waypoints_m"):
            path = value.get(field)
            if isinstance(path, np.ndarray) and path.ndim == 2 and path.shape[1] >= 2 and len(path) >= 2:
                self.rec.log(f"world/{key}", rr.LineStrips3D([_xyz(path[:, :2], Z_ROBOT_M)], colors=[[60, 120, 240]]))
        state = value.get("state")
        if isinstance(state, str) and self.states.get(key) != state:
            self.states[key] = state
            self.rec.log(f"status/{key}", rr.TextLog(state))
        for field in sorted(value):
            number = value[field]
            if isinstance(number, (int, float)) and not isinstance(number, bool) and math.isfinite(number):
                self.rec.log(f"entries/{key}/{field}", rr.Scalars(float(number)))


class RerunSink:
    """A tick sink for the runtime: logs every closed tick to Rerun, to a spawned viewer (`run --view`)
    and/or to an .rrd file as the run goes."""

    def __init__(self, scenario, run_id: str, spawn: bool = True, rrd: Path | None = None):
        self.rec = rr.RecordingStream(APPLICATION, recording_id=run_id, send_properties=False)
        if spawn and rrd is not None:
            self.rec.spawn(connect=False)
            self.rec.set_sinks(rr.GrpcSink(), rr.FileSink(str(rrd)))
        elif spawn:
            self.rec.spawn()
        elif rrd is not None:
            self.rec.save(rrd)
        self.logger = RerunLogger(self.rec, scenario)
        for note in self.logger.notes:
            self.rec.log("status/notes", rr.TextLog(note), static=True)

    def write_tick(self, tick: int, sim_ns: int, grant: bytes, writes: list[tuple[str, bytes]],
                   fingerprint: bytes) -> None:
        self.logger.log_tick(tick, sim_ns, {key: Envelope.decode(data).v for key, data in writes})

    def flush(self) -> None:
        pass

    def close(self, summary: dict) -> None:
        self.rec.flush()
        self.rec.disconnect()


def rrd_from_recording(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Write `run.rrd` (or `out`) beside a recording, with no viewer and no network; returns its path."""
    from recorder.reader import RunReader

    reader = RunReader(run_dir, quiet=True)
    target = Path(out) if out is not None else reader.segments[0].parent / RRD_NAME
    rec = rr.RecordingStream(APPLICATION, recording_id=reader.metadata["run_id"], send_properties=False)
    rec.save(target)
    try:
        scenario = reader.scenario()
    except ScenarioError as exc:
        scenario = None
        rec.log("status/notes", rr.TextLog(f"scenario not rebuilt: {exc}"), static=True)
    logger = RerunLogger(rec, scenario)
    for note in logger.notes:
        rec.log("status/notes", rr.TextLog(note), static=True)
    for record in reader.ticks():
        logger.log_tick(record.tick, record.sim_ns, record.values())
    for event in reader.events():
        rec.set_time("tick", sequence=event.tick)
        rec.set_time("sim", duration=event.sim_ns * 1e-9)
        rec.log(f"status/events/{event.kind}", rr.TextLog(repr(event.payload), level="WARN" if event.kind == "fault"
                                                          else "INFO"))
    rec.flush()
    rec.disconnect()
    return target

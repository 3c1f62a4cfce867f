"""Rerun views of a run: top-down map, 3D scene, grouped plots and an event log on the sim-time timeline."""
from __future__ import annotations

import math
import shutil
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from bus.codec import Envelope
from bus.errors import ScenarioError
from recorder import rerun_style as style
from recorder.rerun_blueprint import ENTRIES, LOG, MAP, PLOTS, TIMELINE, WORLD, MapBounds, blueprint
from recorder.rerun_control import CONTROL_KEYS, ControlLogger

APPLICATION = "simrob"
RRD_NAME = "run.rrd"
Z_MAP_M, Z_ROBOT_M = 0.0, 0.05
TRAIL_SEGMENT_TICKS = 100
#: Entries drawn or plotted by name; numeric fields of any other dict entry go to entries/<role>/<entry>/<field>.
KNOWN_KEYS = frozenset({"world/truth", "world/ranges", "world/mesh", "world/collisions", "localizer/estimate",
                        "localizer/particles", "localizer/filtered", "vital/command", "director/events"}) | CONTROL_KEYS


def _xyz(xy: np.ndarray, z_m: float) -> np.ndarray:
    """(n, 2) -> (n, 3) at height z_m."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return np.hstack([xy, np.full((len(xy), 1), z_m)])


def _pose(value: Any) -> tuple[float, float, float] | None:
    if isinstance(value, Mapping) and "pose" in value:
        x, y, theta = (float(v) for v in list(value["pose"])[:3])
        return x, y, theta
    if isinstance(value, Mapping) and {"x_m", "y_m", "theta_rad"} <= set(value):
        return float(value["x_m"]), float(value["y_m"]), float(value["theta_rad"])
    return None


def _number(value: Any) -> float | None:
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    return None


def _points(value: Any) -> np.ndarray | None:
    """An (n, 2) float array from an array or list of pairs, else None."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if a.ndim == 2 and a.shape[1] >= 2 and np.isfinite(a[:, :2]).all():
        return a[:, :2]
    if a.size == 0:
        return np.zeros((0, 2))
    return None


class _Trail:
    """A pose trail drawn as segments of TRAIL_SEGMENT_TICKS points, each its own entity: a segment stays
    once complete, so scrubbing back shows the trail up to that time and no tick relogs the whole path.
    A jump longer than jump_m (a relocalization) starts a new strip instead of a line across the map."""

    def __init__(self, rec: rr.RecordingStream, path: str, color: tuple[int, int, int], width_pt: float, order: float):
        self.rec, self.path, self.color, self.width_pt, self.order = rec, path, color, width_pt, order
        self.strips: list[list[tuple[float, float]]] = [[]]
        self.count = 0

    def add(self, x_m: float, y_m: float, jump_m: float) -> None:
        last = self.strips[-1][-1] if self.strips[-1] else None
        if self.count % TRAIL_SEGMENT_TICKS == 0:
            self.strips = [[last]] if last is not None else [[]]   # a new segment starts where the last ended
        if last is not None and math.hypot(x_m - last[0], y_m - last[1]) > jump_m:
            self.strips.append([])
        self.strips[-1].append((x_m, y_m))
        self.count += 1
        self.rec.log(f"{self.path}/{(self.count - 1) // TRAIL_SEGMENT_TICKS:04d}",
                     rr.LineStrips2D([s for s in self.strips if len(s) >= 2], colors=[self.color],
                                     radii=rr.Radius.ui_points(self.width_pt), draw_order=self.order))


class RerunLogger:
    """Logs a run tick by tick to a Rerun recording stream (a file sink or a live viewer).

    Static: the world's mesh and the control system's walls and regions from the scenario. Per tick:
    world/truth (pose, trail, footprint), world/ranges (rays from the true pose, hits and max-range
    readings apart), localizer/estimate (pose, trail, error against the truth of the tick before, probability,
    grouped share, dispersion), localizer/particles (heading marks coloured by weight), localizer/filtered
    (the readings the filter set aside), vital/command, world/collisions and director/events, and the
    control system's entries (recorder.rerun_control). Any other dict entry: "points" (k, 2) drawn as
    points, "path_m"/"waypoints_m" (k, 2) as a line, a string "state" into the log, numeric fields as series.
    """

    def __init__(self, stream: rr.RecordingStream, scenario=None):
        self.rec = stream
        self.notes: list[str] = []
        self.truth: tuple[float, float, float] | None = None
        self.truth_before: tuple[float, float, float] | None = None
        self.estimate: tuple[float, float, float] | None = None
        self.localized: bool | None = None
        self.ever_localized = False
        self.collisions = 0
        self.states: dict[str, str] = {}
        self.sensors = ()
        self.footprint: np.ndarray | None = None
        self.robot_length_m = 0.0
        self.bounds: MapBounds | None = None
        self.regions: dict[int, np.ndarray] = {}
        self.legend: dict[str, tuple[int, int, int]] = {}
        self.trails = {"truth": _Trail(stream, f"{MAP}/truth/trail", style.TRUTH, 1.5, style.ORDER["truth_trail"]),
                       "estimate": _Trail(stream, f"{MAP}/estimate/trail", style.ESTIMATE, 1.0,
                                          style.ORDER["estimate_trail"])}
        self.rec.log(MAP, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)   # y up in the 2D view
        self.rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._series_styles()
        if scenario is not None:
            self._static(scenario)
        self.control = ControlLogger(self)

    # --- static content -----------------------------------------------------------------------------
    def _series_styles(self) -> None:
        for path, name, color in (("error/position_cm", "position error", style.ESTIMATE),
                                  ("confidence/probability", "probability", style.PLAN),
                                  ("confidence/grouped", "grouped share", style.TRUTH),
                                  ("dispersion/dispersion_cm", "dispersion", style.GOAL),
                                  ("collisions/count", "collisions", style.RAY_HIT)):
            self.rec.log(f"{PLOTS}/{path}", rr.SeriesLines(names=name, colors=[color], widths=2.0), static=True)

    def _static(self, scenario) -> None:
        if scenario.section("maps"):
            try:
                from maps.scenario import load_maps

                maps = load_maps(scenario)
            except (ScenarioError, ImportError, OSError) as exc:
                self.notes.append(f"control system map not shown: {exc}")
            else:
                strips = [np.vstack([w.points_m, w.points_m[:1]]) if w.closed else np.asarray(w.points_m)
                          for w in maps.plan.walls]
                if strips:
                    xy = np.vstack(strips)
                    self.bounds = MapBounds(*(float(v) for v in (*xy.min(axis=0), *xy.max(axis=0))))
                self.rec.log(f"{MAP}/walls", rr.LineStrips2D(strips, colors=[style.WALL], radii=rr.Radius.ui_points(2.0),
                                                            draw_order=style.ORDER["walls"]), static=True)
                self.rec.log(f"{WORLD}/map/walls", rr.LineStrips3D([_xyz(s, Z_MAP_M) for s in strips],
                                                                  colors=[style.WALL]), static=True)
                if maps.regions is not None:
                    self.regions = {int(r.id): np.vstack([r.points_m, r.points_m[:1]]) for r in maps.regions.regions}
                    self.rec.log(f"{MAP}/regions", rr.LineStrips2D(list(self.regions.values()), colors=[style.REGION],
                                                                  labels=[str(i) for i in self.regions],
                                                                  radii=rr.Radius.ui_points(1.0),
                                                                  draw_order=style.ORDER["regions"]), static=True)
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
                self._mesh(mesh.vertices, mesh.faces)
        if scenario.section("robot") or scenario.section("sensors"):
            try:
                from scenarios.robot import robot_config

                robot = robot_config(scenario)
                self.sensors, self.footprint = robot.sensors, np.asarray(robot.footprint(), dtype=np.float64)
                self.robot_length_m = float(robot.length_m)
            except (ScenarioError, ImportError) as exc:
                self.notes.append(f"sensor rays not shown: {exc}")

    def _mesh(self, vertices, faces) -> None:
        """Translucent walls, so the floor and what is drawn on it stay visible from above."""
        self.rec.log(f"{WORLD}/mesh", rr.Mesh3D(vertex_positions=np.asarray(vertices, dtype=np.float32),
                                                triangle_indices=np.asarray(faces, dtype=np.uint32),
                                                albedo_factor=[150, 150, 175, 70]), static=True)

    @property
    def mark_m(self) -> float:
        """Length of a pose mark: the robot's length, or 2 % of the map's diagonal."""
        if self.robot_length_m > 0:
            return 1.5 * self.robot_length_m
        return 0.02 * self.bounds.diagonal_m if self.bounds is not None else 0.1

    def show_in_legend(self, name: str, color: tuple[int, int, int]) -> None:
        """Name a colour in the map's legend (drawn right of the map) the first time it is used."""
        if name in self.legend:
            return
        self.legend[name] = color
        if self.bounds is None and self.truth is not None:
            x, y, _ = self.truth
            self.bounds = MapBounds(x - 1, y - 1, x + 1, y + 1)
        if self.bounds is None:
            return
        b = self.bounds
        height_m = b.y_max_m - b.y_min_m
        step = min(0.09 * height_m, 0.72 * height_m / len(self.legend))    # above the colour scale
        x = b.x_max_m + 0.28 * (b.x_max_m - b.x_min_m)
        xy = [[x, b.y_max_m - i * step] for i in range(len(self.legend))]
        self.rec.log(f"{MAP}/legend", rr.Points2D(xy, colors=list(self.legend.values()), labels=list(self.legend),
                                                 radii=rr.Radius.ui_points(6.0), show_labels=True,
                                                 draw_order=style.ORDER["legend"]))

    def _weight_scale(self) -> None:
        """The particles' colour scale, as a strip of thick coloured dashes under the legend."""
        if self.bounds is None:
            return
        b = self.bounds
        width, height = 0.3 * (b.x_max_m - b.x_min_m), 0.03 * (b.y_max_m - b.y_min_m)
        x0, y0 = b.x_max_m + 0.13 * (b.x_max_m - b.x_min_m), b.y_min_m + 0.12 * (b.y_max_m - b.y_min_m)
        n = 16
        dashes = [[[x0 + i * width / n, y0], [x0 + (i + 1) * width / n, y0]] for i in range(n)]
        self.rec.log(f"{MAP}/weight_scale/colours",
                     rr.LineStrips2D(dashes, colors=style.weight_colors(np.linspace(0.0, 1.0, n)), radii=height / 2,
                                     draw_order=style.ORDER["legend"]), static=True)
        self.rec.log(f"{MAP}/weight_scale/labels",
                     rr.Points2D([[x0, y0 - 2.0 * height], [x0 + width, y0 - 2.0 * height],
                                  [x0 + width / 2, y0 + 2.5 * height]],
                                 labels=["0", "1", "particle weight / best"], radii=0.0, show_labels=True,
                                 colors=[style.WALL] * 3, draw_order=style.ORDER["legend"]), static=True)

    # --- per tick ----------------------------------------------------------------------------------
    def log_tick(self, tick: int, sim_ns: int, values: Mapping[str, Any]) -> None:
        """One tick's decoded writes {"role/entry": value} at sim time sim_ns."""
        self.set_time(tick, sim_ns)
        self.truth_before = self.truth
        if "world/truth" in values and _pose(values["world/truth"]) is not None:
            self.truth = _pose(values["world/truth"])
        for key in sorted(values):
            self._entry(key, values[key])

    def set_time(self, tick: int, sim_ns: int) -> None:
        self.rec.set_time("tick", sequence=tick)
        self.rec.set_time(TIMELINE, duration=sim_ns * 1e-9)

    def event(self, kind: str, text: str, level: str = "INFO") -> None:
        """One line of the event log under log/<kind>."""
        self.rec.log(f"{LOG}/{kind}", rr.TextLog(text, level=level))

    def pose_mark(self, path: str, pose: tuple[float, float, float], color, label: str) -> None:
        """A pose as an arrow in the map (and in 3D under world/robot/<name>)."""
        x, y, theta = pose
        vector = [self.mark_m * math.cos(theta), self.mark_m * math.sin(theta)]
        self.rec.log(f"{MAP}/{path}/pose", rr.Arrows2D(origins=[[x, y]], vectors=[vector], colors=[color],
                                                       radii=rr.Radius.ui_points(2.5),
                                                       draw_order=style.ORDER[path]))
        self.rec.log(f"{WORLD}/robot/{path}", rr.Arrows3D(origins=[[x, y, Z_ROBOT_M]], vectors=[[*vector, 0.0]],
                                                          colors=[color]))
        self.trails[path].add(x, y, jump_m=5 * self.mark_m)
        self.show_in_legend(label, color)

    def _entry(self, key: str, value: Any) -> None:
        if key == "world/truth" and self.truth is not None:
            self._truth()
        elif key == "world/ranges" and isinstance(value, Mapping):
            self._rays(value.get("ranges_m"))
        elif key == "world/mesh" and isinstance(value, Mapping) and "vertices_m" in value:
            self._mesh(value["vertices_m"], value["triangles"])
        elif key == "world/collisions" and isinstance(value, Mapping):
            self._collisions(value)
        elif key == "localizer/particles":
            self._particles(value)
        elif key == "localizer/estimate" and _pose(value) is not None:
            self._estimate(value)
        elif key == "localizer/filtered" and isinstance(value, Mapping):
            self._filtered(value)
        elif key == "vital/command" and isinstance(value, Mapping):
            for field in sorted(value):
                if _number(value[field]) is not None:
                    self.rec.log(f"{PLOTS}/command/{field}", rr.Scalars(_number(value[field])))
        elif key == "director/events" and isinstance(value, list):
            for item in value:
                if isinstance(item, Mapping):
                    fields = ", ".join(f"{k} {item[k]}" for k in sorted(item) if k != "action")
                    self.event("operator", f"{item.get('action', '?')}: {fields}" if fields else str(item.get("action")))
        elif key in CONTROL_KEYS:
            self.control.entry(key, value)
        elif isinstance(value, Mapping):
            self._generic(key, value)

    def _truth(self) -> None:
        self.pose_mark("truth", self.truth, style.TRUTH, "true pose + trail")
        if self.footprint is not None:
            x, y, theta = self.truth
            c, s = math.cos(theta), math.sin(theta)
            corners = np.vstack([self.footprint, self.footprint[:1]])
            xy = np.stack([x + c * corners[:, 0] - s * corners[:, 1], y + s * corners[:, 0] + c * corners[:, 1]], 1)
            self.rec.log(f"{MAP}/truth/footprint", rr.LineStrips2D([xy], colors=[style.TRUTH],
                                                                  radii=rr.Radius.ui_points(1.5),
                                                                  draw_order=style.ORDER["truth"]))
            self.rec.log(f"{WORLD}/robot/footprint", rr.LineStrips3D([_xyz(xy, Z_ROBOT_M)], colors=[style.TRUTH]))

    def _rays(self, ranges: Any) -> None:
        if not isinstance(ranges, np.ndarray) or self.truth is None or not 0 < len(ranges) == len(self.sensors):
            return
        x, y, theta = self.truth
        c, s = math.cos(theta), math.sin(theta)
        hits, misses = [], []
        for sensor, range_m in zip(self.sensors, ranges.tolist()):
            sx, sy = x + c * sensor.x_m - s * sensor.y_m, y + s * sensor.x_m + c * sensor.y_m
            heading = theta + sensor.yaw_rad
            ray = [[sx, sy], [sx + range_m * math.cos(heading), sy + range_m * math.sin(heading)]]
            (misses if range_m >= sensor.max_range_m else hits).append(ray)
        self.rec.log(f"{MAP}/rays/hits", rr.LineStrips2D(hits, colors=[style.RAY_HIT], radii=rr.Radius.ui_points(1.0),
                                                        draw_order=style.ORDER["rays"]))
        self.rec.log(f"{MAP}/rays/hit_points", rr.Points2D([r[1] for r in hits], colors=[style.RAY_HIT],
                                                          radii=rr.Radius.ui_points(3.0),
                                                          draw_order=style.ORDER["rays"]))
        self.rec.log(f"{MAP}/rays/max_range", rr.LineStrips2D(misses, colors=[style.RAY_MAX],
                                                             radii=rr.Radius.ui_points(0.75),
                                                             draw_order=style.ORDER["rays"]))
        self.rec.log(f"{WORLD}/rays", rr.LineStrips3D([_xyz(r, Z_ROBOT_M) for r in hits], colors=[style.RAY_HIT],
                                                      radii=0.004))
        self.show_in_legend("sonar ray + hit", style.RAY_HIT)
        if misses:
            self.show_in_legend("sonar ray, max range (no hit)", style.RAY_MAX)

    def _particles(self, value: Any) -> None:
        if not (isinstance(value, np.ndarray) and value.ndim == 2 and value.shape[1] >= 4):
            return
        first = "particles" not in self.states
        self.states["particles"] = "seen"
        order = np.argsort(value[:, 3], kind="stable")            # the heaviest drawn last, on top
        p = value[order]
        length_m = 0.5 * self.mark_m
        vectors = np.stack([length_m * np.cos(p[:, 2]), length_m * np.sin(p[:, 2])], axis=1)
        colors = style.weight_colors(p[:, 3])
        self.rec.log(f"{MAP}/particles", rr.Arrows2D(origins=p[:, :2], vectors=vectors, colors=colors,
                                                     radii=rr.Radius.ui_points(1.0),
                                                     draw_order=style.ORDER["particles"]))
        self.rec.log(f"{WORLD}/localizer/particles", rr.Points3D(_xyz(p[:, :2], Z_ROBOT_M), radii=0.01, colors=colors))
        if first:
            self._weight_scale()

    def _estimate(self, value: Mapping[str, Any]) -> None:
        pose = self.estimate = _pose(value)
        self.pose_mark("estimate", pose, style.ESTIMATE, "estimated pose + trail")
        truth = self.truth_before or self.truth     # the estimate at k is made from the sensing of k - 1
        if truth is not None:
            self.rec.log(f"{PLOTS}/error/position_cm", rr.Scalars(100 * math.hypot(pose[0] - truth[0], pose[1] - truth[1])))
        for field, path in (("probability", "confidence/probability"), ("grouped", "confidence/grouped")):
            if _number(value.get(field)) is not None:
                self.rec.log(f"{PLOTS}/{path}", rr.Scalars(_number(value[field])))
        if _number(value.get("dispersion_m")) is not None:
            self.rec.log(f"{PLOTS}/dispersion/dispersion_cm", rr.Scalars(100 * _number(value["dispersion_m"])))
        localized = value.get("localized")
        if isinstance(localized, bool) and localized != self.localized:
            p = _number(value.get("probability"))
            at = f" at ({pose[0]:.2f}, {pose[1]:.2f}) m" + (f", probability {p:.2f}" if p is not None else "")
            if localized:
                self.event("localizer", ("relocalized" if self.ever_localized else "localized") + at)
                self.ever_localized = True
            elif self.localized:
                self.event("localizer", "lost the pose" + at, level="WARN")
            self.localized = localized

    def _filtered(self, value: Mapping[str, Any]) -> None:
        points = _points(value.get("points"))
        if points is None:
            return
        longer = np.asarray(value.get("longer", np.zeros(len(points), bool)), dtype=bool).reshape(-1)
        if longer.shape != (len(points),):
            longer = np.zeros(len(points), bool)
        colors = [style.FILTERED_LONGER if flag else style.FILTERED for flag in longer.tolist()]
        self.rec.log(f"{MAP}/filtered", rr.Points2D(points, colors=colors, radii=rr.Radius.ui_points(4.0),
                                                    draw_order=style.ORDER["filtered"]))
        if len(points):
            self.show_in_legend("filtered reading (unmapped obstacle)", style.FILTERED)
        if longer.any():
            self.show_in_legend("filtered reading (missing wall)", style.FILTERED_LONGER)

    def _collisions(self, value: Mapping[str, Any]) -> None:
        count = _number(value.get("count"))
        if count is not None:
            self.rec.log(f"{PLOTS}/collisions/count", rr.Scalars(count))
        for item in value.get("events") or ():
            if isinstance(item, Mapping):
                self.event("collision", f"collision with {item.get('object', '?')}", level="WARN")

    def _generic(self, key: str, value: Mapping[str, Any]) -> None:
        points = _points(value.get("points")) if "points" in value else None
        if points is not None:
            self.rec.log(f"{MAP}/entries/{key}/points", rr.Points2D(points, colors=[style.FILTERED],
                                                                   radii=rr.Radius.ui_points(3.0)))
        for field in ("path_m", "waypoints_m"):
            path = _points(value.get(field)) if field in value else None
            if path is not None and len(path) >= 2:
                self.rec.log(f"{MAP}/entries/{key}/{field}", rr.LineStrips2D([path], colors=[style.PLAN]))
        state = value.get("state")
        if isinstance(state, str) and self.states.get(key) != state:
            self.states[key] = state
            self.event(f"state/{key}", state)
        for field in sorted(value):
            if _number(value[field]) is not None:
                self.rec.log(f"{ENTRIES}/{key}/{field}", rr.Scalars(_number(value[field])))


def _stream(run_id: str) -> rr.RecordingStream:
    """A recording with only the run's own timelines (tick, sim): no wall-clock `log_time`, no `log_tick`."""
    rec = rr.RecordingStream(APPLICATION, recording_id=run_id, send_properties=False)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec


class RerunSink:
    """A tick sink for the runtime: logs every closed tick to Rerun, to a spawned viewer (`run --view`)
    and/or to an .rrd file as the run goes; the blueprint goes with it."""

    def __init__(self, scenario, run_id: str, spawn: bool = True, rrd: Path | None = None):
        self.rec = _stream(run_id)
        self.rrd = rrd
        self.logger = RerunLogger(self.rec, scenario)
        layout = blueprint(self.logger.bounds)
        if spawn and rrd is not None:
            self.rec.spawn(connect=False)
            self.rec.set_sinks(rr.GrpcSink(), rr.FileSink(str(rrd)))
            self.rec.send_blueprint(layout)
        elif spawn:
            self.rec.spawn(default_blueprint=layout)
        elif rrd is not None:
            self.rec.save(rrd, default_blueprint=layout)
        for note in self.logger.notes:
            self.rec.log(f"{LOG}/notes", rr.TextLog(note), static=True)

    def write_tick(self, tick: int, sim_ns: int, grant: bytes, writes: list[tuple[str, bytes]],
                   fingerprint: bytes) -> None:
        self.logger.log_tick(tick, sim_ns, {key: Envelope.decode(data).v for key, data in writes})

    def flush(self) -> None:
        pass

    def close(self, summary: dict) -> None:
        self.rec.flush()
        self.rec.disconnect()
        if self.rrd is not None:
            compact_rrd(Path(self.rrd))


def rerun_cli() -> str:
    """The `rerun` command of this environment."""
    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.exists() else (shutil.which("rerun") or "rerun")


def compact_rrd(path: Path) -> Path:
    """Rewrite an .rrd with its chunks compacted (`rerun rrd optimize`, the live-viewer profile: a few large
    chunks per entity instead of one per tick); the recording's and the blueprint's contents are unchanged."""
    compacted = path.with_name(path.name + ".compacting")
    done = subprocess.run([rerun_cli(), "rrd", "optimize", "--profile", "live", str(path), "-o", str(compacted)],
                          capture_output=True, text=True, timeout=600)
    if done.returncode != 0:
        compacted.unlink(missing_ok=True)
        raise RuntimeError(f"rerun rrd optimize {path} failed: {done.stderr.strip()[-500:]}")
    compacted.replace(path)
    return path


def rrd_from_recording(run_dir: str | Path, out: str | Path | None = None, compact: bool = True) -> Path:
    """Write `run.rrd` (or `out`) beside a recording, with its blueprint, no viewer and no network; returns
    its path. The chunks are compacted unless compact=False."""
    from recorder.reader import RunReader

    reader = RunReader(run_dir, quiet=True)
    target = Path(out) if out is not None else reader.segments[0].parent / RRD_NAME
    rec = _stream(reader.metadata["run_id"])
    notes = []
    try:
        scenario = reader.scenario()
    except ScenarioError as exc:
        scenario = None
        notes.append(f"scenario not rebuilt: {exc}")
    logger = RerunLogger(rec, scenario)
    rec.save(target, default_blueprint=blueprint(logger.bounds))
    for note in notes + logger.notes:
        rec.log(f"{LOG}/notes", rr.TextLog(note), static=True)
    events = sorted(reader.events(), key=lambda e: (e.tick, e.kind))
    for record in reader.ticks():
        logger.log_tick(record.tick, record.sim_ns, record.values())
        while events and events[0].tick <= record.tick:
            _recorded_event(logger, events.pop(0))
    for event in events:
        _recorded_event(logger, event)
    rec.flush()
    rec.disconnect()
    return compact_rrd(target) if compact else target


def _recorded_event(logger: RerunLogger, event) -> None:
    """A swap or fault of the recording into the event log, at its own tick."""
    logger.set_time(event.tick, event.sim_ns)
    payload = event.payload if isinstance(event.payload, Mapping) else {"payload": event.payload}
    text = ", ".join(f"{k} {payload[k]}" for k in sorted(payload))
    logger.event(event.kind, f"{event.kind}: {text}", level="WARN" if event.kind == "fault" else "INFO")

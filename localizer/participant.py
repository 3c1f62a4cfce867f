"""The `localizer` role: maps world/ranges and world/encoders to the chosen filter and publishes its estimate."""
from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from bus.errors import ScenarioError
from bus.participant import Context, Participant, Snapshot
from localizer.alias import ALIAS_SHARE, AliasGuard
from localizer.calibration import calibrate
from localizer.config import LocalizerConfig, check_table, parse_config, sensor_layout
from localizer.peak import PeakTest
from localizer.rival import RivalCloud
from localizer.estimate import decimate, estimate_entry
from localizer.sensor_model import SensorModel
from maps.polygon_map import PolygonMap
from maps.scenario import load_maps
from scenarios.robot import robot_config

PARTICLE_ROWS = 500


def _config(scenario: Any, params: Any, impl: str) -> LocalizerConfig:
    return parse_config(str(scenario.path), params, impl)


def plan_clearance(config: LocalizerConfig, robot: Any) -> float:
    return config.clearance_m if config.clearance_m is not None else robot.width_m / 2


def check_sensors_reach(file: str, plan: PolygonMap, layout: Any) -> None:
    """ScenarioError when no free place of the plan (a strided sample of at most 4096 free cells) has a wall
    within the sensors' longest range: every reading would be max range and tell nothing."""
    free = plan.free_grid
    index = free.free_index[:: max(1, free.free_index.size // 4096)]
    nx, ny = free.mask.shape
    xs = free.origin_m[0] + (index // ny + 0.5) * free.cell_m
    ys = free.origin_m[1] + (index % ny + 0.5) * free.cell_m
    reach = float(layout.max_m.max()) + float(np.sqrt(layout.x_m ** 2 + layout.y_m ** 2).max())
    seg = plan.segments_m
    if seg.shape[0]:
        near = np.full(xs.shape[0], np.inf)
        for ax, ay, bx, by in seg:
            ex, ey = bx - ax, by - ay
            length2 = ex * ex + ey * ey
            t = np.clip(((xs - ax) * ex + (ys - ay) * ey) / length2, 0.0, 1.0) if length2 > 0 else 0.0
            dx, dy = xs - ax - t * ex, ys - ay - t * ey
            near = np.minimum(near, dx * dx + dy * dy)
        if float(near.min()) <= reach * reach:
            return
    raise ScenarioError(file, "sensors.max_range_m",
                        f"no free place of the plan has a wall within the sensors' range ({reach:g} m)",
                        "raise max_range_m to the size of the rooms, or check the plan's units")


def build_plan(scenario: Any, config: LocalizerConfig, robot: Any) -> tuple[PolygonMap, Any]:
    """The control system's plan with the localizer's clearance and wall thickness, and the MapSet."""
    section = dict(scenario.section("maps"))
    section["clearance_m"] = plan_clearance(config, robot)
    if config.wall_thickness_m > 0:
        section["wall_thickness_m"] = config.wall_thickness_m
    maps = load_maps(scenario, section)
    return maps.plan, maps


class Localizer(Participant):
    """The thesis's Monte Carlo localizer (`impl = "localizer.participant:Localizer"`); `AmclLocalizer` is the
    modern one in the same role and contract.

    Entries: estimate {x_m, y_m, theta_rad, probability, dispersion_m, grouped, localized, cycles_localized};
    filtered {sensors (k,) int64, readings_m (k,), points (k, 2), longer (k,) bool: the reading was longer
    than the map predicts, i.e. a mapped wall is missing, rather than shorter, an unmapped obstacle};
    particles (≤ 500, 4) x, y, θ, probability, written at the ticks that are multiples of particles_period
    (default 10: the particle set is most of a recording's bytes);
    dropped: readings and encoder values rejected as malformed or non-finite so far.

    Reads functional/map_updates = {"version": int, "ops": [op, ...]}: the full list of edits since the
    start (see maps.PolygonMap.with_updates), applied to the file's map whenever the version changes.
    A checkpoint of the other implementation (a hot-swap thesis <-> amcl) starts this one around the
    last published estimate.
    """

    role = "localizer"
    period = 1
    impl = "thesis"
    reads = ("world/ranges", "world/encoders", "functional/map_updates")

    @classmethod
    def check(cls, scenario: Any, spec: Any) -> None:
        config = _config(scenario, spec.params, cls.impl)
        robot = robot_config(scenario)
        sensor_layout(str(scenario.path), robot)
        plan, maps = build_plan(scenario, config, robot)
        if plan.free_grid.free_index.size == 0:
            raise ScenarioError(str(scenario.path), "maps.plan",
                                f"no free space for the robot: the plan leaves no room {plan_clearance(config, robot):g} m "
                                "off every wall (half the robot's width, or clearance_m)",
                                "check that the plan's walls enclose rooms larger than the robot, or lower "
                                "roles.localizer.clearance_m")
        check_table(str(scenario.path), config, plan.bounds_m)
        check_sensors_reach(str(scenario.path), plan, sensor_layout(str(scenario.path), robot))
        if config.init == "region":
            if maps.regions is None or config.init_region not in maps.regions.ids:
                raise ScenarioError(str(scenario.path), "roles.localizer.init_region",
                                    f"no region {config.init_region} in the regions DXF", "use an id of [maps].regions")

    def setup(self, ctx: Context) -> None:
        self.ctx = ctx
        given = _config(ctx.scenario, ctx.params, self.impl)
        self.robot = robot_config(ctx.scenario)
        self.layout = sensor_layout(str(ctx.scenario.path), self.robot)
        self.base_plan, self.maps = build_plan(ctx.scenario, given, self.robot)
        self.rng = ctx.rng
        self.dropped = 0
        self.map_version: int | None = None
        self.map_ops: list = []
        bounds = self.base_plan.bounds_m
        self.config = replace(given, table_cell_m=given.table_cell(bounds))
        model = self._model(self.base_plan, [])
        self.calibration = None
        if given.needs_calibration:
            world = SensorModel(self.base_plan.segments_m, self.base_plan.bounds_m, self.layout, "exact")
            self.calibration = calibrate(model, self.base_plan.free_grid, self.base_plan.inside_grid, self.rng,
                                         given.calibration_poses, world)
        free = self.base_plan.free_grid
        self.config = given.resolved(self.robot, bounds, self.calibration, free.free_index.size * free.cell_m ** 2)
        self.filter = self._make_filter(self.base_plan, model)
        if self.config.half_turn_guard and self.calibration is not None and \
                self.config.localized_rule == "calibrated" and self.calibration.half_turn_alike >= ALIAS_SHARE:
            self.filter.alias = AliasGuard(model, self.base_plan.inside_grid, self.config.search_power,
                                           self.config.group_radius_m)
        if self.config.rival_cloud and self.calibration is not None and self.config.localized_rule == "calibrated" \
                and self.config.init != "known":
            self.filter.rival = RivalCloud(model, self.base_plan.free_grid, self.base_plan.inside_grid,
                                           self.config.kinematics(self.robot), RivalCloud.size_for(self.config.particles),
                                           self.config.search_power,
                                           self.config.rival_radius_m or self.config.group_radius_m, self.rng)
        if self.config.localized_peak_m > 0 and self.calibration is not None and self.config.localized_rule == "calibrated":
            self.filter.peak = PeakTest(model, self.base_plan.inside_grid, self.config.localized_peak_m,
                                        self.config.alpha_fast, self.config.group_radius_m)
        self.travel_m = 0.0
        self.filter.tracker.min_travel_m = 0.0 if self.config.init == "known" else float(self.config.localized_travel_m)
        self._initialise()
        self.last: dict | None = None

    # --- construction ---------------------------------------------------------------------------
    def _model(self, plan: PolygonMap, ops: list) -> SensorModel:
        c = self.config
        added = [op for op in ops if op.get("op") == "add"]
        if any(op.get("op") == "remove" for op in ops) or c.model == "exact":
            return SensorModel(plan.segments_m, plan.bounds_m, self.layout, "exact")
        extra = plan.segments_m[self.base_plan.segments_m.shape[0]:] if added else None
        return SensorModel(self.base_plan.segments_m, self.base_plan.bounds_m, self.layout, "table",
                           c.table_cell_m, c.table_n_theta, extra_segments_m=extra)

    def _make_filter(self, plan: PolygonMap, model: SensorModel):
        c = self.config
        kin = c.kinematics(self.robot)
        if c.impl == "amcl":
            from localizer.amcl import AMCL
            return AMCL(model, plan, kin, c, self.rng)
        from localizer.mcl import ThesisMCL
        return ThesisMCL(model, plan.free_grid, plan.inside_grid, kin, c.mcl_params(), self.rng)

    def _initialise(self) -> None:
        c = self.config
        if c.init == "known":
            x, y, theta = c.init_pose if c.init_pose is not None else self.robot.start_pose
            self.filter.init_known(x, y, theta, c.init_pos_std_m, c.init_theta_std_rad, c.init_probability)
        elif c.init == "region":
            within = self.maps.regions.cells_within(c.init_region, self.base_plan.free_grid)
            self.filter.init_uniform(within)
        else:
            self.filter.init_uniform()
        if self.filter.rival is not None:
            self.filter.rival.init_uniform()

    # --- the tick -------------------------------------------------------------------------------
    def _apply_map_updates(self, entry: Any) -> None:
        if entry is None:
            return
        if not isinstance(entry, dict) or not isinstance(entry.get("version"), int) or \
                not isinstance(entry.get("ops"), (list, tuple)):
            self.dropped += 1
            return
        if entry["version"] == self.map_version:
            return
        try:
            plan = self.base_plan.with_updates(entry["ops"])
        except (ValueError, TypeError):
            self.dropped += 1
            return
        self.map_version, self.map_ops = entry["version"], list(entry["ops"])
        model = self._model(plan, self.map_ops)
        self.filter.replace_map(model, plan)
        if self.filter.alias is not None:
            self.filter.alias.model = model

    def _encoders(self, entry: Any) -> dict | None:
        if entry is None:
            return None
        names = ("speed_mps", "steer_rad") if self.robot.kind == "ackermann" else ("left_mps", "right_mps")
        try:
            values = {k: float(entry[k]) for k in names}
        except (KeyError, TypeError, ValueError):
            self.dropped += 1
            return None
        if not all(np.isfinite(v) for v in values.values()):
            self.dropped += 1
            return None
        return values

    def _ranges(self, entry: Any) -> np.ndarray | None:
        if entry is None:
            return None
        try:
            readings = np.asarray(entry["ranges_m"], dtype=np.float64).reshape(-1)
        except (KeyError, TypeError, ValueError):
            self.dropped += 1
            return None
        if readings.shape[0] != self.layout.n_sensors:
            self.dropped += 1
            return None
        bad = ~np.isfinite(readings)
        if bad.any():
            self.dropped += int(np.count_nonzero(bad))
            if bad.all():
                return None
            readings = np.where(bad, np.nan, readings)
        return readings

    def step(self, tick: int, bb: Snapshot) -> dict[str, Any]:
        self._apply_map_updates(bb.get("functional/map_updates"))
        if bb.changed("world/encoders"):
            encoders = self._encoders(bb.get("world/encoders"))
            if encoders is not None:
                self.filter.motion(encoders, self.ctx.dt_s)
                self.travel_m += abs(sum(encoders.values())) / len(encoders) * self.ctx.dt_s \
                    if self.robot.kind != "ackermann" else abs(encoders["speed_mps"]) * self.ctx.dt_s
                self.filter.tracker.travel_m = self.travel_m
        readings = self._ranges(bb.get("world/ranges")) if bb.changed("world/ranges") else None
        if readings is not None:
            u = self.filter.update(readings)
            self.last = {"pose": u.pose, "probability": u.probability, "dispersion_m": u.dispersion_m,
                         "grouped": u.grouped, "filtered": u.filtered, "readings": u.filtered_readings_m,
                         "points": u.filtered_points_m, "longer": u.filtered_longer}
        return self._entries(tick)

    def _entries(self, tick: int) -> dict[str, Any]:
        particles = self.filter.particles
        if self.last is None:
            best = int(np.argmax(particles[:, 3]))
            last = {"pose": particles[best, :3], "probability": float(particles[best, 3]),
                    "dispersion_m": 0.0, "grouped": 0.0, "filtered": np.zeros(0, dtype=np.int64),
                    "readings": np.zeros(0), "points": np.zeros((0, 2)), "longer": np.zeros(0, dtype=bool)}
        else:
            last = self.last
        entries = {
            "estimate": estimate_entry(last["pose"], last["probability"], last["dispersion_m"], last["grouped"],
                                       self.filter.tracker),
            "filtered": {"sensors": np.asarray(last["filtered"], dtype=np.int64),
                         "readings_m": np.asarray(last["readings"], dtype=np.float64),
                         "points": np.asarray(last["points"], dtype=np.float64).reshape(-1, 2),
                         "longer": np.asarray(last["longer"], dtype=bool)},
            "dropped": int(self.dropped),
        }
        if tick % self.config.particles_period == 0:
            entries["particles"] = decimate(particles, PARTICLE_ROWS)
        return entries

    # --- checkpoint -----------------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        arrays = ("pose", "filtered", "readings", "points", "longer")
        last = None if self.last is None else {k: (np.asarray(v) if k in arrays else v) for k, v in self.last.items()}
        return {"impl": self.config.impl, "filter": self.filter.state(), "rng": self.rng.state(),
                "dropped": self.dropped, "map_version": self.map_version, "map_ops": self.map_ops, "last": last,
                "travel_m": self.travel_m,
                **({"alias": self.filter.alias.state()} if self.filter.alias is not None else {}),
                **({"rival": self.filter.rival.state()} if self.filter.rival is not None else {}),
                **({"peak": self.filter.peak.state()} if self.filter.peak is not None else {})}

    def restore(self, state: dict[str, Any]) -> None:
        self.rng.restore(state["rng"])
        self.dropped = int(state["dropped"])
        self.travel_m = float(state.get("travel_m", 0.0))
        self.filter.tracker.travel_m = self.travel_m
        if state.get("map_version") is not None:
            self._apply_map_updates({"version": state["map_version"], "ops": state["map_ops"]})
        last = state.get("last")
        self.last = None if last is None else dict(last)
        if state.get("impl") == self.config.impl:
            self.filter.restore(state["filter"])
            if self.filter.alias is not None and state.get("alias") is not None:
                self.filter.alias.restore(state["alias"])
            if self.filter.rival is not None and state.get("rival") is not None:
                self.filter.rival.restore(state["rival"])
            if self.filter.peak is not None and state.get("peak") is not None:
                self.filter.peak.restore(state["peak"])
        elif self.last is not None:
            x, y, theta = (float(v) for v in self.last["pose"])
            self.filter.init_known(x, y, theta, self.config.init_pos_std_m, self.config.init_theta_std_rad,
                                   float(self.last["probability"]))


class AmclLocalizer(Localizer):
    """Likelihood-field (or beam) AMCL with KLD-sampling and augmented-MCL recovery
    (`impl = "localizer.participant:AmclLocalizer"`); same entries as Localizer."""

    impl = "amcl"

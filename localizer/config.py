"""The localizer role's parameters from `[roles.localizer]`, validated at load time (frozen dataclass)."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

import numpy as np

from bus.errors import ScenarioError
from localizer.estimate import LocalizedRule
from localizer.mcl import MCLParams
from localizer.motion import Kinematics
from localizer.sensor_model import SensorLayout

IMPLS = ("thesis", "amcl")
INITS = ("known", "region", "uniform")
MODELS = ("table", "exact")
RULES = ("calibrated", "thesis")
ESTIMATES = ("best", "group_mean")


@dataclass(frozen=True)
class LocalizerConfig:
    """Everything `[roles.localizer]` may set (defaults documented in MCLParams, LocalizedRule, Kinematics).

    A None is derived by `resolved` before the filter is built: with localized_rule = "calibrated" the
    rule's probability, dispersion limit, group similarity and radius and the re-draw threshold come from
    a Calibration of the map and the sensors (localizer.calibration); with "thesis" they are the thesis's
    constants. The motion noise comes from the robot's encoder errors, the table cell from the map's size
    and table_memory_mb.

    init: 'known' (normal spread of init_pos_std_m / init_theta_std_rad around init_pose, default the
    robot's start pose, each particle with init_probability), 'region' (uniform in region init_region),
    'uniform' (the whole free space). clearance_m: margin kept off walls when sampling (default half the
    robot's width). wall_thickness_m: thickness of the map's centre-line walls (as the world extrudes).
    """

    impl: str = "thesis"            # set by the participant class, not a [roles.localizer] key
    particles: int | None = None
    init: str = "uniform"
    init_pose: tuple[float, float, float] | None = None
    init_pos_std_m: float = 0.04
    init_theta_std_rad: float = math.radians(4.0)
    init_probability: float = 0.0
    init_region: int = 0
    selection_power: int = MCLParams.selection_power
    relocalize_below: float | None = None
    relocalize_fraction: float = MCLParams.relocalize_fraction
    distance_filter: bool = MCLParams.distance_filter
    filter_above: float = MCLParams.filter_above
    filter_margin_m: float = MCLParams.filter_margin_m
    filter_margin_frac: float = MCLParams.filter_margin_frac
    tracking_filter: bool = MCLParams.tracking_filter
    tracking_filter_max_sensors: int = MCLParams.tracking_filter_max_sensors
    tracking_filter_shared: bool | None = None   # calibrated rule: true, thesis: false (MCLParams)
    search_power: int | None = None
    estimate: str | None = None
    localized_rule: str = "calibrated"
    calibration_poses: int = 256
    localized_probability: float | None = None
    localized_dispersion_m: float | None = None
    localized_grouped: float = LocalizedRule.grouped
    localized_cycles: int = LocalizedRule.cycles
    group_similarity: float | None = None
    group_radius_m: float | None = None
    noise_distance: float | None = None
    noise_turn: float | None = None
    noise_xy_m: float | None = None
    noise_theta_rad: float = Kinematics.noise_theta_rad
    model: str = "table"
    table_cell_m: float | None = None
    table_n_theta: int = 360
    table_memory_mb: float = 256.0
    clearance_m: float | None = None
    wall_thickness_m: float = 0.0
    particles_period: int = 10      # ticks between two publications of localizer/particles
    # amcl
    sigma_hit_m: float = 0.05
    z_hit: float = 0.9
    z_rand: float = 0.1
    min_particles: int | None = None
    kld_err: float = 0.05
    kld_z: float = 2.33
    kld_bin_m: float = 0.05
    kld_bin_rad: float = math.radians(10.0)
    alpha_slow: float = 0.001
    alpha_fast: float = 0.1
    likelihood: str = "beam"              # measured better than "field" on the Trinity tour; "cone": several beams
    recovery: str = "augmented"           # "augmented": w_slow / w_fast of the readings' mean likelihood
    recovery_fraction: float | None = None   # the share re-drawn per cycle while the readings contradict the estimate
    localized_travel_m: float | None = None
    localized_match: float | None = None       # the readings' smoothed similarity at the estimate must exceed it
    localized_second_mode: float | None = None  # a cluster away from the group must weigh less than this share
    half_turn_guard: bool = True                # calibrated rule: weigh the estimate against its half turn (aliased floors)
    rival_cloud: bool = True                    # calibrated rule, global start: weigh the estimate against a rival search
    localized_peak_m: float = 0.10              # calibrated rule: no pose this far from the estimate scores better (0: off)
    rival_radius_m: float | None = None         # ... for the best pose farther than this from the estimate (group_radius_m)
    cone_beams: int = 5
    likelihood_beams: int | None = None

    @property
    def needs_calibration(self) -> bool:
        """True when the calibrated rule has a threshold left to derive."""
        return self.localized_rule == "calibrated" and None in (
            self.localized_probability, self.localized_dispersion_m, self.group_similarity, self.group_radius_m,
            self.relocalize_below)

    def resolved(self, robot: Any, bounds_m: tuple, calibration: Any = None,
                 free_area_m2: float | None = None) -> "LocalizerConfig":
        """This config with every None derived: the rule from `calibration` (a localizer.calibration.Calibration,
        needed when needs_calibration) or the thesis's constants, the motion noise from the robot's encoder
        errors, the table cell from the map's bounds, the particle count from the free area (500 when it is
        not given). The derivations: docs/localizer-calibration.md."""
        if self.needs_calibration and calibration is None:
            raise ValueError("the calibrated rule needs a Calibration (localizer.calibration.calibrate)")
        if self.localized_rule == "calibrated" and calibration is not None:
            derived = calibrated_rule(calibration)
            derived.update(calibrated_search(calibration))
        else:
            derived = {"localized_probability": LocalizedRule.probability,
                       "localized_dispersion_m": LocalizedRule.dispersion_m,
                       "group_similarity": LocalizedRule.group_similarity,
                       "group_radius_m": LocalizedRule.group_radius_m,
                       "relocalize_below": MCLParams.relocalize_below,
                       "search_power": MCLParams.search_power, "estimate": "best",
                       "noise_xy_m": Kinematics.noise_xy_m, "localized_travel_m": 0.0, "likelihood_beams": 0,
                       "min_particles": MIN_PARTICLES, "recovery_fraction": 0.0,
                       "localized_match": 0.0, "localized_second_mode": 1.0,
                       "tracking_filter_shared": MCLParams.tracking_filter_shared}
        turn_error = robot.steer_encoder_error_rel if robot.kind == "ackermann" else robot.encoder_error_rel
        derived.update(noise_distance=robot.encoder_error_rel, noise_turn=turn_error,
                       table_cell_m=self.table_cell(bounds_m),
                       particles=particles_for(free_area_m2) if free_area_m2 is not None else MCLParams.n_particles)
        if self.localized_rule == "calibrated" and calibration is not None and self.min_particles is None:
            n = int(self.particles or derived["particles"])
            derived["min_particles"] = min(n, max(MIN_PARTICLES, n // MIN_PARTICLES_SHARE))
        return replace(self, **{k: v for k, v in derived.items() if getattr(self, k) is None})

    def table_cell(self, bounds_m: tuple) -> float:
        """table_cell_m, or the finest cell whose table of bounds_m fits table_memory_mb."""
        if self.table_cell_m is not None:
            return self.table_cell_m
        return table_cell_for(bounds_m, self.table_n_theta, self.table_memory_mb)

    def mcl_params(self) -> MCLParams:
        return MCLParams(self.particles, self.selection_power, self.relocalize_below, self.relocalize_fraction,
                         self.distance_filter, self.filter_above, self.filter_margin_m, self.filter_margin_frac,
                         self.tracking_filter, self.tracking_filter_max_sensors, self.rule(),
                         self.search_power or 1, self.estimate == "group_mean",
                         tracking_filter_shared=bool(self.tracking_filter_shared),
                         match_alpha=self.alpha_fast if self.localized_match else 0.0)

    def rule(self) -> LocalizedRule:
        return LocalizedRule(self.localized_probability, self.localized_dispersion_m, self.localized_grouped,
                             self.localized_cycles, self.group_similarity, self.group_radius_m,
                             self.localized_match or 0.0,
                             1.0 if self.localized_second_mode is None else self.localized_second_mode)

    def kinematics(self, robot: Any) -> Kinematics:
        return Kinematics(robot.kind, wheelbase_m=robot.wheelbase_m, track_m=robot.axle_m, rear_axle_x_m=0.0,
                          noise_distance=self.noise_distance, noise_turn=self.noise_turn,
                          noise_xy_m=self.noise_xy_m, noise_theta_rad=self.noise_theta_rad)


#: the calibrated rule's dispersion limit as a share of the resolution (Trinity: 5.7 cm -> 1.9 cm, the
#: thesis's 2 cm; PIPCA: 24 cm -> 8 cm where the thesis measured 2.83 cm while localized and we used 10)
DISPERSION_PER_RESOLUTION = 1.0 / 2.0
#: the calibrated group radius in resolutions: the sensors cannot tell poses apart within about one resolution
#: each way, and the motion noise spreads a converged cloud further (measured on generated floors: 2 L held
#: 50-93 % of a laser cloud that was within 1 cm of the truth)
GROUP_RADIUS_PER_RESOLUTION = 3.0
#: the calibrated probability threshold in standard deviations of the true-pose similarity under its mean
PROBABILITY_STDS = 1.0
#: the smallest table cell the default picks; finer costs memory without changing a sonar's reading
TABLE_CELL_MIN_M = 0.01


#: the calibrated rule: no 'localized' while a cluster two group radii or more from the estimate holds this share of
#: the weight (a cloud split between two alike places)
SECOND_MODE_MAX = 0.02


#: AMCL's KLD minimum: the thesis's rule 100; the calibrated one a quarter of the maximum (a cloud shrunk to 100
#: particles on a wrong pose of an aliased floor was rarely found again by the random injection)
MIN_PARTICLES = 100
MIN_PARTICLES_SHARE = 4
#: the default particle count per square metre of free space, and its limits
PARTICLES_PER_M2 = 200
PARTICLES_MIN, PARTICLES_MAX = 500, 20000
#: the calibrated search power: sim ** k with k = SEARCH_STDS * mean / std, so a particle one standard deviation
#: of the true-pose similarity worse weighs exp(-SEARCH_STDS) as much; at most SEARCH_POWER_MAX
SEARCH_STDS = 0.5
SEARCH_POWER_MAX = 64
#: the calibrated per-cycle position jitter: a quarter of the resolution, at most 5 mm (a laser cloud with
#: L / 40 sat on a bump of the similarity 5-9 cm from the truth; with L / 4 it reached it)
JITTER_PER_RESOLUTION = 1.0 / 4.0
JITTER_MAX_M = 0.005
#: the calibrated dispersion limit is at least this many jitters (the jitter alone spreads a cloud so far)
DISPERSION_PER_JITTER = 5.0
#: ... and at most 4 cm: with 3-5 m sonars (L 17-25 cm) a cloud as wide as L / 2 was declared localized 13-27 cm
#: off on generated floors, where the goal is never more than 10 cm
DISPERSION_MAX_M = 0.04
#: travel before the first 'localized' under the calibrated rule, in resolutions (a still robot's
#: readings cannot tell aliased places apart), at least LOCALIZED_TRAVEL_MIN_M
LOCALIZED_TRAVEL_RESOLUTIONS = 20.0
LOCALIZED_TRAVEL_MIN_M = 0.5
#: AMCL under the calibrated rule: the log-likelihood of S > 4 readings is scaled by 4 / S (a 24-beam laser
#: ring otherwise collapses a uniform cloud onto one particle in the first cycle; 8 still did, 2 was slow)
LIKELIHOOD_BEAMS = 4
#: AMCL under the calibrated rule: the share of particles re-drawn per cycle while the estimate's smoothed
#: similarity is under relocalize_below (the thesis's rule: 0, augmented MCL alone, as before)
RECOVERY_FRACTION = 0.05


def particles_for(free_area_m2: float) -> int:
    """The default particle count: PARTICLES_PER_M2 per m² of free space within [PARTICLES_MIN, PARTICLES_MAX]."""
    return int(min(PARTICLES_MAX, max(PARTICLES_MIN, round(PARTICLES_PER_M2 * free_area_m2))))


def calibrated_jitter(calibration: Any) -> float:
    return min(JITTER_MAX_M, JITTER_PER_RESOLUTION * calibration.resolution_m)


def calibrated_search(calibration: Any) -> dict[str, Any]:
    """The calibrated rule's search weights, estimate, jitter and travel (docs/localizer-calibration.md)."""
    c = calibration
    power = 1 if c.std <= 0 else int(min(SEARCH_POWER_MAX, max(1, round(SEARCH_STDS * c.mean / c.std))))
    return {"search_power": power, "estimate": "group_mean", "noise_xy_m": calibrated_jitter(c),
            "localized_travel_m": max(LOCALIZED_TRAVEL_MIN_M, LOCALIZED_TRAVEL_RESOLUTIONS * c.resolution_m),
            "tracking_filter_shared": True,
            "likelihood_beams": LIKELIHOOD_BEAMS, "recovery_fraction": RECOVERY_FRACTION}


def calibrated_rule(calibration: Any) -> dict[str, float]:
    """The rule's thresholds from a Calibration: probability: half a standard deviation under the true-pose
    similarity's mean (the best of a converged cloud scores about the mean or more); re-draw below its 1 % quantile; the group: particles scoring at least the true pose's mean similarity,
    within one resolution of the best; the dispersion limit a third of the resolution."""
    c = calibration
    return {"localized_probability": c.mean - PROBABILITY_STDS * c.std, "relocalize_below": c.q01, "group_similarity": c.mean,
            "localized_match": c.mean - PROBABILITY_STDS * c.std, "localized_second_mode": SECOND_MODE_MAX,
            "group_radius_m": GROUP_RADIUS_PER_RESOLUTION * c.resolution_m, "localized_dispersion_m": min(DISPERSION_MAX_M, max(DISPERSION_PER_RESOLUTION * c.resolution_m,
                                                                   DISPERSION_PER_JITTER * calibrated_jitter(c)))}


def table_bytes(bounds_m: tuple, cell_m: float, n_theta: int) -> int:
    """Memory of a range table over bounds_m (x0, y0, x1, y1) at cell_m with n_theta headings (uint16)."""
    nx = max(1, math.ceil((bounds_m[2] - bounds_m[0]) / cell_m))
    ny = max(1, math.ceil((bounds_m[3] - bounds_m[1]) / cell_m))
    return 2 * nx * ny * int(n_theta)


def table_cell_for(bounds_m: tuple, n_theta: int, memory_mb: float) -> float:
    """The finest cell (1 cm or more, whole millimetres) whose range table fits memory_mb."""
    budget = memory_mb * 1e6
    area = (bounds_m[2] - bounds_m[0]) * (bounds_m[3] - bounds_m[1])
    cell = max(TABLE_CELL_MIN_M, math.ceil(1000.0 * math.sqrt(2.0 * n_theta * area / budget)) / 1000.0)
    while table_bytes(bounds_m, cell, n_theta) > budget:
        cell += 0.001
    return cell


_FRACTIONS = {"init_probability", "relocalize_below", "relocalize_fraction", "filter_above", "localized_probability",
              "localized_grouped", "group_similarity", "z_hit", "z_rand", "kld_err", "alpha_slow", "alpha_fast", "recovery_fraction",
              "noise_distance", "noise_turn", "filter_margin_frac", "localized_match", "localized_second_mode"}
_CHOICES = {"init": INITS, "model": MODELS, "likelihood": ("beam", "field", "cone"), "recovery": ("augmented", "none"), "localized_rule": RULES,
            "estimate": ESTIMATES}
#: true/false parameters whose default is derived (None)
_BOOLEANS = {"tracking_filter_shared"}
#: integer parameters whose default is derived (None)
_INTEGERS = {"search_power", "particles", "cone_beams", "likelihood_beams", "min_particles"}


def parse_config(file: str, params: Mapping[str, Any], impl: str = "thesis") -> LocalizerConfig:
    """`[roles.localizer]` params -> LocalizerConfig for the implementation `impl` (IMPLS); ScenarioError
    naming the field for anything wrong."""
    known = {f.name: f for f in fields(LocalizerConfig) if f.name != "impl"}
    values: dict[str, Any] = {"impl": impl}
    for key, value in params.items():
        field = f"roles.localizer.{key}"
        if key not in known:
            raise ScenarioError(file, field, "unknown localizer parameter", f"the parameters are: {', '.join(known)}")
        default = known[key].default
        if key in _CHOICES:
            if value not in _CHOICES[key]:
                raise ScenarioError(file, field, f"{value!r} is not one of {_CHOICES[key]}", f"write {key} = \"{_CHOICES[key][0]}\"")
        elif key == "init_pose":
            if (not isinstance(value, (list, tuple)) or len(value) != 3 or
                    not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
                raise ScenarioError(file, field, f"expected [x_m, y_m, theta_rad], got {value!r}", "write three numbers")
            value = tuple(float(v) for v in value)
        elif isinstance(default, bool) or key in _BOOLEANS:
            if not isinstance(value, bool):
                raise ScenarioError(file, field, f"expected true or false, got {value!r}", f"write {key} = true")
        elif isinstance(default, int) or key in _INTEGERS:
            if isinstance(value, bool) or not isinstance(value, int) or value < (0 if key == "init_region" else 1):
                raise ScenarioError(file, field, f"expected a positive integer, got {value!r}", f"write {key} = <integer>")
        else:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ScenarioError(file, field, f"expected a finite number >= 0, got {value!r}", f"write {key} = <number>")
            value = float(value)
            if key in _FRACTIONS and value > 1:
                raise ScenarioError(file, field, f"{value} is a fraction and must be within [0, 1]",
                                    f"write e.g. {key} = 0.9 for 90 %")
            if key in ("table_cell_m", "table_memory_mb", "group_radius_m", "localized_dispersion_m", "sigma_hit_m", "kld_bin_m",
                       "kld_bin_rad") and value <= 0:
                raise ScenarioError(file, field, "must be > 0", "give a positive value")
        values[key] = value
    config = LocalizerConfig(**values)
    if config.init == "region" and config.init_region == 0:
        raise ScenarioError(file, "roles.localizer.init_region", "missing for init = \"region\"",
                            "give the id of a region of the regions DXF")
    if config.impl == "amcl" and None not in (config.particles, config.min_particles) and \
            config.min_particles > config.particles:
        raise ScenarioError(file, "roles.localizer.min_particles", "larger than particles",
                            "keep min_particles <= particles (particles is the KLD maximum)")
    return config


def check_table(file: str, config: LocalizerConfig, bounds_m: tuple) -> None:
    """ScenarioError when the range table an explicit table_cell_m asks for exceeds table_memory_mb."""
    if config.model != "table" or config.table_cell_m is None:
        return
    need = table_bytes(bounds_m, config.table_cell_m, config.table_n_theta)
    if need > config.table_memory_mb * 1e6:
        fit = table_cell_for(bounds_m, config.table_n_theta, config.table_memory_mb)
        raise ScenarioError(file, "roles.localizer.table_cell_m",
                            f"a {config.table_cell_m:g} m range table of this map needs {need / 1e6:.0f} MB, more "
                            f"than table_memory_mb = {config.table_memory_mb:g}",
                            f"leave table_cell_m out (it then picks {fit:g} m), write table_cell_m = {fit:g}, "
                            f"or raise table_memory_mb to {math.ceil(need / 1e6)}")


def sensor_layout(file: str, robot: Any) -> SensorLayout:
    """The robot's range sensors (scenarios.robot.RobotConfig.sensors) as a SensorLayout; ScenarioError when the
    model cannot simulate them (none, or a range the millimetre table cannot hold)."""
    sensors = robot.sensors
    if not sensors:
        raise ScenarioError(file, "sensors", "the robot has no range sensor", "the localizer needs [sensors]")
    for s in sensors:
        if s.max_range_m >= 65.0:
            raise ScenarioError(file, "sensors", f"sensor {s.name!r}: max_range_m {s.max_range_m:g} >= 65 m",
                                "the localizer's range table holds ranges below 65 m")
    arr = lambda name: np.array([getattr(s, name) for s in sensors], dtype=np.float64)  # noqa: E731
    return SensorLayout(arr("x_m"), arr("y_m"), arr("yaw_rad"), arr("aperture_rad"),
                        np.array([s.n_rays for s in sensors], dtype=np.int64), arr("min_range_m"),
                        arr("max_range_m"), arr("error_rel"), arr("error_m"))

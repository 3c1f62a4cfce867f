"""The localizer role's parameters from `[roles.localizer]`, validated at load time (frozen dataclass)."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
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


@dataclass(frozen=True)
class LocalizerConfig:
    """Everything `[roles.localizer]` may set, with the thesis's values as defaults (taken from MCLParams,
    LocalizedRule and Kinematics, which document them).

    init: 'known' (normal spread of init_pos_std_m / init_theta_std_rad around init_pose, default the
    robot's start pose, each particle with init_probability), 'region' (uniform in region init_region),
    'uniform' (the whole free space). clearance_m: margin kept off walls when sampling (default half the
    robot's width). wall_thickness_m: thickness of the map's centre-line walls (as the world extrudes).
    """

    impl: str = "thesis"            # set by the participant class, not a [roles.localizer] key
    particles: int = MCLParams.n_particles
    init: str = "uniform"
    init_pose: tuple[float, float, float] | None = None
    init_pos_std_m: float = 0.04
    init_theta_std_rad: float = math.radians(4.0)
    init_probability: float = 0.0
    init_region: int = 0
    selection_power: int = MCLParams.selection_power
    relocalize_below: float = MCLParams.relocalize_below
    relocalize_fraction: float = MCLParams.relocalize_fraction
    distance_filter: bool = MCLParams.distance_filter
    filter_above: float = MCLParams.filter_above
    filter_margin_m: float = MCLParams.filter_margin_m
    filter_margin_frac: float = MCLParams.filter_margin_frac
    tracking_filter: bool = MCLParams.tracking_filter
    tracking_filter_max_sensors: int = MCLParams.tracking_filter_max_sensors
    localized_probability: float = LocalizedRule.probability
    localized_dispersion_m: float = LocalizedRule.dispersion_m
    localized_grouped: float = LocalizedRule.grouped
    localized_cycles: int = LocalizedRule.cycles
    group_similarity: float = LocalizedRule.group_similarity
    group_radius_m: float = LocalizedRule.group_radius_m
    noise_distance: float = Kinematics.noise_distance
    noise_turn: float = Kinematics.noise_turn
    noise_xy_m: float = Kinematics.noise_xy_m
    noise_theta_rad: float = Kinematics.noise_theta_rad
    model: str = "table"
    table_cell_m: float = 0.01
    table_n_theta: int = 360
    clearance_m: float | None = None
    wall_thickness_m: float = 0.0
    # amcl
    sigma_hit_m: float = 0.05
    z_hit: float = 0.9
    z_rand: float = 0.1
    min_particles: int = 100
    kld_err: float = 0.05
    kld_z: float = 2.33
    kld_bin_m: float = 0.05
    kld_bin_rad: float = math.radians(10.0)
    alpha_slow: float = 0.001
    alpha_fast: float = 0.1
    likelihood: str = "beam"              # measured better than "field" on the Trinity tour

    def mcl_params(self) -> MCLParams:
        return MCLParams(self.particles, self.selection_power, self.relocalize_below, self.relocalize_fraction,
                         self.distance_filter, self.filter_above, self.filter_margin_m, self.filter_margin_frac,
                         self.tracking_filter, self.tracking_filter_max_sensors, self.rule())

    def rule(self) -> LocalizedRule:
        return LocalizedRule(self.localized_probability, self.localized_dispersion_m, self.localized_grouped,
                             self.localized_cycles, self.group_similarity, self.group_radius_m)

    def kinematics(self, robot: Any) -> Kinematics:
        return Kinematics(robot.kind, wheelbase_m=robot.wheelbase_m, track_m=robot.axle_m, rear_axle_x_m=0.0,
                          noise_distance=self.noise_distance, noise_turn=self.noise_turn,
                          noise_xy_m=self.noise_xy_m, noise_theta_rad=self.noise_theta_rad)


_FRACTIONS = {"init_probability", "relocalize_below", "relocalize_fraction", "filter_above", "localized_probability",
              "localized_grouped", "group_similarity", "z_hit", "z_rand", "kld_err", "alpha_slow", "alpha_fast",
              "noise_distance", "noise_turn", "filter_margin_frac"}
_CHOICES = {"init": INITS, "model": MODELS, "likelihood": ("beam", "field")}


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
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise ScenarioError(file, field, f"expected true or false, got {value!r}", f"write {key} = true")
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int) or value < (0 if key == "init_region" else 1):
                raise ScenarioError(file, field, f"expected a positive integer, got {value!r}", f"write {key} = <integer>")
        else:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ScenarioError(file, field, f"expected a finite number >= 0, got {value!r}", f"write {key} = <number>")
            value = float(value)
            if key in _FRACTIONS and value > 1:
                raise ScenarioError(file, field, f"{value} is a fraction and must be within [0, 1]",
                                    f"write e.g. {key} = 0.9 for 90 %")
            if key in ("table_cell_m", "group_radius_m", "localized_dispersion_m", "sigma_hit_m", "kld_bin_m",
                       "kld_bin_rad") and value <= 0:
                raise ScenarioError(file, field, "must be > 0", "give a positive value")
        values[key] = value
    config = LocalizerConfig(**values)
    if config.init == "region" and config.init_region == 0:
        raise ScenarioError(file, "roles.localizer.init_region", "missing for init = \"region\"",
                            "give the id of a region of the regions DXF")
    if config.impl == "amcl" and config.min_particles > config.particles:
        raise ScenarioError(file, "roles.localizer.min_particles", "larger than particles",
                            "keep min_particles <= particles (particles is the KLD maximum)")
    return config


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
                        arr("max_range_m"), arr("error_rel"))

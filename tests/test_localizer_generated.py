"""The localizer's defaults on generated floors: particle count from the free area, the travel before the first
'localized', the sonar-cone model, AMCL escaping a confident wrong pose, and determinism across transports."""
from types import SimpleNamespace

import numpy as np
import pytest

from bus.inproc import run_scenario
from bus.launcher import run_zenoh
from bus.r250 import R250
from localizer.alias import ALIAS_SHARE
from localizer.cone import ConeModel, rank_weights
from localizer.config import PARTICLES_MAX, PARTICLES_MIN, PARTICLES_PER_M2, parse_config, particles_for
from localizer.estimate import LocalizedRule, RuleTracker
from localizer.participant import AmclLocalizer, Localizer
from scenarios import floorgen
from scenarios.experiments.runner import run_job
from scenarios.loader import load_scenario

ROBOT = SimpleNamespace(kind="differential", encoder_error_rel=0.05, steer_encoder_error_rel=0.0)


@pytest.fixture(scope="module")
def small_floor(tmp_path_factory):
    """Seed 1 on 3 x 3 m: a differential robot with 16 sonars, a corridor and two rooms."""
    return floorgen.write_floor(floorgen.generate(1, [3, 3]), tmp_path_factory.mktemp("floor") / "f")


def _role(cls, scenario, **params):
    spec = next(r for r in scenario.roles if r.name == "localizer")
    role = cls()
    role.setup(SimpleNamespace(scenario=scenario, params={**spec.params, **params}, rng=R250(3), dt_s=scenario.dt_s))
    return role


def test_the_particle_count_follows_the_free_area_within_its_limits():
    assert particles_for(1.0) == PARTICLES_MIN and particles_for(10.0) == 10 * PARTICLES_PER_M2
    assert particles_for(400.0) == PARTICLES_MAX
    bounds = (0.0, 0.0, 6.0, 5.0)
    derived = parse_config("t", {"localized_rule": "thesis"}).resolved(ROBOT, bounds, free_area_m2=12.5)
    assert derived.particles == 2500
    given = parse_config("t", {"localized_rule": "thesis", "particles": 700}).resolved(ROBOT, bounds, free_area_m2=12.5)
    assert given.particles == 700
    assert parse_config("t", {"localized_rule": "thesis"}).resolved(ROBOT, bounds).particles == 500   # no area known


@pytest.mark.parametrize("cls", [Localizer, AmclLocalizer])
def test_both_filters_size_their_cloud_from_the_floor(cls, small_floor):
    role = _role(cls, load_scenario(small_floor))
    free = role.base_plan.free_grid
    area = free.free_index.size * free.cell_m ** 2
    assert 3.0 < area < 9.0
    assert role.config.particles == particles_for(area) == role.filter.particles.shape[0]
    # the calibrated rule waits for travel (the sensors' resolution times 20, at least 0.5 m); a known start does not
    assert role.filter.tracker.min_travel_m == pytest.approx(max(0.5, 20 * role.calibration.resolution_m))
    assert _role(cls, load_scenario(small_floor), init="known").filter.tracker.min_travel_m == 0.0


def test_localized_needs_the_travel_as_well_as_the_streak():
    tracker = RuleTracker(LocalizedRule(), min_travel_m=1.0)
    for _ in range(20):
        tracker.update(0.99, 0.001, 1.0)
    assert tracker.streak == 20 and not tracker.localized
    tracker.travel_m = 1.0
    assert tracker.localized


def test_rank_weights_of_the_cone():
    w = rank_weights(5, np.array([1, 5, 50]))
    assert np.allclose(w.sum(axis=1), 1.0)
    assert np.allclose(w[0], 0.2)                          # one random ray: every part alike
    assert w[1, 0] == pytest.approx(1 - 0.8 ** 5) and np.all(np.diff(w[1]) < 0)
    assert w[2, 0] > 0.9999                                # many rays: the reading is the shortest beam


def test_the_cone_likelihood_is_highest_near_the_true_pose(small_floor):
    role = _role(AmclLocalizer, load_scenario(small_floor), likelihood="cone")
    cone = role.filter.cone
    assert isinstance(cone, ConeModel)
    rng = R250(11)
    poses = np.column_stack([role.base_plan.free_grid.sample(rng, 64), np.asarray(rng.uniform_array(64)) * 6.28 - 3.14])
    readings = role.filter.model.sense(poses, rng)
    better = 0
    for pose, reading in zip(poses, readings):
        moved = pose + np.array([0.15, 0.0, 0.0])
        ll = np.log(cone.likelihood(reading, np.stack([pose, moved]), 0.05)).sum(axis=1)
        better += ll[0] > ll[1]
    assert better >= 56                                    # 7 in 8; a moved pose inside a wall scores low too


def _wrong_start_job(path, recovery):
    floor = floorgen.generate(1, [3, 3])
    x, y, theta = floor.start_pose
    # this floor is half-turn alike (localizer.alias): without recovery, the guard that can turn the cloud round is off too
    return {"scenario": str(path), "seed": 1, "impl": "amcl", "series": True,
            "params": {"localized_rule": "calibrated", "init": "known", "init_pose": [x + 1.0, y, theta],
                       "init_probability": 0.99, "recovery": recovery, "half_turn_guard": recovery != "none"}}


def test_amcl_escapes_a_confident_pose_one_metre_down_the_corridor(small_floor):
    """Started at 99 % one metre along the corridor from the truth: the readings' match at the estimate
    falls under the calibrated threshold, uniform particles are injected and the pose is found; without the
    recovery the cloud only drifts with its jitter (measured: found from cycle 53 and tracked within 1-2 cm
    from cycle 225; without recovery 0.99 m down to 0.19 m by cycle 300, under 5 cm only at cycle 394 of 401)."""
    found = np.array(run_job(_wrong_start_job(small_floor, "augmented"))["series"]["error_m"])
    assert found[:5].min() > 0.6
    assert np.median(found[-40:]) < 0.05, f"median error of the last 40 cycles {np.median(found[-40:]):.3f} m"
    stuck = np.array(run_job(_wrong_start_job(small_floor, "none"))["series"]["error_m"])
    assert np.median(found[225:300]) < 0.05
    assert stuck[:300].min() > 0.1, "without recovery the cloud only drifts (measured: 0.99 m to 0.19 m by cycle 300)"


def test_a_generated_floor_runs_the_same_in_process_and_over_zenoh(small_floor, tmp_path):
    scenario = load_scenario(small_floor).with_overrides(ticks=60)
    role = _role(Localizer, scenario)
    assert role.calibration.half_turn_alike >= ALIAS_SHARE and role.filter.alias is not None   # the half-turn guard runs
    assert role.filter.rival is not None                                                       # and the rival cloud
    first = run_scenario(scenario)
    assert run_scenario(scenario).fingerprint == first.fingerprint
    over_zenoh = run_zenoh(scenario, tmp_path / "z", "det-floor", record=False)
    assert over_zenoh.fingerprint == first.fingerprint and over_zenoh.dropped == 0



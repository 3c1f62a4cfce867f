"""No confident wrong pose: a cloud split between two places is never localized, and a floor that looks the same
turned half round is never localized until the readings tell the two poses apart (localizer.alias)."""
import math

import numpy as np
import pytest

from bus.r250 import R250
from localizer.alias import ALIAS_SHARE, LOG_ODDS, AliasGuard, half_turn
from localizer.calibration import calibrate
from localizer.estimate import LocalizedRule, RuleTracker, second_mode
from localizer.sensor_model import SensorLayout, SensorModel
from maps.polygon_map import PolygonMap, Wall

LAYOUT = SensorLayout.ring(16, 0.05)


def _box(name, x0, y0, x1, y1, solid=True):
    return Wall(name, np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64), closed=True, solid=solid)


def _floor(second_box: bool) -> PolygonMap:
    """A 3 x 2 m room with a box in the south-west corner and (second_box) its half-turn in the north-east one:
    then every pose and its half turn about the centre (1.5, 1.0) see exactly the same walls."""
    walls = [_box("room", 0.0, 0.0, 3.0, 2.0, solid=False), _box("a", 0.3, 0.3, 0.8, 0.6)]
    if second_box:
        walls.append(_box("b", 2.2, 1.4, 2.7, 1.7))
    return PolygonMap(walls, clearance_m=0.1, cell_m=0.02)


@pytest.fixture(scope="module")
def symmetric():
    plan = _floor(True)
    return plan, SensorModel(plan.segments_m, plan.bounds_m, LAYOUT)


@pytest.fixture(scope="module")
def lopsided():
    plan = _floor(False)
    return plan, SensorModel(plan.segments_m, plan.bounds_m, LAYOUT)


def test_a_cloud_split_between_two_places_has_a_second_mode():
    rng = R250(5)
    main = np.column_stack([1.0 + 0.01 * np.asarray(rng.normal_array(920, 0.0, 1.0)),
                            1.0 + 0.01 * np.asarray(rng.normal_array(920, 0.0, 1.0))])
    other = main[:80] + np.array([1.2, 0.0])                     # 8 % of the cloud 1.2 m away
    xy = np.vstack([main, other])
    share = second_mode(xy, np.ones(xy.shape[0]), np.array([1.0, 1.0]), 0.15)
    assert share == pytest.approx(0.08, abs=0.005)
    assert second_mode(main, np.ones(920), np.array([1.0, 1.0]), 0.15) == 0.0
    # the grouped share (92 %) and everything else pass: the second mode alone keeps it from 'localized'
    rule = LocalizedRule(probability=0.9, dispersion_m=0.02, grouped=0.9, group_radius_m=0.15, second_mode=0.02)
    tracker = RuleTracker(rule)
    for _ in range(50):
        tracker.update(0.95, 0.01, 0.92, 1.0, share)
    assert not tracker.localized
    for _ in range(11):
        tracker.update(0.95, 0.01, 0.92, 1.0, 0.0)
    assert tracker.localized


def test_the_calibration_finds_the_half_turn_alias_only_where_there_is_one(symmetric, lopsided):
    alike = calibrate(symmetric[1], symmetric[0].free_grid, symmetric[0].inside_grid, R250(3)).half_turn_alike
    unlike = calibrate(lopsided[1], lopsided[0].free_grid, lopsided[0].inside_grid, R250(3)).half_turn_alike
    assert alike >= ALIAS_SHARE and alike > 0.8           # every pose's turned twin sees the same walls
    assert unlike < alike


def _feed(guard, model, true_pose, estimate, cycles, rng):
    """Readings simulated at the true pose (random rays in the cones, sensor noise), weighed at the estimate."""
    flips = 0
    for _ in range(cycles):
        readings = model.sense(true_pose[None, :], rng)[0]
        if guard.update(readings, estimate, 0.0):
            flips += 1
            estimate = half_turn(estimate[None, :], guard.centre)[0]
    return flips, estimate


def test_a_floor_that_looks_the_same_turned_round_is_never_clear(symmetric):
    plan, model = symmetric
    guard = AliasGuard(model, plan.inside_grid, power=12, jump_m=0.2)
    assert guard.centre == pytest.approx((1.5, 1.0), abs=0.03)
    truth = np.array([0.7, 1.2, 0.3])
    flips, _ = _feed(guard, model, truth, truth.copy(), 200, R250(9))
    assert flips == 0 and not guard.clear                      # 200 cycles at the truth: no evidence either way
    assert abs(guard.log_odds) < LOG_ODDS


def test_the_readings_clear_the_true_pose_and_turn_a_cloud_sitting_on_the_alias(lopsided):
    plan, model = lopsided
    truth = np.array([0.55, 0.95, -math.pi / 2])              # facing the one box from 35 cm
    twin = half_turn(truth[None, :], AliasGuard(model, plan.inside_grid, 12, 0.2).centre)[0]
    right = AliasGuard(model, plan.inside_grid, power=12, jump_m=0.2)
    flips, _ = _feed(right, model, truth, truth.copy(), 20, R250(9))
    assert flips == 0 and right.clear
    wrong = AliasGuard(model, plan.inside_grid, power=12, jump_m=0.2)
    flips, estimate = _feed(wrong, model, truth, twin.copy(), 20, R250(9))
    assert flips == 1 and np.allclose(estimate, truth) and wrong.clear


def test_a_jump_of_the_estimate_restarts_the_evidence(lopsided):
    plan, model = lopsided
    guard = AliasGuard(model, plan.inside_grid, power=12, jump_m=0.2)
    truth = np.array([0.55, 0.95, -math.pi / 2])
    _feed(guard, model, truth, truth.copy(), 20, R250(9))
    assert guard.clear
    readings = model.sense(truth[None, :], R250(4))[0]
    guard.update(readings, truth + np.array([1.0, 0.0, 0.0]), 0.0)     # 1 m in one cycle, the robot still
    assert not guard.clear and abs(guard.log_odds) <= 1.0


def test_the_calibrated_rule_judges_the_readings_and_the_second_mode_and_the_thesis_rule_does_not(symmetric):
    from types import SimpleNamespace
    from localizer.config import SECOND_MODE_MAX, parse_config
    plan, model = symmetric
    c = calibrate(model, plan.free_grid, plan.inside_grid, R250(3))
    robot = SimpleNamespace(kind="differential", encoder_error_rel=0.05, steer_encoder_error_rel=0.0)
    derived = parse_config("t", {}).resolved(robot, plan.bounds_m, c)
    assert derived.localized_match == pytest.approx(c.mean - c.std) and derived.localized_second_mode == SECOND_MODE_MAX
    assert derived.tracking_filter_shared is True and derived.mcl_params().match_alpha == derived.alpha_fast
    thesis = parse_config("t", {"localized_rule": "thesis"}).resolved(robot, plan.bounds_m)
    assert (thesis.localized_match, thesis.localized_second_mode, thesis.tracking_filter_shared) == (0.0, 1.0, False)
    assert thesis.mcl_params().match_alpha == 0.0 and thesis.rule().holds(0.95, 0.01, 0.95, 0.0, 0.5)
    own = parse_config("t", {"tracking_filter_shared": False}).resolved(robot, plan.bounds_m, c)
    assert own.tracking_filter_shared is False

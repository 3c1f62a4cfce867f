"""The thesis's MCL on the Trinity plan against a small synthetic robot (exact ray cast + noise).

Trinity (2.48 x 2.48 m, four rooms); the robot drives the central corridor and the west rooms:

    +-----+--+-----+
    | r1  d  | r2  |      start (1.15, 0.20) heading north, waypoints through corridor_c,
    +--  -+  +-d---+      corridor_w, room4 and back
    |  cw       ce |
    +-d--++  +--+--+
    | r4  |  |  d r3
    +-----+--+--+--+
"""
import math
from fractions import Fraction
from pathlib import Path
from types import MappingProxyType, SimpleNamespace

import numpy as np
import pytest

from bus.r250 import R250
from localizer.estimate import LocalizedRule, RuleTracker, dispersion
from localizer.mcl import MCLParams, ThesisMCL, integer_power
from localizer.motion import Kinematics
from localizer.sensor_model import SensorLayout, SensorModel
from localizer.synthetic import SyntheticRobot
from maps.scenario import load_maps

TRINITY = Path(__file__).resolve().parents[1] / "scenarios" / "trinity"
WAYPOINTS = np.array([[1.15, 0.2], [1.15, 1.2], [0.4, 1.23], [0.6, 0.5], [0.63, 1.23], [1.15, 1.25], [1.15, 2.2],
                      [0.5, 2.1], [1.15, 2.1], [1.15, 0.2]])
LAYOUT = SensorLayout.ring(16, 0.03)


def trinity_plan():
    sc = SimpleNamespace(path=TRINITY / "scenario.toml", resolve=lambda rel: (TRINITY / rel).resolve(),
                         section=lambda name: MappingProxyType({}))
    return load_maps(sc, {"plan": "plan.dxf", "clearance_m": 0.03}).plan


PLAN = trinity_plan()
MODEL = SensorModel(PLAN.segments_m, PLAN.bounds_m, LAYOUT)


def make_filter(n, seed, **params):
    return ThesisMCL(MODEL, PLAN.free_grid, PLAN.inside_grid, Kinematics("ackermann", wheelbase_m=0.06),
                     MCLParams(n_particles=n, **params), R250(seed))


def drive(mcl, robot, cycles, on_cycle=None):
    errors, localized = [], []
    for k in range(cycles):
        if on_cycle:
            on_cycle(k, robot)
        encoders, readings = robot.tick()
        mcl.motion(encoders, robot.dt_s)
        u = mcl.update(readings)
        errors.append(math.hypot(u.pose[0] - robot.pose[0], u.pose[1] - robot.pose[1]))
        localized.append(mcl.tracker.localized)
    return np.array(errors), np.array(localized)


def test_dispersion_and_grouped_share_on_a_hand_made_set():
    rule = LocalizedRule()
    xy = np.array([[1.0, 1.0], [1.01, 1.0], [1.0, 1.03], [2.0, 2.0]])
    sim = np.array([0.99, 0.97, 0.96, 0.5])          # the far one is below the group similarity (95 %)
    spread, grouped = dispersion(xy, sim, 0, rule)
    assert spread == pytest.approx((0 + 0.01 + 0.03) / 3)
    assert grouped == pytest.approx(3 / 4)           # three within 5 cm of the best
    sim[3] = 0.96                                    # now the far one counts in the dispersion
    spread, grouped = dispersion(xy, sim, 0, rule)
    assert spread == pytest.approx((0 + 0.01 + 0.03 + math.sqrt(2)) / 4)


def test_localized_rule_needs_more_than_ten_cycles_of_all_three_conditions():
    tracker = RuleTracker(LocalizedRule())
    for _ in range(10):
        assert not tracker.update(0.95, 0.01, 0.95)
    assert tracker.update(0.95, 0.01, 0.95)                 # the 11th cycle
    assert not tracker.update(0.95, 0.03, 0.95)             # dispersion too large resets
    assert tracker.streak == 0
    for args in ((0.90, 0.01, 0.95), (0.95, 0.01, 0.89)):   # probability not > 90 %, grouped < 90 %
        assert not RuleTracker(LocalizedRule()).rule.holds(*args)


def test_integer_power_is_the_power_by_products():
    x = np.linspace(0.0, 1.0, 1001)
    for k in (1, 2, 7, 30, 31):
        assert np.allclose(integer_power(x, k), x ** k, rtol=1e-13, atol=0)
    # dyadic bases whose powers are exact in float64: products give them bit for bit, exp(k log x) would not
    bases = [0.0, 0.25, 0.5, 0.75, 1.0]                 # 3 ** 31 < 2 ** 53: every power below is exact
    for k in (1, 2, 7, 30, 31):
        exact = [float(Fraction(b) ** k) for b in bases]
        assert integer_power(np.array(bases), k).tolist() == exact, k


@pytest.mark.parametrize("tracking, power, best_share", [(True, 1, (0.50, 0.56)), (True, 30, (0.95, 0.98)),
                                                        (False, 30, (0.50, 0.56))])
def test_selection_power_sets_how_strongly_tracking_favours_the_most_similar(tracking, power, best_share):
    """Two halves with similarity 0.95 and 0.85: the literal roulette keeps them nearly even (0.95 / 1.80 =
    53 % for the better half); tracking with power 30 gives it 1 / (1 + (0.85/0.95)**30) = 96 %; searching
    ignores the power."""
    mcl = make_filter(2000, 5, selection_power=power)
    mcl.tracking = tracking
    chosen = mcl.resample(np.repeat([0.95, 0.85], 1000))
    share = np.count_nonzero(chosen < 1000) / chosen.size
    assert best_share[0] < share < best_share[1]


def test_known_start_tracks_the_robot_within_5_cm():
    robot = SyntheticRobot(PLAN.segments_m, LAYOUT, WAYPOINTS, [1.15, 0.2, math.pi / 2], seed=2)
    mcl = make_filter(300, 11)
    mcl.init_known(1.15, 0.2, math.pi / 2, 0.02, math.radians(2))
    errors, localized = drive(mcl, robot, 900)
    assert np.median(errors) < 0.03
    assert np.percentile(errors, 99) < 0.05
    assert localized.any()


def test_kidnapped_robot_is_relocalized():
    robot = SyntheticRobot(PLAN.segments_m, LAYOUT, WAYPOINTS, [1.15, 0.2, math.pi / 2], seed=3)
    mcl = make_filter(500, 12)
    mcl.init_known(1.15, 0.2, math.pi / 2, 0.02, math.radians(2))

    def kidnap(k, r):
        if k == 150:                                      # carried into room1, facing east
            r.pose = np.array([0.45, 1.95, 0.0])
            r.waypoints_m = np.array([[0.75, 2.15], [0.3, 2.2], [0.3, 1.7], [0.75, 1.7]])
            r.target = 0

    modes = []
    errors, localized = drive(mcl, robot, 1100, lambda k, r: (kidnap(k, r), modes.append(mcl.tracking)))
    assert errors[140] < 0.05 and errors[150:160].max() > 0.5   # was right, then wrong after the kidnap
    modes = np.array(modes)                               # the mode each cycle started in
    assert modes[:150].all()                              # a believed start tracks ...
    assert not modes[150:].all()                          # ... a relocalization after the kidnap searches ...
    first_search = 150 + int(np.argmin(modes[150:]))
    assert localized[first_search:].any()                 # ... until localized again ...
    found = first_search + int(np.argmax(localized[first_search:]))
    assert found - 150 < 1664                             # within Table 7.4's range (500: 288-1664 cycles)
    assert modes[found + 1:].all()                        # ... and then tracks again
    # measured: localized again 767 cycles after the kidnap, then 9.8 cm median error (the filter settles
    # about 10 cm off on room1's small loop); 12 cm leaves room for the seeds' spread, not for a lost pose
    assert np.median(errors[-100:]) < 0.12


def filter_case(tracking, changes_m):
    """Three particles at (1.15, 0.68, 90°), 1 cm and 30 cm east of it, all believed at 99 %; the real
    readings are the first one's simulated readings with {sensor: change_m}. Returns `used` (3, 16)."""
    mcl = make_filter(3, 1)
    mcl.tracking = tracking
    poses = np.array([[1.15, 0.68, math.pi / 2], [1.16, 0.68, math.pi / 2], [1.45, 0.68, math.pi / 2]])
    real = MODEL.simulate(poses[:1])[0].copy()
    for sensor, change in changes_m.items():
        real[sensor] = np.clip(real[sensor] + change, 0.01, 1.0)
    _, used, simulated = mcl.similarity(real, poses, np.array([0.99, 0.985, 0.90]))
    return used, real, simulated


def test_the_thesis_filter_drops_only_much_shorter_readings_of_particles_above_95_percent():
    used, real, simulated = filter_case(False, {0: -0.3, 4: +0.3})
    assert simulated[0, 0] - real[0] > 0.03 + 0.15 * simulated[0, 0]
    assert not used[0, 0] and used[0, 4]            # shorter: an unmapped obstacle; longer: kept
    assert used[2].all()                            # 90 %: not selected


def test_the_tracking_filter_drops_disagreements_both_ways_near_the_best_at_most_six():
    used, _, _ = filter_case(True, {0: -0.3, 4: +0.3})
    assert not used[0, 0] and not used[0, 4] and used[0].sum() == 14   # a missing wall is ignored too
    assert used[2].all()                            # 90 % is not within 5 % of the best (99 %)
    used, real, simulated = filter_case(True, {s: -0.05 * (s + 1) for s in range(10)})
    assert np.count_nonzero(~used[0]) == 6          # ten disagree; the six worst are dropped
    gap = simulated[0] - real
    assert set(np.flatnonzero(~used[0])) == set(np.argsort(-gap)[:6])


def test_the_shared_tracking_filter_compares_every_particle_on_the_same_sensors():
    """The readings are exactly the first particle's (the previous best): a particle 30 cm off must score as
    it does without any filter. Per particle, the tracking filter lets it drop the six sensors that
    contradict it most, which hides much of the offset (the converged PIPCA cloud then follows the
    encoders' drift along the corridor, 10 cm at 15 m); shared, it drops only what the best drops."""
    poses = np.array([[1.15, 0.68, math.pi / 2], [1.16, 0.68, math.pi / 2], [1.45, 0.68, math.pi / 2]])
    prior = np.array([0.99, 0.985, 0.98])
    real = MODEL.simulate(poses[:1])[0].copy()
    unfiltered, _, _ = make_filter(3, 1, distance_filter=False).similarity(real, poses, prior)
    scores = {}
    for shared in (False, True):
        mcl = make_filter(3, 1, tracking_filter_shared=shared)
        mcl.tracking = True
        scores[shared], used, _ = mcl.similarity(real, poses, prior)
    assert unfiltered[0] == 1.0 and unfiltered[0] - unfiltered[2] > 0.05
    assert scores[False][2] - unfiltered[2] > 0.05   # per particle the offset is partly hidden (0.69 -> 0.78)
    np.testing.assert_array_equal(scores[True], unfiltered)
    assert used.all()
    real[0] -= 0.3                                   # an unmapped obstacle before sensor 0, seen from the best pose
    _, used, _ = mcl.similarity(real, poses, prior)
    assert not used[:, 0].any() and used[:, 1:].all()   # dropped for every particle, nothing else


@pytest.mark.parametrize("seed", [4])
def test_distance_filter_lowers_the_error_with_an_unmapped_obstacle(seed):
    box = np.array([[1.05, 0.7], [1.25, 0.7], [1.25, 0.78], [1.05, 0.78]])   # in corridor_c, not on the map
    world = np.vstack([PLAN.segments_m, np.hstack([box, np.roll(box, -1, axis=0)])])
    waypoints = np.array([[1.3, 0.2], [1.3, 1.3], [1.3, 0.2]])
    results = {}
    for use_filter in (True, False):
        robot = SyntheticRobot(world, LAYOUT, waypoints, [1.3, 0.2, math.pi / 2], seed=seed)
        mcl = make_filter(300, 20 + seed, distance_filter=use_filter)
        mcl.init_known(1.3, 0.2, math.pi / 2, 0.02, math.radians(2), probability=0.99)
        errors, _ = drive(mcl, robot, 500)
        results[use_filter] = errors.mean()
    assert results[True] < results[False]

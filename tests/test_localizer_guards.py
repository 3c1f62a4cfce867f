"""The calibrated rule's guards on synthetic readings of a generated floor: the shared thesis similarity, the match
that leaves out a minority of outlier readings, the peak test and the rival cloud."""
from types import SimpleNamespace

import numpy as np
import pytest

from bus.r250 import R250
from localizer.participant import Localizer
from localizer.peak import PeakTest
from localizer.rival import RivalCloud
from localizer.sensor_model import thesis_similarity
from scenarios import floorgen
from scenarios.loader import load_scenario


@pytest.fixture(scope="module")
def role(tmp_path_factory):
    """Seed 1 on 3 x 3 m (16 sonars to 3 m), its localizer set up with the defaults and a uniform start."""
    path = floorgen.write_floor(floorgen.generate(1, [3, 3]), tmp_path_factory.mktemp("floor") / "f")
    scenario = load_scenario(path)
    spec = next(r for r in scenario.roles if r.name == "localizer")
    out = Localizer()
    out.setup(SimpleNamespace(scenario=scenario, params=dict(spec.params), rng=R250(3), dt_s=scenario.dt_s))
    return out


def _truth(role, seed=5):
    rng = R250(seed)
    xy = role.base_plan.free_grid.sample(rng, 1)[0]
    return np.array([xy[0], xy[1], 0.3]), rng


def test_the_thesis_similarity_by_its_formula():
    readings = np.array([1.0, np.nan, 0.5, 2.0])
    simulated = np.array([[1.0, 3.0, 0.5, 2.0], [0.0, 0.0, 0.0, 0.0]])
    span2 = np.array([1.0, 4.0, 1.0, 4.0])
    sim = thesis_similarity(readings, simulated, span2)
    assert sim[0] == 1.0
    assert sim[1] == pytest.approx(1.0 - np.sqrt(1.0 + 0.25 + 4.0) / np.sqrt(6.0))
    assert thesis_similarity(np.full(4, np.nan), simulated, span2).tolist() == [0.0, 0.0]


def test_the_match_leaves_out_a_minority_of_readings_longer_than_the_map(role):
    mcl, model = role.filter, role.filter.model
    truth, rng = _truth(role)
    readings = model.sense(truth[None, :], rng)[0]
    clean = mcl.match(readings, truth)
    seen_through = readings.copy()
    seen_through[:3] = model.layout.max_m[:3]                 # a wall gone: three sensors read to their range
    assert mcl.match(seen_through, truth) > clean - 0.02
    plain = float(thesis_similarity(seen_through, model.simulate(truth[None, :]), model.layout.span2_m2)[0])
    assert plain < mcl.match(seen_through, truth)
    off = truth + np.array([0.4, 0.0, 0.0])                   # a pose 40 cm off is contradicted by most readings
    assert mcl.match(readings, off) < clean - 0.03            # measured: 0.94 against 0.98


def test_the_peak_test_clears_the_true_pose_and_refuses_one_beside_it(role):
    """At 12 places, 40 cycles of readings each: the last 20 judged (measured: 209 of 240 at the truth, 0 beside it)."""
    model, inside = role.filter.model, role.base_plan.inside_grid
    rng = R250(5)
    at_truth = beside = 0
    for xy in role.base_plan.free_grid.sample(rng, 12):
        truth = np.array([xy[0], xy[1], 0.3])
        a, b = PeakTest(model, inside, 0.10, 0.1, 0.3), PeakTest(model, inside, 0.10, 0.1, 0.3)
        for cycle in range(40):
            readings = model.sense(truth[None, :], rng)[0]
            a.update(readings, truth, 0.0)
            b.update(readings, truth + np.array([0.15, 0.0, 0.0]), 0.0)
            if cycle >= 20:
                at_truth, beside = at_truth + a.clear, beside + b.clear
    assert at_truth >= 0.7 * 240                   # the true pose is the peak most of the time
    assert beside <= 0.05 * 240                    # 15 cm beside it, the pose 10 cm towards the truth scores better


def test_the_rival_cloud_finds_the_truth_when_the_estimate_is_elsewhere(role):
    model, c = role.filter.model, role.config
    truth, rng = _truth(role)
    others = role.base_plan.free_grid.sample(R250(9), 64)
    far = others[np.hypot(others[:, 0] - truth[0], others[:, 1] - truth[1]) > 1.0][0]
    wrong = np.array([far[0], far[1], truth[2]])              # an estimate a metre or more from the truth
    rival = RivalCloud(model, role.base_plan.free_grid, role.base_plan.inside_grid, c.kinematics(role.robot),
                       RivalCloud.size_for(c.particles), c.search_power, c.group_radius_m, R250(7))
    right = RivalCloud(model, role.base_plan.free_grid, role.base_plan.inside_grid, c.kinematics(role.robot),
                       RivalCloud.size_for(c.particles), c.search_power, c.group_radius_m, R250(7))
    rival.init_uniform()
    right.init_uniform()
    wins, clear = 0, []
    for _ in range(80):
        readings = model.sense(truth[None, :], rng)[0]
        wins += rival.update(readings, wrong)
        right.update(readings, truth)
        clear.append(right.clear)
    assert wins > 0 and not rival.clear                          # the rival explains the readings better
    assert all(clear[-20:])                                      # no rival beats the true pose

"""AMCL on the Trinity plan against the synthetic robot: tracking, KLD-sampling shrinking the particle
set once the pose is known, and augmented-MCL recovery of a kidnapped robot."""
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_localizer_filter import LAYOUT, MODEL, PLAN, WAYPOINTS  # noqa: E402

from bus.r250 import R250  # noqa: E402
from localizer.amcl import AMCL, kld_count  # noqa: E402
from localizer.config import parse_config  # noqa: E402
from localizer.motion import Kinematics  # noqa: E402
from localizer.synthetic import SyntheticRobot  # noqa: E402


ROBOT = SimpleNamespace(kind="ackermann", encoder_error_rel=0.10, steer_encoder_error_rel=0.10)


def make(n, seed, **params):
    given = parse_config("test", {"particles": n, "localized_rule": "thesis", **params}, "amcl")
    config = given.resolved(ROBOT, PLAN.bounds_m)
    kin = Kinematics("ackermann", wheelbase_m=0.06, noise_xy_m=config.noise_xy_m, noise_theta_rad=config.noise_theta_rad)
    return AMCL(MODEL, PLAN, kin, config, R250(seed))


def test_kld_count_grows_with_bins():
    k = np.array([1, 2, 10, 100])
    n = kld_count(k, 0.05, 2.33)
    assert n[0] == 1 and np.all(np.diff(n) > 0) and 200 < n[2] < 230   # 9/0.1 (1 - 2/81 + sqrt(2/81) 2.33)^3 = 217


@pytest.mark.parametrize("likelihood", ["beam", "field"])
def test_tracks_and_shrinks_the_particle_set(likelihood):
    robot = SyntheticRobot(PLAN.segments_m, LAYOUT, WAYPOINTS, [1.15, 0.2, math.pi / 2], seed=5)
    f = make(2000, 6, likelihood=likelihood)
    f.init_known(1.15, 0.2, math.pi / 2, 0.02, math.radians(2))
    errors, sizes = [], []
    for _ in range(400):
        encoders, readings = robot.tick()
        f.motion(encoders, robot.dt_s)
        u = f.update(readings)
        errors.append(math.hypot(u.pose[0] - robot.pose[0], u.pose[1] - robot.pose[1]))
        sizes.append(f.particles.shape[0])
    assert np.median(errors) < 0.03 and np.percentile(errors, 95) < 0.06
    assert max(sizes[100:]) < 1000                         # far below the 2000 maximum once localized


def test_augmented_mcl_recovers_from_a_kidnapping():
    robot = SyntheticRobot(PLAN.segments_m, LAYOUT, WAYPOINTS, [1.15, 0.2, math.pi / 2], seed=7)
    f = make(2000, 8, min_particles=300)
    f.init_known(1.15, 0.2, math.pi / 2, 0.02, math.radians(2))
    errors = []
    for k in range(1200):
        if k == 200:
            robot.pose = np.array([0.45, 1.95, 0.0])
            robot.waypoints_m = np.array([[0.75, 2.15], [0.3, 2.2], [0.3, 1.7], [0.75, 1.7]])
            robot.target = 0
        encoders, readings = robot.tick()
        f.motion(encoders, robot.dt_s)
        u = f.update(readings)
        errors.append(math.hypot(u.pose[0] - robot.pose[0], u.pose[1] - robot.pose[1]))
    errors = np.array(errors)
    assert np.median(errors[150:200]) < 0.05 and errors[200:210].max() > 0.5
    # found again at tracking accuracy (measured: median 0.42 cm, max 0.59 cm over the last 100 cycles)
    assert np.median(errors[-100:]) < 0.02 and errors[-100:].max() < 0.03

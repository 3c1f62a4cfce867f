"""End to end, the five-role stack from an unknown start, judged from the recording against the world's truth
(scenarios.metrics.navigation_trace): the ten goals of Tab. 7.8 reached in order without a collision; a
robot carried off mid-run (a `teleport_robot` event) notices, wanders, relocalizes and reaches the goal
it was going to.

    wander -> localized -> plan -> goal 1 -> ... -> goal 10          (navigate-global, one run)
    ... -> goal 1 -> teleport at tick 2000 -> lost -> wander -> localized -> plan -> goal 2
"""
import math
from pathlib import Path

import numpy as np
import pytest

from scenarios.experiments.navigation import GOALS
from scenarios.experiments.navigation_global import (KIDNAP_POSE, SETTLED_M, goals_reached, kidnap_measures,
                                                     record)

GOAL_TOLERANCE_M = 0.05        # [roles.functional] goal_tolerance_m: the true position stops within it
LOCALIZER_ERROR_M = 0.03       # the estimate's error the goal tolerance is measured with
KIDNAP_TICK = 2000


@pytest.mark.slow
@pytest.mark.timeout(1800)           # 9,000 ticks of the five roles: minutes, more under load
def test_the_ten_goals_are_reached_in_order_from_an_unknown_start_without_collision(tmp_path):
    trace = record({"seed": 1, "ticks": 9000, "particles": 500, "kidnap_tick": None}, Path(tmp_path))
    reached = goals_reached(trace, GOALS)
    assert [g["goal_index"] for g in reached] == list(range(len(GOALS))), reached
    assert trace.collisions[-1] == 0
    for g in reached:                # the estimate within 5 - 2 cm (goal_margin_m): measured 2.7-3.6 cm
        assert g["true_distance_m"] <= GOAL_TOLERANCE_M, g
        assert g["error_m"] <= LOCALIZER_ERROR_M, g
    first = int(np.flatnonzero(trace.localized)[0])
    assert set(trace.state[1:first].tolist()) == {"wandering"}        # no plan followed before localized
    assert trace.entered("wandering", "lost") == []                   # the thesis: no relocalization


@pytest.mark.slow
@pytest.mark.timeout(1800)           # the wander to relocalize is long on seed 1 (4,835 ticks): 8,000 ticks in all
def test_a_kidnapped_robot_notices_relocalizes_and_reaches_the_goal_it_was_going_to(tmp_path):
    trace = record({"seed": 1, "ticks": 8000, "particles": 500, "kidnap_tick": KIDNAP_TICK}, Path(tmp_path))
    reached = goals_reached(trace, GOALS)
    k = kidnap_measures(trace, KIDNAP_TICK, reached)
    moved = trace.true_m[KIDNAP_TICK + 1]                               # the world applies it at the next tick
    assert math.hypot(moved[0] - KIDNAP_POSE[0], moved[1] - KIDNAP_POSE[1]) < 0.01
    assert trace.state[KIDNAP_TICK] in ("following_plan", "reversing") and k["goal_index"] == 1
    assert k["noticed_tick"] is not None and k["noticed_tick"] - KIDNAP_TICK < 400, k
    assert k["relocalized_tick"] is not None, k
    assert k["relocalized_error_m"] <= 0.10, k               # measured 3.8 cm: the estimate settles later
    assert k["settled_tick"] is not None and k["settled_tick"] < k["next_goal"]["tick"], k   # within 5 cm
    assert np.nanmax(trace.error_m()[k["settled_tick"]:k["next_goal"]["tick"] + 1]) <= SETTLED_M
    assert k["next_goal"] is not None and k["next_goal"]["goal_index"] == k["goal_index"], k
    assert k["next_goal"]["true_distance_m"] <= GOAL_TOLERANCE_M, k         # measured 2.6 cm
    assert trace.collisions[-1] == 0

"""scenarios.metrics: the localizer's real error, read from a recording against the world's truth.

    tick k: world/truth (pose after k) ; localizer/estimate made from the sensing of tick k-1
    error(k) = |estimate(k) - truth(k-1)| ; after = ticks from the first localized estimate on
"""
import hashlib
import math

import pytest

from bus.codec import Envelope, digest, encode_value
from recorder import synthetic
from recorder.writer import RunWriter
from scenarios.metrics import localization_metrics

ERRORS_M = [None, 0.5, 0.4, 0.3, 0.02, 0.04, 0.01, 0.03, 0.05, 0.02]   # per tick; None: no estimate
LOCALIZED_FROM = 4


def record(folder, estimates: bool = True, localized_from: int | None = LOCALIZED_FROM):
    """Ten ticks: the robot at x = 0.1 k, an estimate ERRORS_M[k] north of the truth of tick k-1, a
    collision counter that reaches 2; returns the run folder."""
    scenario = synthetic.write_scenario(folder / "scenario", ticks=len(ERRORS_M))
    writer = RunWriter(folder / "run" / "run.mcap", scenario, "metrics", ["world", "localizer"])
    chain = bytes(32)
    for tick, error_m in enumerate(ERRORS_M):
        values = {"world/truth": {"pose": [0.1 * tick, 0.0, 0.0]}}
        if tick in (6, 8):
            values["world/collisions"] = {"count": tick // 4, "events": []}
        if estimates and error_m is not None:
            localized = localized_from is not None and tick >= localized_from
            values["localizer/estimate"] = {"x_m": 0.1 * (tick - 1), "y_m": error_m, "theta_rad": 0.0,
                                            "localized": localized}
        writes = [(key, Envelope(tick, key.split("/")[0], tick + 1, values[key]).encode()) for key in sorted(values)]
        grant = encode_value({"tick": tick, "sim_ns": tick * 50_000_000, "due": ["localizer", "world"],
                              "fingerprint": chain})
        folded = hashlib.sha256(chain + tick.to_bytes(8, "little"))
        for key, data in writes:
            folded.update(key.encode() + digest(data))
        chain = folded.digest()
        writer.write_tick(tick, tick * 50_000_000, grant, writes, chain)
    writer.close({"ticks": len(ERRORS_M)})
    return folder / "run"


def test_errors_are_against_the_truth_of_the_tick_before_and_counted_from_the_first_localized(tmp_path):
    metrics = localization_metrics(record(tmp_path))
    after = ERRORS_M[LOCALIZED_FROM:]
    assert metrics.estimates == 9
    assert metrics.first_localized_tick == LOCALIZED_FROM
    # against the truth of the same tick every error would be 10 cm larger in x
    assert metrics.mean_error_after_localized_m == pytest.approx(sum(after) / len(after), abs=1e-12)
    assert metrics.max_error_after_localized_m == pytest.approx(0.05, abs=1e-12)
    assert metrics.final_error_m == pytest.approx(0.02, abs=1e-12)
    assert metrics.collisions == 2                   # the last count written, not the number of writes


def test_never_localized_has_no_error_after_localizing(tmp_path):
    metrics = localization_metrics(record(tmp_path, localized_from=None))
    assert metrics.first_localized_tick is None
    assert metrics.mean_error_after_localized_m is None and metrics.max_error_after_localized_m is None
    assert metrics.final_error_m == pytest.approx(math.hypot(0.0, 0.02), abs=1e-12)


def test_a_run_without_estimates_has_no_metrics(tmp_path):
    assert localization_metrics(record(tmp_path, estimates=False)) is None


def record_values(folder, ticks: list[dict]):
    """A recording of the given per-tick {key: value} writes (owner = the key's role); returns its folder."""
    scenario = synthetic.write_scenario(folder / "scenario", ticks=len(ticks))
    roles = sorted({key.split("/")[0] for values in ticks for key in values})
    writer = RunWriter(folder / "run" / "run.mcap", scenario, "metrics", roles)
    for tick, values in enumerate(ticks):
        writes = [(key, Envelope(tick, key.split("/")[0], tick + 1, values[key]).encode()) for key in sorted(values)]
        grant = encode_value({"tick": tick, "sim_ns": tick * 50_000_000, "due": roles, "fingerprint": bytes(32)})
        writer.write_tick(tick, tick * 50_000_000, grant, writes, bytes(32))
    writer.close({"ticks": len(ticks)})
    return folder / "run"


def _state(state: str, reason: str, since: int, goal=(1.0, 0.0)) -> dict:
    return {"state": state, "behaviours": [], "goal_index": 0, "goal_m": None if goal is None else list(goal),
            "reason": reason,
            "since_tick": since}


def test_navigation_counts_goals_reached_against_the_truth_requests_by_reason_and_map_edits(tmp_path):
    from scenarios.metrics import navigation_metrics
    following = _state("following_plan", "plan_ok", 1)
    ticks = [{"world/truth": {"pose": [0.0, 0.0, 0.0]}, "functional/state": _state("wandering", "start", 0),
              "functional/plan_request": {"request_id": 1, "reason": "new_goal"}},
             {"world/truth": {"pose": [0.96, 0.0, 0.0]}, "functional/state": following,
              "functional/plan_request": {"request_id": 2, "reason": "blocked"}},
             {"world/truth": {"pose": [0.97, 0.0, 0.0]}, "functional/state": following,
              "functional/map_updates": {"version": 1, "ops": [{"op": "remove", "id": "w"}]}},
             {"world/truth": {"pose": [0.97, 0.0, 0.0]}, "functional/state": _state("stopped", "goal_reached", 3, None),
              "world/collisions": {"count": 1, "events": []}},
             {"world/truth": {"pose": [0.97, 0.0, 0.0]}, "functional/state": _state("stopped", "goal_reached", 3, None),
              "functional/plan_request": {"request_id": 3, "reason": "blocked"}}]
    metrics = navigation_metrics(record_values(tmp_path, ticks))
    assert [t for t, _ in metrics.goals_reached] == [3]             # entered once, held for two ticks
    assert metrics.goals_reached[0][1] == pytest.approx(0.03)       # the truth of tick 2 against the goal
    assert metrics.plan_requests == {"blocked": 2, "new_goal": 1}
    assert metrics.map_changes == 1 and metrics.collisions == 1
    assert (metrics.final_state, metrics.final_reason) == ("stopped", "goal_reached")


def test_a_run_without_a_functional_layer_has_no_navigation_metrics(tmp_path):
    from scenarios.metrics import navigation_metrics
    assert navigation_metrics(record(tmp_path)) is None


def test_navigation_trace_pairs_each_estimate_with_the_truth_it_was_made_from(tmp_path):
    from scenarios.metrics import navigation_trace
    trace = navigation_trace(record(tmp_path))
    assert trace.tick.tolist() == list(range(len(ERRORS_M)))
    assert trace.true_m[:, 0].tolist() == pytest.approx([0.1 * k for k in range(len(ERRORS_M))])
    errors = trace.error_m()
    assert math.isnan(errors[0]) and errors[1:].tolist() == pytest.approx(ERRORS_M[1:])
    assert trace.localized.tolist() == [k >= LOCALIZED_FROM for k in range(len(ERRORS_M))]
    assert trace.collisions.tolist() == [0] * 6 + [1, 1, 2, 2]
    assert set(trace.state.tolist()) == {""} and trace.entered("wandering") == []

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

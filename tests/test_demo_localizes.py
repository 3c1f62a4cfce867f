"""The default scenario (trinity: world, scripted tour, thesis MCL from an unknown start) localizes, and
the run's metrics, computed from its recording against the world's truth, say so."""
import json

from tests.conftest import run_cli

TICKS = 600


def test_trinity_localizes_globally_and_tracks_within_about_1_cm(tmp_path):
    """Measured (seed 1): localized at tick 300, then 0.91 cm mean and 3.1 cm largest error, 0.23 cm at
    the end; the README's 10-seed mean at 500 particles is 1.30 cm. The bounds leave half a centimetre
    for another seed's spread, not for a filter that lags or has lost the robot."""
    result = run_cli("run", "trinity", "--ticks", str(TICKS), "--transport", "inproc", "--out", str(tmp_path),
                     "--no-rrd", "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    metrics = report["localization"]
    assert metrics["estimates"] == TICKS - 1
    assert metrics["first_localized_tick"] is not None and metrics["first_localized_tick"] < 400
    assert metrics["mean_error_after_localized_m"] < 0.015
    assert metrics["max_error_after_localized_m"] < 0.04
    assert metrics["final_error_m"] < 0.02
    assert metrics["collisions"] == 0

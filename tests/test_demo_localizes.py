"""The default scenario (trinity: world, scripted tour, thesis MCL from an unknown start) localizes, and
the run's metrics, computed from its recording against the world's truth, say so."""
import json

from tests.conftest import run_cli


def test_trinity_localizes_globally_and_tracks_within_5_cm(tmp_path):
    result = run_cli("run", "trinity", "--ticks", "900", "--transport", "inproc", "--out", str(tmp_path),
                     "--no-rrd", "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    metrics = report["localization"]
    assert metrics["first_localized_tick"] is not None and metrics["first_localized_tick"] < 900
    assert metrics["mean_error_after_localized_m"] < 0.05
    assert metrics["final_error_m"] < 0.05
    assert metrics["collisions"] == 0

"""`simrob experiment localize-generated`: the measures from the per-cycle series, and a reduced run of the CLI."""
import json

import pytest

from scenarios.experiments import generated
from tests.conftest import run_cli


def test_outcome_counts_a_held_wrong_pose_and_a_late_correct_one():
    series = {"error_m": [0.5, 0.3, 0.12, 0.03, 0.02, 0.02], "localized": [0, 0, 1, 1, 1, 1]}
    g = generated.outcome(series)
    assert g["cycles_to_localize"] == 2 and g["localized"] and g["wrong_pose_held"]
    assert g["success"]                                   # mean over the localized cycles 4.75 cm < 5 cm
    assert g["error_localized_max_cm"] == pytest.approx(12.0)
    never = generated.outcome({"error_m": [0.01, 0.01], "localized": [0, 0]})
    assert not never["success"] and not never["wrong_pose_held"] and never["cycles_to_localize"] is None
    off = generated.outcome({"error_m": [0.2, 0.07, 0.07], "localized": [0, 1, 1]})
    assert not off["success"] and not off["wrong_pose_held"]


def test_bad_sizes_are_refused_naming_the_item():
    with pytest.raises(ValueError, match="'2x9'"):
        generated.parse_sizes("3x3,2x9")
    assert generated.parse_sizes("3x3, 6x5") == [(3.0, 3.0), (6.0, 5.0)]


def test_a_reduced_run_of_both_implementations_reports_every_run(tmp_path):
    result = run_cli("experiment", "localize-generated", "--floors", "2", "--seeds", "1", "--sizes", "3x3",
                     "--out", str(tmp_path / "floors"), "--json", "--param", "particles=300", timeout=600)
    assert result.returncode == 0, result.stderr
    rows = json.loads(result.stdout)
    assert [(r["job"]["floor"], r["job"]["impl"]) for r in rows] == [
        ("floor_3x3_s0", "thesis"), ("floor_3x3_s0", "amcl"), ("floor_3x3_s1", "thesis"), ("floor_3x3_s1", "amcl")]
    kinds = {r["job"]["kind"] for r in rows}
    assert kinds == {"ackermann", "differential"}
    for r in rows:
        g, m = r["generated"], r["metrics"]
        assert g["cycles_to_localize"] == m["cycles_to_localize"]       # the same series, read twice
        assert g["localized"] == m["localized"]
        assert m["cycles"] == generated.floorgen.generate(int(r["job"]["floor"][-1]), [3, 3]).ticks - 1
    assert (tmp_path / "floors" / "floor_3x3_s1" / "plan.dxf").is_file()

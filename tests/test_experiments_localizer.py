"""Experiments: a run's metrics from per-cycle rows, the scenario a job builds, and a short figure run."""
import json

import numpy as np
import pytest

from bus.errors import ScenarioError
from scenarios.experiments import main, thesis
from scenarios.experiments.runner import build, metrics


def rows(errors, probs, localized, filtered=None):
    n = len(errors)
    filtered = filtered or [0] * n
    return np.array([(k, e, p, 0.01, 0.95, float(l), f, p, p / 2)
                     for k, (e, p, l, f) in enumerate(zip(errors, probs, localized, filtered))])


def test_metrics_of_hand_made_rows():
    a = rows([0.5, 0.3, 0.02, 0.01, 0.03, 0.2, 0.02], [0.5, 0.8, 0.95, 0.96, 0.7, 0.95, 0.96],
             [0, 0, 1, 1, 0, 1, 1], [0, 0, 2, 0, 4, 0, 0])
    m = metrics(a, {"params": {}})
    assert m["cycles_to_localize"] == 2 and m["cycles_to_correct"] == 2
    assert m["cycles_localized"] == 4
    assert m["relocalizations"] == 1                     # probability fell under 77 % once after localizing
    assert m["lost"] == 1                                # the error went over 10 cm once
    assert m["error_mean_cm"] == pytest.approx(np.mean([0.02, 0.01, 0.03, 0.2, 0.02]) * 100)
    assert m["filtered_mean"] == pytest.approx(3.0)


def test_never_localized():
    m = metrics(rows([0.5, 0.4], [0.5, 0.6], [0, 0]), {"params": {}})
    assert not m["localized"] and m["cycles_to_localize"] is None and "error_mean_cm" not in m


def test_job_adds_a_checked_localizer_role():
    sc = build({"scenario": "trinity_tour", "seed": 3, "ticks": 20, "impl": "amcl", "params": {"particles": 100}})
    spec = sc.role("localizer")
    assert spec.impl == "localizer.participant:AmclLocalizer" and sc.seed == 3 and sc.ticks == 20
    assert spec.params["wall_thickness_m"] == 0.02
    with pytest.raises(ScenarioError, match="particles"):
        build({"scenario": "trinity_tour", "seed": 1, "impl": "thesis", "params": {"particles": -1}})


def test_thesis_tables_are_complete():
    assert all(len(thesis.GLOBAL[n]) == 10 for n in (100, 500, 1000))
    assert sum(r is None for r in thesis.DYNAMIC[3]) == 7
    # as printed: Table 7.4's "Média" row does not equal the mean of its rows (1360, 711.6, 581.8)
    assert thesis.RELOCALIZE_MEANS == {100: 1370.0, 500: 761.6, 1000: 681.8}
    assert np.mean(thesis.RELOCALIZE[500]) == pytest.approx(711.6)


def test_short_figure_run_writes_a_png(tmp_path, capsys):
    png = tmp_path / "fig.png"
    assert main(["figure-7-4", "--ticks", "30", "--json", "--png", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out[0]["metrics"]["cycles"] == 29
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.with_suffix(".rrd").stat().st_size > 0


def test_job_events_bring_the_director():
    sc = build({"scenario": "trinity_tour", "seed": 1, "impl": "thesis", "params": {},
                "events": [(5, "teleport_robot", {"pose": [1.6, 0.6, 0.0]})]})
    assert "director" in sc.role_names and sc.events[0].tick == 5

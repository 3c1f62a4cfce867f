"""Smoke runs of `simrob bench planner` and the planning experiments on reduced sizes (few pairs, coarse PIPCA
cells), with the properties their numbers must have; bad [planning] tables are ScenarioErrors."""
import json
import tomllib
from pathlib import Path
from types import MappingProxyType, SimpleNamespace

import pytest

from bench import planner as bench_planner
from bus.errors import ScenarioError
from scenarios.experiments import main as experiment_main
from scenarios.experiments.planning import parse_planning

ROOT = Path(__file__).resolve().parents[1]


def test_bench_planner_smoke(capsys):
    assert bench_planner.main(["--json", "--pairs", "2", "--pipca-cell-m", "0.2"]) == 0
    result = json.loads(capsys.readouterr().out)
    floors = {f["floor"]: f for f in result["floors"]}
    assert floors["trinity"]["shape"] == [124, 124] and floors["pipca"]["shape"] == [250, 85]
    for floor in floors.values():
        rows = [floor["longest"]] + floor["pairs"]
        checked = [r for r in rows if "same_cost" in r]
        assert checked and all(r["same_cost"] for r in checked)
        for r in rows:
            assert r["astar_status"] == r["preplan_status"] == "ok"
            assert r["preplan_length_m"] >= r["astar_length_m"] - 1e-9          # a restricted search is never shorter
        assert floor["longest"]["astar_length_m"] >= max(r["astar_length_m"] for r in floor["pairs"]) - 1e-9


def test_plan_static_and_topology_gain_smoke(capsys):
    assert experiment_main(["plan-static", "--json", "--limit", "3"]) == 0
    static = json.loads(capsys.readouterr().out)[0]
    assert [r["status"] for r in static["rows"]] == ["ok"] * 3
    assert all(not r["preplanned"] and r["length_m"] > 0.5 for r in static["rows"])
    assert experiment_main(["topology-gain", "--json", "--limit", "2", "--cell-m", "0.1"]) == 0
    gains = json.loads(capsys.readouterr().out)
    assert [g["scenario"] for g in gains] == ["trinity", "pipca"]
    for g in gains:
        for row in g["rows"]:
            a, d = row["astar"], row["dijkstra"]
            assert a["with"]["preplanned"] and not a["without"]["preplanned"] and a["with"]["regions"]
            assert a["with"]["length_m"] == pytest.approx(d["with"]["length_m"])   # both optimal in the route
            assert d["with"]["expanded"] < d["without"]["expanded"]                # the route prunes Dijkstra
        assert g["summary"]["dijkstra_cells_mean_pct"] > 0
    assert experiment_main(["topology-gain", "--scenario", "trinity", "--limit", "1"]) == 0
    assert "thesis 68.5 | 87.1" in capsys.readouterr().out


def test_bad_planning_tables(tmp_path):
    for table, field in (("start_pose = [1, 2]\ngoals = [[0.2, 0.2]]", "start_pose"),
                         ("start_pose = [1, 2, 0]\ngoals = []", "goals"),
                         ("start_pose = [1, 2, 0]\ngoals = [[0.2, 0.2]]\npairs = [[[0, 0]]]", "pairs"),
                         ("start_pose = [1, 2, 0]\ngoals = [[0.2, 0.2]]\nspeed = 1", "speed"),
                         ("", "planning")):
        section = MappingProxyType(tomllib.loads(table))
        scenario = SimpleNamespace(path=tmp_path / "scenario.toml", section=lambda name, s=section: s)
        with pytest.raises(ScenarioError, match=field):
            parse_planning(scenario)
    for name in ("trinity", "pipca"):                     # the shipped tables, read without the roles' checks
        path = ROOT / "scenarios" / name / "scenario.toml"
        section = MappingProxyType(tomllib.loads(path.read_text())["planning"])
        spec = parse_planning(SimpleNamespace(path=path, section=lambda name, s=section: s))
        assert len(spec.goals) == 10 and len(spec.pairs) == 10

"""The Rerun views of a run: the blueprint travels in run.rrd, every logged entity is in some view, the control
system's entries are drawn from their documented formats (docs/control-keys.md) and only when recorded.

    synthetic ticks (+ control entries) --RunWriter--> run.mcap --rrd_from_recording--> run.rrd
    run.rrd --rerun.chunk.RrdReader--> blueprint store (views, queries) + recording store (entities, values)
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from recorder import synthetic
from recorder.rerun_blueprint import PLOT_GROUPS
from recorder.rerun_style import weight_colors
from recorder.rerun_view import rerun_cli, rrd_from_recording
from recorder.writer import RunWriter
from scenarios.loader import SCENARIOS_DIR, load_scenario
from scenarios.robot import robot_config

TICKS = 24
TOML = """\
[run]
name = "views"
seed = 3
dt_s = 0.05
ticks = 24

[roles.world]
impl = "bus.participant:Participant"

[roles.localizer]
impl = "bus.participant:Participant"

[maps]
plan = "plan.dxf"
regions = "regions.dxf"

[robot]
kind = "differential"
length_m = 0.08
width_m = 0.06
height_m = 0.06
wheel_radius_m = 0.01
axle_m = 0.05
start_pose = [1.15, 0.68, 1.5707963267948966]

[sensors]
ring = 8
max_range_m = 1.0
"""
WAYPOINTS = np.array([[1.15, 0.68], [1.2, 1.2], [0.5, 2.0]])
STATES = ["wandering"] * 8 + ["following_plan"] * 10 + ["reversing"] * 6       # three changes


def control(tick: int) -> dict:
    """Every control entry of docs/control-keys.md, in its documented format; ranges half hits, half max range."""
    values = {"world/ranges": {"ranges_m": np.array([0.5, 1.0, 0.4, 1.0, 0.3, 1.0, 0.6, 1.0])},
              "functional/state": {"state": STATES[tick], "behaviours": ["wander", "avoid"], "goal_index": 0,
                                   "goal_m": [0.5, 2.0], "reason": "start", "since_tick": 0},
              "functional/target": {"target_m": [1.2, 1.2] if tick < 20 else None, "waypoint_index": 1,
                                    "request_id": 1, "final": False},
              "functional/region": {"region_id": 1 if tick < 12 else 2, "name": "corridor" if tick < 12 else "room1"},
              "functional/mmaa": {"live_m": np.array([[0.3, 0.3], [0.35, 0.3]]), "definitive_m": np.array([[0.4, 0.4]]),
                                  "inserted": [{"id": 7, "points_m": np.array([[0.2, 0.2], [0.3, 0.2], [0.3, 0.3]])}],
                                  "removed": [7] if tick >= 16 else []},
              "vital/behaviours": {"active": ["wander", "avoid"], "vectors": {"wander": [1.0, 0.0], "avoid": [0.0, 1.0]},
                                   "fused": [0.6, 0.8], "speed_mps": 0.1},
              "vital/command": {"op": "wheels", "left_mps": 0.1, "right_mps": 0.12},
              "world/collisions": {"count": 1 if tick >= 5 else 0, "events": [{"tick": 5, "object": "box1"}] if tick == 5 else []},
              "localizer/filtered": {"sensors": np.array([0, 2], dtype=np.int64), "readings_m": np.array([0.5, 0.4]),
                                     "points": np.array([[1.0, 1.0], [1.1, 1.0]]), "longer": np.array([False, True])}}
    if tick >= 3:
        values["deliberative/plan"] = {"request_id": 1, "goal": [0.5, 2.0], "status": "ok", "waypoints_m": WAYPOINTS,
                                       "length_m": 2.0, "regions": [1, 2], "expanded_cells": 40, "preplanned": True,
                                       "fallback": False}
    if tick == 10:
        values["director/events"] = [{"action": "goal", "goal_m": [2.0, 2.0]}]
    return values


def _record(folder: Path, extra) -> Path:
    for name in ("plan.dxf", "regions.dxf"):
        shutil.copy(SCENARIOS_DIR / "trinity" / name, folder / name)
    (folder / "scenario.toml").write_text(TOML, encoding="utf-8")
    scenario = load_scenario(folder / "scenario.toml")
    writer = RunWriter(folder / "run" / "run.mcap", scenario, "views", list(scenario.role_names))
    for item in synthetic.ticks(TICKS, particles=50, rays=8, extra=extra):
        writer.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
        writer.flush()
    writer.write_event("fault", 7, 350_000_000, {"role": "localizer", "problem": "restarted"})
    writer.write_event("swap", 9, 450_000_000, {"role": "localizer", "instance": "b"})
    writer.close({"ticks": TICKS})
    return folder / "run"


@pytest.fixture(scope="module")
def rrds(tmp_path_factory):
    """(with control entries, without them): two compacted run.rrd files."""
    return (rrd_from_recording(_record(tmp_path_factory.mktemp("control"), control)),
            rrd_from_recording(_record(tmp_path_factory.mktemp("plain"), None)))


def views(rrd: Path) -> dict[str, dict]:
    """{display name: {class, origin, query}} of the blueprint stored in the file."""
    reader = RrdReader(rrd)
    (store,) = reader.blueprints()
    found: dict[str, dict] = {}
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        path = chunk.entity_path
        for column in batch.schema.names:
            if column.startswith(("ViewBlueprint:", "ViewContents:query", "TimePanelBlueprint:timeline")):
                value = batch.column(column).to_pylist()[-1]
                found.setdefault(path.removesuffix("/ViewContents"), {})[column.split(":")[1]] = value[0] if len(value) == 1 else value
    out = {v["display_name"]: {"class": v["class_identifier"], "origin": v["space_origin"], "query": v["query"]}
           for v in found.values() if "display_name" in v}
    out["time panel"] = found["/time_panel"]
    return out


def recorded(rrd: Path) -> dict[str, list]:
    """{entity path: [record batches]} of the recording store."""
    out: dict[str, list] = {}
    for chunk in RrdReader(rrd).stream():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def column(batches: list, name: str) -> list:
    return [v for b in batches if name in b.schema.names for v in b.column(name).to_pylist() if v is not None]


def texts(batches: list) -> list[str]:
    return [row[0] for row in column(batches, "TextLog:text")]


def shown_by(view: dict, path: str) -> bool:
    """Whether a view's query (Rerun's `+ expr` / `- expr` lines, `$origin`, `/**`) includes the entity."""
    included = False
    for rule in view["query"] if isinstance(view["query"], list) else [view["query"]]:
        rule = rule.strip()
        sign, expr = (rule[0], rule[1:].strip()) if rule[:1] in "+-" else ("+", rule)
        expr = expr.replace("$origin", view["origin"].rstrip("/") or "")
        expr = expr if expr.startswith("/") else "/" + expr
        hit = path == expr[:-3] or path.startswith(expr[:-2]) if expr.endswith("/**") else path == expr
        if hit:
            included = sign == "+"
    return included


def test_the_blueprint_is_in_the_recording_with_its_views(rrds):
    found = views(rrds[0])
    assert found["time panel"]["timeline"] == "sim"
    assert found["Map (top-down, metres)"]["class"] == "2D"
    assert found["3D"] == {"class": "3D", "origin": "/world", "query": "$origin/**"}
    assert found["Events"]["class"] == "TextLog" and found["Events"]["origin"] == "/log"
    for group, title in PLOT_GROUPS:
        assert found[title] == {"class": "TimeSeries", "origin": f"/plots/{group}", "query": "$origin/**"}
        assert "[" in title and "]" in title                                     # every plot names its unit


def test_every_entity_the_recorder_writes_is_in_some_view(rrds):
    for rrd in rrds:
        shown = [v for k, v in views(rrd).items() if k != "time panel"]
        paths = [p for p in recorded(rrd) if p != "/" and not p.startswith("/__")]
        assert len(paths) > 20
        missing = [p for p in paths if not any(shown_by(v, p) for v in shown)]
        assert missing == []


def test_control_entries_are_drawn_only_when_recorded(rrds):
    with_control, plain = recorded(rrds[0]), recorded(rrds[1])
    drawn = ["/map/plan/path", "/map/plan/waypoints", "/map/target", "/map/goal", "/map/mmaa/live",
             "/map/mmaa/definitive", "/map/mmaa/inserted", "/map/mmaa/removed", "/map/current_region", "/map/behaviours",
             "/log/state", "/log/plan", "/log/map", "/log/region", "/log/collision", "/log/operator"]
    assert [p for p in drawn if p not in with_control] == []
    assert [p for p in plain if p.startswith(("/map/plan", "/map/mmaa", "/map/behaviours", "/map/target",
                                              "/map/current_region", "/log/state", "/log/plan"))] == []


def test_the_plan_is_drawn_through_its_waypoints(rrds):
    strips = column(recorded(rrds[0])["/map/plan/path"], "LineStrips2D:strips")
    assert len(strips) == TICKS - 3                                           # one per tick with a plan
    np.testing.assert_allclose(np.array(strips[-1][0]), WAYPOINTS, atol=1e-6)


def test_the_event_log_has_each_change_once(rrds):
    entities = recorded(rrds[0])
    states = texts(entities["/log/state"])
    assert [s.split()[1] for s in states] == ["wandering", "following_plan", "reversing"]
    assert texts(entities["/log/region"]) == ["region 1 corridor", "region 2 room1"]
    assert texts(entities["/log/map"]) == ["MMAA inserted polygon 7 (3 corners)",
                                                            "MMAA removed polygon 7"]
    assert texts(entities["/log/collision"]) == ["collision with box1"]
    assert texts(entities["/log/operator"]) == ["goal: goal_m [2.0, 2.0]"]
    assert len(texts(entities["/log/fault"])) == 1
    assert len(texts(entities["/log/swap"])) == 1


def test_rays_at_max_range_are_drawn_apart_from_hits(rrds):
    entities = recorded(rrds[0])
    max_range_m = robot_config(load_scenario(rrds[0].parents[1] / "scenario.toml")).sensors[0].max_range_m
    assert max_range_m == 1.0
    hits, misses = (column(entities[p], "LineStrips2D:strips")[-1] for p in ("/map/rays/hits", "/map/rays/max_range"))
    assert len(hits) == 4 and len(misses) == 4
    lengths = [np.hypot(*np.subtract(s[1], s[0])) for s in misses]
    np.testing.assert_allclose(lengths, 1.0, atol=1e-6)
    assert len(column(entities["/map/rays/hit_points"], "Points2D:positions")[-1]) == 4


def test_particles_are_coloured_by_weight_on_a_dark_to_bright_scale():
    colors = weight_colors(np.array([0.0, 0.25, 0.5, 1.0]))
    brightness = colors.astype(float) @ [0.299, 0.587, 0.114]
    assert list(np.argsort(brightness)) == [0, 1, 2, 3]
    assert colors[-1].tolist() == [253, 231, 37] and colors[0].tolist() == [68, 1, 84]
    assert weight_colors(np.full(3, 0.2)).tolist() == [[253, 231, 37]] * 3     # all equal: all best


def test_the_recording_is_compacted_and_its_contents_are_reproducible(tmp_path, rrds):
    chunks = sum(len(b) for b in recorded(rrds[0]).values())
    entities = len(recorded(rrds[0]))
    assert chunks <= 2 * entities                                              # not one chunk per tick
    again = rrd_from_recording(rrds[0].parent, tmp_path / "again.rrd")
    compared = subprocess.run([rerun_cli(), "rrd", "compare", "--unordered", str(rrds[0]), str(again)], capture_output=True,
                              text=True, timeout=120)
    assert compared.returncode == 0, compared.stderr[-2000:]


def test_a_live_run_saved_as_it_goes_carries_the_blueprint_too(tmp_path):
    from recorder.rerun_view import RerunSink

    scenario = synthetic.write_scenario(tmp_path / "scenario", ticks=5)
    sink = RerunSink(scenario, "live", spawn=False, rrd=tmp_path / "live.rrd")
    for item in synthetic.ticks(5, particles=10):
        sink.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
    sink.close({"ticks": 5})
    found = views(tmp_path / "live.rrd")
    assert found["time panel"]["timeline"] == "sim" and found["Map (top-down, metres)"]["query"] == "+ /map/**"
    assert "/map/particles" in recorded(tmp_path / "live.rrd")

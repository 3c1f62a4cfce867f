"""Every shipped world scenario loads; its geometry files agree with each other and with their
generator; bad files give a ScenarioError naming the file, the field and the fix."""
from __future__ import annotations

import re
import textwrap
from pathlib import Path

import ezdxf
import pytest

from bus.errors import ScenarioError
from scenarios.loader import SCENARIOS_DIR, list_scenarios, load_scenario
from world import floorplans

WORLD_SCENARIOS = [n for n in list_scenarios() if n.startswith(("trinity", "pipca"))]


def test_the_world_scenarios_are_shipped():
    assert {"trinity", "pipca", "trinity_dynamic1", "trinity_dynamic2", "trinity_dynamic3", "trinity_furniture",
            "trinity_movers"} <= set(WORLD_SCENARIOS)


@pytest.mark.parametrize("name", WORLD_SCENARIOS)
def test_shipped_scenario_loads(name):
    scenario = load_scenario(name)
    maps = scenario.section("maps")
    for key in ("plan", "regions", "topology"):
        assert scenario.resolve(maps[key]).is_file()


def read_topology(path: Path) -> tuple[list[tuple[int, str, str, str]], list[list[int]]]:
    regions, rows, in_matrix = [], [], False
    for raw in path.read_text().splitlines():
        line = raw.split("#")[0].split()
        if not line:
            continue
        if line[0] == "region":
            regions.append((int(line[1]), line[2], line[3], line[4]))
        elif line[0] == "adjacency":
            in_matrix = True
        elif in_matrix:
            rows.append([int(v) for v in line])
    return regions, rows


@pytest.mark.parametrize("plan", [floorplans.trinity(), floorplans.pipca()])
def test_geometry_files_match_the_generator_and_each_other(plan):
    folder = SCENARIOS_DIR / plan.name
    doc = ezdxf.readfile(folder / "plan.dxf")
    assert doc.header["$INSUNITS"] == 6
    lines = [((e.dxf.start.x, e.dxf.start.y), (e.dxf.end.x, e.dxf.end.y)) for e in doc.modelspace().query("LINE[layer=='WALLS']")]
    assert lines == [tuple(tuple(p) for p in w) for w in plan.walls]
    regions_doc = ezdxf.readfile(folder / "regions.dxf")
    layer_ids = sorted(int(e.dxf.layer.removeprefix("REGION_")) for e in regions_doc.modelspace().query("LWPOLYLINE"))
    assert all(e.closed for e in regions_doc.modelspace().query("LWPOLYLINE"))
    text_ids = sorted(int(t.dxf.text) for t in regions_doc.modelspace().query("TEXT"))
    regions, matrix = read_topology(folder / "topology.txt")
    assert layer_ids == text_ids == sorted(r[0] for r in regions)
    assert all(r[1] in floorplans.REGION_TYPES for r in regions)
    assert all((r[2] in ("open", "closed")) == (r[1] == "door") for r in regions)
    n = len(regions)
    assert len(matrix) == n and all(len(row) == n for row in matrix)
    assert all(matrix[i][j] == matrix[j][i] and matrix[i][i] == 0 for i in range(n) for j in range(n))
    assert (folder / "topology.txt").read_text() == floorplans.topology_text(plan)


GOOD = """
[run]
name = "bad"
seed = 1
dt_s = 0.05
ticks = 10

[roles.world]
impl = "world.participant:World"

[world]
plan = "{plan}"

[robot]
kind = "ackermann"
length_m = 0.08
width_m = 0.06
wheel_radius_m = 0.01
wheelbase_m = 0.06
track_m = 0.05
start_pose = [1.15, 0.68, 1.57]
{robot_extra}

[sensors]
ring = 16
ring_radius_m = 0.03
max_range_m = 1.0
{sensor_extra}
{tail}
"""


def write(tmp_path, plan: str | None = None, robot_extra: str = "", sensor_extra: str = "", tail: str = "") -> Path:
    plan = plan or str(SCENARIOS_DIR / "trinity" / "plan.dxf")
    path = tmp_path / "bad.toml"
    path.write_text(textwrap.dedent(GOOD).format(plan=plan, robot_extra=robot_extra, sensor_extra=sensor_extra, tail=tail))
    return path


def error_of(path: Path) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    return info.value


def test_the_template_is_good(tmp_path):
    load_scenario(write(tmp_path))


def test_missing_dxf(tmp_path):
    err = error_of(write(tmp_path, plan="nowhere.dxf"))
    assert err.field == "world.plan" and err.file.endswith("nowhere.dxf") and "not found" in err.problem and err.fix


def test_non_closed_plan(tmp_path):
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 6
    doc.modelspace().add_lwpolyline([(0, 0), (2, 0), (2, 2), (0, 2)], dxfattribs={"layer": "WALLS"})
    doc.saveas(tmp_path / "open.dxf")
    err = error_of(write(tmp_path, plan="open.dxf"))
    assert "not closed" in err.problem and err.field.startswith("world.plan") and "close" in err.fix


def test_plan_in_millimetres(tmp_path):
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 4
    doc.modelspace().add_line((0, 0), (2000, 0), dxfattribs={"layer": "WALLS"})
    doc.saveas(tmp_path / "mm.dxf")
    err = error_of(write(tmp_path, plan="mm.dxf"))
    assert "$INSUNITS" in err.field and "metres" in err.fix


def test_missing_pgm_and_missing_mesh(tmp_path):
    (tmp_path / "map.yaml").write_text("image: gone.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n")
    path = write(tmp_path)
    text = path.read_text().replace('plan = "', 'map_yaml = "map.yaml"\nplan = "')
    path.write_text(text)
    err = error_of(path)
    assert err.file.endswith("gone.pgm") and "not found" in err.problem
    path.write_text(path.read_text().replace('map_yaml = "map.yaml"', 'mesh = "arena.obj"'))
    err = error_of(path)
    assert err.field == "world.mesh" and err.file.endswith("arena.obj")


def test_unknown_field(tmp_path):
    err = error_of(write(tmp_path, robot_extra='colour = "red"'))
    assert err.field == "robot.colour" and err.problem == "unknown field" and "length_m" in err.fix


def test_wrong_units(tmp_path):
    err = error_of(write(tmp_path, sensor_extra="min_range_cm = 1"))
    assert err.field == "sensors.min_range_cm" and "wrong unit" in err.problem and "min_range_m" in err.fix
    err = error_of(write(tmp_path, sensor_extra="aperture_rad = 30"))
    assert err.field == "sensors.aperture_rad" and "aperture_deg" in err.fix
    err = error_of(write(tmp_path, robot_extra="height_m = 6.0\nmax_steer_rad = 30"))
    assert err.field == "robot.max_steer_rad" and "degrees" in err.fix


def test_sensor_outside_the_robot(tmp_path):
    err = error_of(write(tmp_path, tail="[[sensors.range]]\nname = 'far'\npreset = 'laser'\nx_m = 0.5"))
    assert err.field == "sensors.range[0]" and "outside the robot" in err.problem


def test_ring_larger_than_the_robot(tmp_path):
    path = write(tmp_path)
    path.write_text(path.read_text().replace("ring_radius_m = 0.03", "ring_radius_m = 0.05"))
    err = error_of(path)
    assert "outside the robot" in err.problem and "ring_radius_m" in err.fix


def test_start_pose_inside_a_wall(tmp_path):
    path = write(tmp_path)
    path.write_text(path.read_text().replace("start_pose = [1.15, 0.68, 1.57]", "start_pose = [0.92, 0.5, 1.57]"))
    err = error_of(path)
    assert err.field == "robot.start_pose" and "wall_" in err.problem


def test_world_events_are_checked(tmp_path):
    events = '[[events]]\nat_tick = 3\naction = "remove_object"\nname = "wall_99"\n'
    path = write(tmp_path, tail=events)
    err = error_of(path)
    assert err.field == "events[0].name" and "wall_99" in err.problem
    path.write_text(path.read_text().replace('name = "wall_99"', 'name = "wall_3"\nsize_m = 1'))
    err = error_of(path)
    assert err.field == "events[0].size_m"
    path.write_text(path.read_text().replace('\nsize_m = 1', ''))
    load_scenario(path)


def test_scripted_driver_params(tmp_path):
    vital = '[roles.vital]\nimpl = "layers.scripted:ScriptedDriver"\nspeed_mps = 0.1\npath = [{turn_deg = 90.0, radius_m = 0.05}]\n'
    path = write(tmp_path)
    path.write_text(path.read_text().replace("[world]", vital + "\n[world]"))
    err = error_of(path)
    assert err.field == "roles.vital.path[0].radius_m" and "tighter" in err.problem
    path.write_text(re.sub(r"path = .*", "script = [{for_s = 0.01, speed_mps = 0.1}]", path.read_text()).replace(
        "speed_mps = 0.1\nscript", "script"))
    err = error_of(path)
    assert err.field == "roles.vital.script[0].for_s" and "one tick" in err.problem


def _content(path: Path) -> object:
    if path.suffix != ".dxf":
        return path.read_text()
    doc = ezdxf.readfile(path)
    out = [doc.header["$INSUNITS"]]
    for e in doc.modelspace():
        if e.dxftype() == "LINE":
            out.append(("LINE", e.dxf.layer, tuple(e.dxf.start), tuple(e.dxf.end)))
        elif e.dxftype() == "LWPOLYLINE":
            out.append(("LWPOLYLINE", e.dxf.layer, e.closed, tuple(e.get_points("xy"))))
        else:
            out.append((e.dxftype(), e.dxf.layer, e.dxf.text, tuple(e.dxf.insert)))
    return out


def test_generator_reproduces_the_committed_files(tmp_path):
    for path in floorplans.write_all(tmp_path):
        committed = SCENARIOS_DIR / path.relative_to(tmp_path)
        assert _content(path) == _content(committed), f"{committed}: run python -m world.floorplans"


def test_min_range_not_below_max_range(tmp_path):
    err = error_of(write(tmp_path, sensor_extra="min_range_m = 2.0"))
    assert err.field == "sensors.min_range_m" and ">= max_range_m" in err.problem and "min_range_m <" in err.fix

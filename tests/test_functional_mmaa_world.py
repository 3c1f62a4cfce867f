"""MMAA against the real world and localizer: the world's sonars (30° cones, 5 random rays) and the thesis's
MCL's filtered readings, replayed tick by tick into the functional role. An unmapped box enters the map
near its outline; a wall missing from the world is cut out of the map where the robot saw through it; a
person walking by leaves nothing."""
import sys
from pathlib import Path

from shapely.geometry import LineString, Point, Polygon

from bus.inproc import run_scenario
from bus.participant import Context, Entry, Snapshot
from bus.r250 import R250
from layers.functional import Functional
from maps.scenario import load_maps
from scenarios.loader import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_functional_role import TRINITY, write  # noqa: E402

SONAR_SMEAR_M = 0.05   # a 30° sonar cone places a hit up to r·tan(15°) off its axis: 2.7 cm at 10 cm, + the 1 cm band


def monitor_after(scenario):
    """Run world, localizer and the scripted driver; feed every tick's entries to a Functional; commit."""
    ticks = []
    run_scenario(scenario, observer=lambda tick, writes: ticks.append((tick, writes)))
    spec = scenario.role("functional")
    role = Functional()
    role.setup(Context("functional", scenario, spec.params, R250(1), scenario.dt_s, scenario.seed))
    entries = {}
    for tick, writes in ticks:
        role.step(tick, Snapshot("functional", tick, frozenset(role.reads), dict(entries)))
        entries.update({key: Entry(value, tick, tick) for key, value in writes.items()})
    role.mmaa.commit()                          # as at the end of a plan: the confirmed points enter the map
    return role.mmaa, ticks[-1][1]


def test_an_unmapped_box_passed_by_becomes_a_polygon_on_its_outline(tmp_path):
    path = write(tmp_path, ticks=160, particles=100)
    path.write_text(path.read_text().replace("pose = [1.05, 1.10, 0.0]", "pose = [0.99, 1.10, 0.0]")
                    .replace('init = "known"', 'init = "known"\nlocalized_rule = "thesis"'))
    monitor, last = monitor_after(load_scenario(path))
    box = Polygon([[0.94, 1.05], [1.04, 1.05], [1.04, 1.15], [0.94, 1.15]])
    assert last["world/collisions"]["count"] == 0
    assert len(monitor.inserted) == 1, [p.id for p in monitor.inserted]
    outline = monitor.inserted[0].points_m
    assert max(box.exterior.distance(Point(p)) for p in outline) <= SONAR_SMEAR_M
    assert Polygon(outline).intersection(box).area > 0.1 * box.area          # on the box, not beside it
    assert Polygon(outline).exterior.distance(Point(1.04, 1.10)) <= SONAR_SMEAR_M   # the face towards the robot


def test_a_missing_wall_is_cut_out_where_seen_through_and_a_person_leaves_nothing(tmp_path):
    """Dynamic level 1: room1's south wall (wall_4, y = 1.46) is gone from the world; the robot drives
    west along corridor_w under it while a person walks across the corridor ahead of it."""
    path = write(tmp_path, ticks=300, particles=100)
    text = path.read_text().replace('init = "known"', 'init = "known"\nlocalized_rule = "thesis"').replace("path = [{straight_m = 0.40}, {turn_deg = 90.0, radius_m = 0.15}]",
                                    "path = [{straight_m = 0.40}, {turn_deg = 90.0, radius_m = 0.15}, "
                                    "{straight_m = 0.55}]")
    world_before = text[text.index("[world]"):text.index("[maps]")]
    world_after = (f'[world]\nplan = "{TRINITY / "world_dynamic1.dxf"}"\nwall_thickness_m = 0.02\n'
                   '[[world.movers]]\nname = "person"\nradius_m = 0.03\nheight_m = 0.25\n'
                   'waypoints = [[0.10, 1.10], [0.25, 1.36]]\nspeed_mps = 0.03\nloop = false\n')
    path.write_text(text.replace(world_before, world_after))
    scenario = load_scenario(path)
    monitor, last = monitor_after(scenario)
    assert last["world/collisions"]["count"] == 0
    ops = monitor.map_updates()["ops"]
    assert {"op": "remove", "id": "wall_4"} in ops
    assert [op["id"] for op in ops if op["op"] == "remove"] == ["wall_4"]       # no other wall touched
    after = load_maps(scenario).plan.with_updates(ops)
    left = [LineString(w.points_m) for w in after.walls if w.id.startswith("wall_4")]
    gap = LineString([[0.55, 1.46], [0.80, 1.46]])          # the robot drives under x = 1.0 .. 0.45

    assert all(piece.distance(gap) > 0 for piece in left), [list(p.coords) for p in left]
    assert sum(piece.length for piece in left) < 0.5 * 0.92
    track = LineString([[0.10, 1.10], [0.25, 1.36]]).buffer(0.06)
    assert not any(Polygon(p.points_m).intersects(track) for p in monitor.inserted), \
        [p.points_m.round(3).tolist() for p in monitor.inserted]

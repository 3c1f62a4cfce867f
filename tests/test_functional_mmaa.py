"""MMAA on synthetic filtered streams: a static box becomes a polygon within 3 cm of its outline, a mover
leaves nothing in the map, a wall the sensors see through leaves it; and the point lists' rules (T, N)."""
import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

from layers.mmaa import ChangeMonitor, MMAAConfig, cluster, crossings
from maps.polygon_map import PolygonMap, Wall

YAW = np.arange(16) * (2 * math.pi / 16)
BOX = np.array([[1.0, 0.5], [1.15, 0.5], [1.15, 0.6], [1.0, 0.6]])
MAX_M = 1.0


def disc(centre, radius_m=0.03, n=12):
    a = np.arange(n) * (2 * math.pi / n)
    return np.column_stack([centre[0] + radius_m * np.cos(a), centre[1] + radius_m * np.sin(a)])


def cast(xy, angles, polygons, walls=()):
    """Axis rays of a ring at xy: (s, 2) origins, (s, 2) directions, (s,) exact ranges (MAX_M: no hit)."""
    origins = np.repeat(np.asarray(xy, dtype=float)[None], angles.size, axis=0)
    directions = np.column_stack([np.cos(angles), np.sin(angles)])
    ends = origins + MAX_M * directions
    best = np.full(angles.size, MAX_M)
    chains = [np.vstack([p, p[:1]]) for p in polygons] + [np.asarray(w, dtype=float) for w in walls]
    for chain in chains:
        hit, u, _, _ = crossings(origins, ends, chain[:-1], chain[1:])
        for r, s in zip(*np.nonzero(hit)):
            p = chain[s] + u[r, s] * (chain[s + 1] - chain[s])
            best[r] = min(best[r], float(np.hypot(*(p - origins[r]))))
    return origins, directions, best


def feed(monitor, xy, heading, world, mapped=(), rng=None, walls=()):
    """One reading: the readings the localizer would filter (shorter or longer than the map by > 3 cm)."""
    origins, directions, real = cast(xy, heading + YAW, world, walls)
    if rng is not None:
        real = np.where(real < MAX_M, real + rng.normal(0.0, 0.003, real.size), real)
    _, _, expected = cast(xy, heading + YAW, [], mapped)
    disagree = np.abs(real - expected) > 0.03
    points = origins + directions * real[:, None]
    monitor.observe(points[disagree], (real > expected)[disagree], origins[disagree],
                    np.full(disagree.sum(), MAX_M), real[disagree])
    monitor.carve(origins, directions, real, np.full(real.size, MAX_M))


def test_a_static_box_seen_all_round_becomes_a_polygon_within_3_cm_of_its_outline():
    monitor, rng = ChangeMonitor(MMAAConfig(), []), np.random.default_rng(1)
    centre = BOX.mean(axis=0)
    for k in range(300):
        a = 2 * math.pi * k / 300
        feed(monitor, centre + 0.25 * np.array([math.cos(a), math.sin(a)]), a + math.pi / 2, [BOX], rng=rng)
    assert monitor.commit()
    assert len(monitor.inserted) == 1
    outline = Polygon(monitor.inserted[0].points_m)
    truth = Polygon(BOX)
    assert outline.exterior.hausdorff_distance(truth.exterior) <= 0.03
    assert outline.intersection(truth).area >= 0.9 * truth.area
    ops = monitor.map_updates()
    assert ops["version"] == 1 and [op["id"] for op in ops["ops"]] == ["mmaa_0"]
    assert not PolygonMap([Wall("outer", np.array([[0, 0], [2, 0], [2, 2], [0, 2]]), closed=True)],
                          cell_m=0.01).with_updates(ops["ops"]).is_free(centre[None])[0]


def test_a_mover_leaves_nothing_while_a_box_passed_by_is_inserted():
    """The robot drives along y = 0.35; a person walks across its sensors' view and away."""
    monitor, rng = ChangeMonitor(MMAAConfig(), []), np.random.default_rng(2)
    for k in range(200):
        person = np.array([0.7 + 0.002 * k, 0.75 - 0.004 * k])        # 4.5 cm/s, diagonally across
        feed(monitor, np.array([0.8 + 0.003 * k, 0.35]), 0.0, [BOX, disc(person)], rng=rng)
    monitor.readings += monitor.config.confirm_readings
    monitor.commit()
    polygons = [Polygon(p.points_m) for p in monitor.inserted]
    assert polygons, "the box the robot passed is inserted"
    truth = Polygon(BOX)
    for poly in polygons:
        assert all(truth.exterior.distance(Point(p)) <= 0.03 for p in poly.exterior.coords)
    track = LineString([[0.7, 0.75], [0.7 + 0.4, 0.75 - 0.8]]).buffer(0.05)
    assert not any(poly.intersects(track) and not poly.intersects(truth) for poly in polygons)


def test_a_mover_alone_never_enters_the_map():
    monitor, rng = ChangeMonitor(MMAAConfig(), []), np.random.default_rng(3)
    for k in range(300):
        person = np.array([0.6 + 0.002 * k, 0.75])
        feed(monitor, np.array([0.8, 0.35]), 0.3 * math.sin(k / 20), [disc(person)], rng=rng)
    monitor.readings += monitor.config.confirm_readings
    monitor.commit()
    assert monitor.inserted == [] and monitor.map_updates()["ops"] == []


def test_a_mapped_wall_the_sensors_see_through_is_cut_back():
    """The map has a wall from (0.5, 1.0) to (1.5, 1.0) that is not there; a real wall at y = 1.2 is."""
    ghost = np.array([[0.5, 1.0], [1.5, 1.0]])
    real = np.array([[0.0, 1.2], [2.0, 1.2]])
    walls = [Wall("ghost", ghost), Wall("real", real)]
    monitor = ChangeMonitor(MMAAConfig(), walls)
    for k in range(100):
        feed(monitor, np.array([0.8 + 0.004 * k, 0.8]), math.pi / 2, [], mapped=[ghost, real], walls=[real])
    assert monitor.commit()
    ops = monitor.map_updates()["ops"]
    assert {"op": "remove", "id": "ghost"} in ops and not any(op.get("id") == "real" for op in ops)
    after = PolygonMap(walls).with_updates(ops)
    left = [w for w in after.walls if w.id.startswith("ghost")]
    seen = LineString([[0.8 + 0.09, 1.0], [0.8 + 0.4 - 0.09, 1.0]])     # where the robot's axes crossed
    for w in left:
        assert LineString(w.points_m).distance(seen) > 0.0 or LineString(w.points_m).length < 0.01
    assert any(w.id == "real" for w in after.walls)
    assert "ghost" in monitor.entry()["removed"]


def test_an_outer_wall_seen_through_to_beyond_the_map_is_never_cut():
    """No echo north of the map's north wall (a missing echo, or a pose gone wrong): the readings end
    beyond the walls' bounding box, so they are no evidence, and the map stays enclosed."""
    outer = np.array([[0.0, 1.0], [2.0, 1.0]])
    south = np.array([[0.0, 0.0], [2.0, 0.0]])
    monitor = ChangeMonitor(MMAAConfig(), [Wall("outer", outer), Wall("south", south)])
    for k in range(100):
        feed(monitor, np.array([0.8 + 0.004 * k, 0.5]), math.pi / 2, [], mapped=[outer, south], walls=[south])
    monitor.commit()
    assert [op for op in monitor.map_updates()["ops"] if op["op"] == "remove"] == []
    assert monitor.entry()["removed"] == []


def test_points_live_t_readings_and_duplicates_refresh():
    """A new point within 1 cm + 10 % of its range of a live one merges into it (the mean position, its life
    renewed); farther, or nearer the sensor with the same offset, it is a point of its own."""
    config = MMAAConfig(life_readings=5, commit_every=1000)
    monitor = ChangeMonitor(config, [])
    one = np.array([[1.0, 1.0]])
    at = lambda range_m: (np.zeros(1, bool), np.zeros((1, 2)), np.full(1, MAX_M), np.full(1, range_m))  # noqa: E731
    args = at(0.5)
    monitor.observe(one, *args)
    monitor.observe(one + [0.04, 0.0], *at(0.5))                 # 4 cm off at 50 cm (radius 6 cm): merges
    assert monitor.live.shape == (1, 2) and monitor.live_hits[0] == 2
    assert monitor.live[0].tolist() == pytest.approx([1.02, 1.0])  # the mean of the two
    monitor.observe(one + [0.02, 0.04], *at(0.1))                # 4 cm off at 10 cm (radius 2 cm): a new one
    assert monitor.live.shape == (2, 2)
    monitor.observe(np.zeros((0, 2)), np.zeros(0, bool), np.zeros((0, 2)), np.zeros(0), np.zeros(0))
    monitor.observe(one + [0.02, 0.0], *args)                    # renews the first (life 5 again)
    assert monitor.live_life.tolist() == [5, 3]
    monitor = ChangeMonitor(config, [])
    monitor.observe(one, *args)
    empty = (np.zeros((0, 2)), np.zeros(0, bool), np.zeros((0, 2)), np.zeros(0), np.zeros(0))
    for _ in range(4):
        monitor.observe(*empty)
    assert monitor.live.shape[0] == 1
    monitor.observe(*empty)
    assert monitor.live.shape[0] == 0


def test_every_n_readings_points_seen_often_move_to_the_definitive_list():
    monitor = ChangeMonitor(MMAAConfig(commit_every=3, min_hits=2), [])
    args = (np.zeros(1, bool), np.zeros((1, 2)), np.full(1, MAX_M), np.full(1, 0.5))
    monitor.observe(np.array([[1.0, 1.0]]), *args)
    monitor.observe(np.array([[1.0, 1.0]]), *args)
    monitor.observe(np.array([[2.0, 2.0]]), *args)               # seen once: stays live
    assert monitor.definitive.tolist() == [[1.0, 1.0]] and monitor.live.tolist() == [[2.0, 2.0]]


def test_clusters_by_nearest_neighbour():
    pts = np.array([[0, 0], [0.04, 0], [0.08, 0], [1, 1], [1.03, 1], [0.12, 0.0]])
    assert cluster(pts, 0.05).tolist() == [0, 0, 0, 1, 1, 0]


def test_forget_drops_the_points_not_the_polygons_in_the_map():
    monitor = ChangeMonitor(MMAAConfig(), [])
    centre = BOX.mean(axis=0)
    for k in range(300):
        a = 2 * math.pi * k / 300
        feed(monitor, centre + 0.25 * np.array([math.cos(a), math.sin(a)]), a + math.pi / 2, [BOX])
    assert monitor.commit() and len(monitor.inserted) == 1
    for _ in range(3):                                                        # something else, not yet committed
        feed(monitor, centre + [0.25, 0.0], math.pi / 2, [BOX + [0.0, 0.3]])
    assert monitor.live.shape[0] > 0
    monitor.forget()
    assert monitor.live.shape[0] == 0 and monitor.definitive.shape[0] == 0
    assert [p.id for p in monitor.inserted] == ["mmaa_0"] and not monitor.commit()

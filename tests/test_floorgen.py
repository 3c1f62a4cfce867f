"""Generated floor plans: a pure function of (seed, size), valid DXF the loader reads, tours that never collide."""
from dataclasses import replace

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon
from shapely.ops import unary_union

from bus.errors import ScenarioError
from bus.inproc import run_scenario
from maps.dxf import load_walls
from scenarios import floorgen
from scenarios.loader import load_scenario


def _obstacles(floor):
    """Walls (thick, as the world extrudes them) and furniture, built here from the floor's own data."""
    half = floorgen.WALL_THICKNESS_M / 2
    return unary_union([LineString(w).buffer(half, cap_style="square") for w in floor.plan.walls] +
                       [Polygon(f) for f in floor.furniture])


def test_same_seed_and_size_give_the_same_files_and_another_seed_another_floor(tmp_path):
    a = floorgen.write_floor(floorgen.generate(3, [6, 5]), tmp_path / "a").parent
    b = floorgen.write_floor(floorgen.generate(3, [6.0, 5.0]), tmp_path / "b").parent
    c = floorgen.write_floor(floorgen.generate(4, [6, 5]), tmp_path / "c").parent
    for name in ("plan.dxf", "regions.dxf", "topology.txt", "scenario.toml"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert (a / "plan.dxf").read_bytes() != (c / "plan.dxf").read_bytes()


@pytest.mark.parametrize("size", floorgen.SIZES_M)
def test_every_tour_keeps_its_clearance_off_walls_and_furniture(size):
    """Resampled four times finer than the generator's own check, against obstacles rebuilt from the floor."""
    visited = 0
    for seed in range(4):
        floor = floorgen.generate(seed, size)
        robot = floor.robot
        poses = floorgen.trace(floor.path, floor.start_pose, robot, floorgen.SAMPLE_PER_LENGTH * robot.length_m / 4)
        clear = floorgen.clearance_along(poses, robot, _obstacles(floor))
        assert clear >= floor.clearance_m - 1e-6, f"seed {seed}: {clear:.3f} m < {floor.clearance_m} m"
        w, h = floor.size_m
        assert (poses[:, 0] > 0).all() and (poses[:, 0] < w).all() and (poses[:, 1] > 0).all() and (poses[:, 1] < h).all()
        visited += len(floor.visited)
    assert visited >= 4, "the tours should enter rooms, not only drive the corridor"


def test_the_world_drives_the_tour_without_a_collision_and_ends_where_the_path_does(tmp_path):
    floor = floorgen.generate(1, [3, 3])
    sc = load_scenario(floorgen.write_floor(floor, tmp_path / "f"))
    sc = replace(sc, roles=tuple(r for r in sc.roles if r.name != "localizer"))
    seen = {"collisions": 0, "pose": None, "farthest": 0.0}
    x0, y0 = floor.start_pose[:2]

    def observer(tick, writes):
        if "world/collisions" in writes:
            seen["collisions"] = writes["world/collisions"]["count"]
        if "world/truth" in writes:
            seen["pose"] = pose = writes["world/truth"]["pose"]
            seen["farthest"] = max(seen["farthest"], float(np.hypot(pose[0] - x0, pose[1] - y0)))

    run_scenario(sc, observer)
    assert seen["collisions"] == 0
    end = floorgen.trace(floor.path, floor.start_pose, floor.robot, 0.01)[-1]
    assert np.hypot(seen["pose"][0] - end[0], seen["pose"][1] - end[1]) < 0.25   # open loop, 1 % actuator noise
    assert seen["farthest"] > 1.5                  # it went somewhere (and drove the corridor back)


def test_the_dxf_reads_back_through_the_loader_as_generated(tmp_path):
    floor = floorgen.generate(2, [12, 8])
    path = floorgen.write_floor(floor, tmp_path / "f")
    walls = load_walls(path.parent / "plan.dxf")
    lines = [w for w in walls if not w.solid]
    solids = [w for w in walls if w.solid]
    assert len(lines) == len(floor.plan.walls) and len(solids) == len(floor.furniture) > 0
    got = sorted(tuple(np.round(w.points_m.reshape(-1), 6)) for w in lines)
    want = sorted(tuple(np.round(np.array(seg).reshape(-1), 6)) for seg in floor.plan.walls)
    assert got == want
    assert sorted(tuple(map(tuple, np.round(s.points_m, 6))) for s in solids) == \
        sorted(tuple(map(tuple, np.round(np.array(f), 6))) for f in floor.furniture)
    sc = load_scenario(path)                  # the localizer's and the tour's checks run here
    assert sc.ticks == floor.ticks and sc.seed == 2
    assert {r.name for r in sc.roles} >= {"world", "vital", "localizer"}
    assert sc.section("robot")["kind"] == "ackermann" and sc.section("sensors")["preset"] == "laser"


@pytest.mark.parametrize("size", [[2.0, 3.0], [60.0, 10.0], [10.0, 25.0], [5.0], "6x5", [float("nan"), 4.0]])
def test_a_size_the_generator_cannot_make_names_size_m(size):
    with pytest.raises(ScenarioError) as error:
        floorgen.generate(1, size)
    assert error.value.field == "size_m"


def test_a_bad_seed_names_seed():
    with pytest.raises(ScenarioError) as error:
        floorgen.generate(-1, [6, 5])
    assert error.value.field == "seed"


def test_kinematics_and_sensors_cover_both_kinds_over_four_seeds():
    kinds = {(floorgen.generate(s, [6, 5]).robot.kind, floorgen.generate(s, [6, 5]).robot.sensor) for s in range(4)}
    assert kinds == {("ackermann", "sonar"), ("differential", "sonar"), ("ackermann", "laser"),
                     ("differential", "laser")}




@pytest.mark.parametrize("size", floorgen.SIZES_M[1:])
def test_ackermann_robots_enter_rooms_too(size):
    """A room too small for a keyhole turn-round is entered and left backing out (reverse pieces)."""
    for seed in (0, 2):
        floor = floorgen.generate(seed, size)
        assert floor.robot.kind == "ackermann" and floor.visited, f"seed {seed}: the tour enters no room"
    backs = [p for seed in (0, 2) for p in floorgen.generate(seed, floorgen.SIZES_M[2]).path if p.get("reverse")]
    assert backs, "the 12 x 8 m floors' rooms are too small for the keyhole: some visit backs out"

"""MMAA in the five-role stack, measured from the recording against the world's truth: an unmapped box the
robot passes close by enters the map on its outline; a person walking in the corridor never does; a
mapped wall the world lacks leaves the map where the robot drove past it."""
import pytest

from scenarios.experiments.map_update import REMOVED_WALL_GOALS, run_job

WORLD = """[world]
plan = "plan.dxf"
wall_height_m = 0.33
wall_thickness_m = 0.02

[[world.objects]]
name = "box"
shape = "box"
size_m = [0.10, 0.10, 0.12]
pose = [1.32, 1.05, 0.0]

[[world.movers]]
name = "person"
radius_m = 0.03
height_m = 0.25
waypoints = [[1.65, 0.30], [1.65, 1.30]]
speed_mps = 0.04
loop = false

"""


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_box_passed_close_enters_the_map_on_its_outline_and_a_walking_person_never_does():
    """North up the corridor 12 cm past the box's west face (x = 1.27) and back: the polygon inserted for
    it lies within OUTLINE_M of its true outline; nothing was ever inserted where the person walked."""
    result = run_job({"world": "custom", "world_toml": WORLD, "goals": [[1.15, 1.24], [1.15, 0.55]], "seed": 1,
                      "ticks": 1400, "particles": 200})
    assert result["goals_reached"] == 2 and result["collisions"] == 0, result
    (box,) = result["objects"]
    assert box["inserted"] is not None, result
    assert box["distance_m"] <= 0.03, result
    assert result["movers_inserted"] == {} and result["stray"] == [], result


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_a_mapped_wall_missing_from_the_world_leaves_the_map():
    """trinity_dynamic1's world lacks room1's south wall (wall_4, 92 cm); west along corridor_w under it and
    back: the map keeps less than half of it (the ends, where the evidence is ambiguous; measured 21 %)
    and gains no polygon."""
    result = run_job({"world": "trinity_dynamic1", "goals": [list(g) for g in REMOVED_WALL_GOALS[:2]], "seed": 1,
                      "ticks": 2000, "particles": 200})
    assert result["goals_reached"] == 2 and result["collisions"] == 0, result
    walls = {w["id"]: w for w in result["removed_walls"]}
    assert set(walls) == {"wall_4", "wall_13"}, result
    assert walls["wall_4"]["held_m"] < 0.5 * walls["wall_4"]["length_m"], result
    assert result["polygons"] == 0, result

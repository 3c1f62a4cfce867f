"""MMAA in the five-role stack, measured from the recording against the world's truth: an unmapped box the
robot passes close by enters the map on its outline; a person walking in the corridor never does."""
import pytest

from scenarios.experiments.map_update import run_job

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

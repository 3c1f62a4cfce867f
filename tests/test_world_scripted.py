"""The scripted vital driver: exact pieces, open-loop tours that close on themselves, cyclic scripts,
and the shipped tours run without a collision.

    start -> 1 m -> spin 90 -> 1 m -> spin 90 -> ... back to start (a differential robot, no error)
"""
from __future__ import annotations

import math
import textwrap

import pytest

from bus.participant import Context
from bus.r250 import stream_for
from layers.scripted import ScriptedDriver, path_pieces
from scenarios.loader import load_scenario
from scenarios.robot import robot_config
from world.harness import WorldHarness

SQUARE = """
[run]
name = "square"
seed = 2
dt_s = 0.05
ticks = 400

[roles.world]
impl = "world.participant:World"

[roles.vital]
impl = "layers.scripted:ScriptedDriver"
speed_mps = 0.3
cyclic = {cyclic}
path = [{{straight_m = 1.0}}, {{turn_deg = 90.0, radius_m = 0.0}}, {{straight_m = 1.0}}, {{turn_deg = 90.0, radius_m = 0.0}},
        {{straight_m = 1.0}}, {{turn_deg = 90.0, radius_m = 0.0}}, {{straight_m = 1.0}}, {{turn_deg = 90.0, radius_m = 0.0}}]

[[world.objects]]
name = "post"
shape = "cylinder"
radius_m = 0.05
height_m = 0.5
pose = [5.0, 5.0, 0.0]

[robot]
kind = "differential"
length_m = 0.3
width_m = 0.3
axle_m = 0.25
wheel_radius_m = 0.05
start_pose = [1.0, 1.0, 0.0]
actuator_error_rel = 0.0
"""


def driver_for(scenario) -> ScriptedDriver:
    driver = ScriptedDriver()
    spec = scenario.role("vital")
    driver.setup(Context("vital", scenario, spec.params, stream_for(scenario.seed, "vital"), scenario.dt_s, scenario.seed))
    return driver


def drive(scenario, ticks: int):
    world, driver = WorldHarness(scenario), driver_for(scenario)
    pending, outs = None, []
    for tick in range(ticks):
        out = world.step(pending)
        pending = driver.step(tick, None).get("command")
        outs.append(out)
    return outs


def test_pieces_are_exact():
    scenario = load_scenario("trinity_tour")
    robot = robot_config(scenario)
    pieces = path_pieces("x", scenario.role("vital").params["path"], 0.085, 0.05, robot)
    for (n, command), item in zip(pieces, scenario.role("vital").params["path"]):
        length = item.get("straight_m") or abs(math.radians(item["turn_deg"])) * item["radius_m"]
        assert n * 0.05 * command["speed_mps"] == pytest.approx(length, rel=1e-12)
        if "turn_deg" in item:
            assert abs(command["steer_rad"]) == pytest.approx(math.atan(0.06 / item["radius_m"]), abs=1e-15)
            assert math.copysign(1, command["steer_rad"]) == math.copysign(1, item["turn_deg"])


def test_square_tour_closes_on_itself(tmp_path):
    path = tmp_path / "square.toml"
    path.write_text(textwrap.dedent(SQUARE).format(cyclic="false"))
    scenario = load_scenario(path)
    driver = driver_for(scenario)
    outs = drive(scenario, driver.total_ticks + 5)
    corner = outs[round(1.0 / 0.3 / 0.05)]["truth"]["pose"]
    assert corner[0] == pytest.approx(2.0, abs=0.01) and corner[1] == pytest.approx(1.0, abs=1e-9)
    end = outs[-1]["truth"]["pose"]
    assert end[:2].tolist() == pytest.approx([1.0, 1.0], abs=1e-9)
    assert math.remainder(end[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert outs[-1]["encoders"] == {"left_mps": 0.0, "right_mps": 0.0}       # stopped at the end


def test_a_reversed_piece_retraces_the_forward_one(tmp_path):
    """Forward 1 m, a quarter circle left, then the same two reversed: back at the start, heading as it was."""
    text = textwrap.dedent(SQUARE).format(cyclic="false").replace(
        "path = [{straight_m = 1.0}, {turn_deg = 90.0, radius_m = 0.0}, {straight_m = 1.0}, {turn_deg = 90.0, radius_m = 0.0},\n"
        "        {straight_m = 1.0}, {turn_deg = 90.0, radius_m = 0.0}, {straight_m = 1.0}, {turn_deg = 90.0, radius_m = 0.0}]",
        "path = [{straight_m = 1.0}, {turn_deg = 90.0, radius_m = 0.5}, {turn_deg = 90.0, radius_m = 0.5, reverse = true},\n"
        "        {straight_m = 1.0, reverse = true}]")
    assert "reverse = true" in text
    path = tmp_path / "back.toml"
    path.write_text(text)
    scenario = load_scenario(path)
    driver = driver_for(scenario)
    outs = drive(scenario, driver.total_ticks + 5)
    turned = max(outs, key=lambda o: o["truth"]["pose"][1])["truth"]["pose"]
    assert turned[1] == pytest.approx(1.5, abs=0.01) and turned[0] == pytest.approx(2.5, abs=0.01)   # the arc's end
    end = outs[-1]["truth"]["pose"]
    assert end[:2].tolist() == pytest.approx([1.0, 1.0], abs=1e-6)
    assert math.remainder(end[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_reverse_must_be_a_flag(tmp_path):
    from bus.errors import ScenarioError
    text = textwrap.dedent(SQUARE).format(cyclic="false").replace("{straight_m = 1.0}, {turn_deg", "{straight_m = 1.0, reverse = 1}, {turn_deg", 1)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as error:
        driver_for(load_scenario(path))
    assert error.value.field == "roles.vital.path[0].reverse"


def test_cyclic_script_repeats(tmp_path):
    path = tmp_path / "square.toml"
    path.write_text(textwrap.dedent(SQUARE).format(cyclic="true"))
    driver = driver_for(load_scenario(path))
    period = driver.total_ticks
    first = [driver.step(t, None) for t in range(period)]
    second = [driver.step(t, None) for t in range(period, 2 * period)]
    assert first == second and first[0]["command"]["op"] == "wheels"


def test_timed_script(tmp_path):
    head, tail = textwrap.dedent(SQUARE).format(cyclic="false").split("speed_mps = 0.3\n")
    script = "script = [{for_s = 1.0, left_mps = 0.1, right_mps = 0.1}, {for_s = 0.5, stop = true}]\n\n"
    (tmp_path / "s.toml").write_text(head + script + tail.split("\n\n", 1)[1])
    outs = drive(load_scenario(tmp_path / "s.toml"), 40)
    assert outs[-1]["truth"]["pose"][0] == pytest.approx(1.0 + 0.1 * 1.0, abs=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["pipca", "trinity_dynamic3", "trinity_furniture", "trinity_movers"])
def test_shipped_tours_are_collision_free(name):
    from bus.inproc import run_scenario
    events, last = [], {}

    def observe(tick, writes):
        if "world/collisions" in writes:
            events.extend(writes["world/collisions"]["events"])
            last["pose"] = writes["world/truth"]["pose"]

    scenario = load_scenario(name)
    run_scenario(scenario, observer=observe)
    assert events == []
    start = robot_config(scenario).start_pose
    if name.startswith("trinity"):
        assert math.dist(last["pose"][:2], start[:2]) < 0.06

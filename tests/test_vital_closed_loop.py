"""The vital layer in closed loop with the real world on the Trinity arena (6 x 8 cm Ackermann, 16 sonars).

    world --ranges--> vital --command--> world
      |                 ^  ^
      truth            /    \\  state, target, estimate (vital's key params point at the stand-in)
      v               /      \\
    sequencer (a stand-in functional layer and localizer, defined here; not a control role, so it may
               read the truth: it plays the localizer's estimate and MIDA's waypoints)

Physical metrics (collisions, distance to the goal, clearance to the walls) come from world/collisions
and world/truth, read by the test as an observer of the run, never by the vital role.
"""
from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

from bus.inproc import run_scenario
from bus.participant import Context, Participant
from scenarios.loader import load_scenario

ROOT = Path(__file__).resolve().parents[1]
TRINITY = ROOT / "scenarios" / "trinity"


class Sequencer(Participant):
    """A stand-in functional layer: enables `behaviours`, hands out `waypoints` (m) one by one (the next
    when the true position is within `advance_m` of the current one), and republishes the true pose
    as the estimate. Params: behaviours = [...], waypoints = [[x, y], ...], advance_m."""

    role = "sequencer"
    period = 1
    reads = ("world/truth",)

    def setup(self, ctx: Context) -> None:
        self.behaviours = list(ctx.params.get("behaviours", ["stop"]))
        self.waypoints = [tuple(float(v) for v in w) for w in ctx.params.get("waypoints", ())]
        self.advance_m = float(ctx.params.get("advance_m", 0.1))
        self.index = 0

    def state(self) -> dict:
        return {"index": self.index}

    def restore(self, state: dict) -> None:
        self.index = int(state["index"])

    def step(self, tick: int, bb) -> dict:
        truth = bb.get("world/truth")
        out: dict = {"state": {"state": "test", "behaviours": self.behaviours, "goal_index": 0, "goal_m": None,
                               "reason": "test", "since_tick": 0}}
        if truth is None:
            return out
        x, y, theta = (float(v) for v in truth["pose"])
        out["estimate"] = {"x_m": x, "y_m": y, "theta_rad": theta, "probability": 1.0, "dispersion_m": 0.0,
                           "grouped": 1.0, "localized": True, "cycles_localized": tick}
        if self.waypoints:
            last = len(self.waypoints) - 1
            wx, wy = self.waypoints[self.index]
            if self.index < last and math.hypot(wx - x, wy - y) < self.advance_m:
                self.index += 1
            out["target"] = {"target_m": list(self.waypoints[self.index]), "waypoint_index": self.index,
                             "request_id": 1, "final": self.index == last}
        return out


def trinity_scenario(tmp_path: Path, ticks: int, start_pose, sequencer: str, vital: str = "", seed: int = 3,
                     robot: str = "", world: str = "") -> Path:
    """A Trinity scenario with world, vital and the stand-in sequencer; `sequencer`, `vital`, `robot` and
    `world` are TOML lines added to their tables (world: e.g. [[world.objects]] blocks)."""
    robot = robot or textwrap.dedent("""
        kind = "ackermann"
        length_m = 0.08
        width_m = 0.06
        height_m = 0.06
        wheel_radius_m = 0.01
        wheelbase_m = 0.06
        track_m = 0.05
        max_steer_deg = 30.0
        max_speed_mps = 0.3
    """)
    text = f"""
[run]
name = "vital_loop"
seed = {seed}
dt_s = 0.05
ticks = {ticks}

[roles.world]
impl = "world.participant:World"

[roles.sequencer]
impl = "tests.test_vital_closed_loop:Sequencer"
{sequencer}

[roles.vital]
impl = "layers.vital:Vital"
estimate_key = "sequencer/estimate"
state_key = "sequencer/state"
target_key = "sequencer/target"
{vital}

[world]
plan = "plan.dxf"
wall_height_m = 0.33
wall_thickness_m = 0.02
{world}

[robot]
{robot}
start_pose = [{start_pose[0]}, {start_pose[1]}, {start_pose[2]}]

[sensors]
ring = 16
preset = "sonar"
ring_radius_m = 0.03
z_m = 0.04
min_range_m = 0.01
max_range_m = 1.0
"""
    (tmp_path / "plan.dxf").write_bytes((TRINITY / "plan.dxf").read_bytes())   # recordings carry it
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


class Observer:
    """Collects the true poses, collisions and vital's outputs of a run."""

    def __init__(self):
        self.poses: list[np.ndarray] = []
        self.collisions = 0
        self.speeds: list[float] = []
        self.active: list[list[str]] = []
        self.view_ticks: list[int] = []       # the ticks vital/behaviours was written at

    def __call__(self, tick: int, writes: dict) -> None:
        if "world/truth" in writes:
            self.poses.append(np.asarray(writes["world/truth"]["pose"], dtype=np.float64))
        if "world/collisions" in writes:
            self.collisions = int(writes["world/collisions"]["count"])
        if "vital/behaviours" in writes:
            self.speeds.append(float(writes["vital/behaviours"]["speed_mps"]))
            self.active.append(list(writes["vital/behaviours"]["active"]))
            self.view_ticks.append(tick)


def clearance_m(scenario, poses) -> float:
    """The least distance (m) between the robot's footprint and any wall or object over the run."""
    from shapely.geometry import LineString
    from shapely.ops import unary_union

    from scenarios.robot import robot_config
    from world.floorplans import trinity
    from world.participant import footprint_at
    robot = robot_config(scenario)
    half_wall = 0.01
    walls = unary_union([LineString(w) for w in trinity().walls])
    objects = [o for o in scenario.section("world").get("objects", ())]
    from shapely.geometry import box
    solids = [box(o["pose"][0] - o["size_m"][0] / 2, o["pose"][1] - o["size_m"][1] / 2,
                  o["pose"][0] + o["size_m"][0] / 2, o["pose"][1] + o["size_m"][1] / 2) for o in objects]
    least = math.inf
    for pose in poses:
        body = footprint_at(robot, tuple(pose))
        least = min([least, body.distance(walls) - half_wall] + [body.distance(s) for s in solids])
    return least


BOX_IN_THE_CORRIDOR = """
[[world.objects]]
name = "box"
shape = "box"
size_m = [0.08, 0.08, 0.20]
pose = [1.15, 1.05, 0.0]
"""
START = (1.15, 0.68, math.pi / 2)             # the middle of the central corridor, facing north
#: corridor -> round an unmapped box -> corridor_e -> door 2 (1.50-1.96 m at y = 1.72) -> room 2
TO_ROOM2 = [[1.15, 1.30], [1.55, 1.49], [1.73, 1.72], [1.73, 2.00], [1.95, 2.20]]


def run_loop(tmp_path, ticks, sequencer, world="", seed=3, vital="", start=START):
    scenario = load_scenario(trinity_scenario(tmp_path, ticks, start, sequencer, vital=vital, seed=seed,
                                              world=world))
    observer = Observer()
    result = run_scenario(scenario, observer=observer)
    return scenario, observer, result


def test_goto_and_avoid_reach_a_room_through_its_door_around_an_unmapped_box(tmp_path):
    sequencer = f'behaviours = ["goto", "avoid"]\nwaypoints = {TO_ROOM2}\nadvance_m = 0.10'
    scenario, seen, _ = run_loop(tmp_path, 600, sequencer, BOX_IN_THE_CORRIDOR)
    poses = np.array(seen.poses)
    goal = np.array(TO_ROOM2[-1])
    assert seen.collisions == 0
    assert np.hypot(*(poses[-1, :2] - goal)) < 0.05                  # reached within r = 5 cm
    assert poses[-1, 1] > 1.72 + 0.05                                  # in room 2, beyond its door
    assert clearance_m(scenario, poses) > 0.02                       # never brushed a wall or the box
    assert seen.active[-1] == ["stop"]                               # at the final target it stops
    assert np.mean([v for v in seen.speeds if v > 0]) > 0.06         # cruising near 0.08 m/s
    side = poses[(poses[:, 1] > 1.0) & (poses[:, 1] < 1.10), 0]
    assert np.all(np.abs(side - 1.15) > 0.04 + 0.03)                 # it passed beside the box, not through


def test_wander_and_avoid_roam_without_collision(tmp_path):
    scenario, seen, _ = run_loop(tmp_path, 1000, 'behaviours = ["wander", "avoid"]', BOX_IN_THE_CORRIDOR, seed=1)
    poses = np.array(seen.poses)
    assert seen.collisions == 0
    assert clearance_m(scenario, poses) > 0.005
    travelled = float(np.sum(np.hypot(*np.diff(poses[:, :2], axis=0).T)))
    assert travelled > 2.0                                           # it kept moving (3.1 m, 0.06 m/s mean)
    cells = {(int(x / 0.1), int(y / 0.1)) for x, y in poses[:, :2]}
    assert len(cells) > 25                                           # and roamed (38 cells of 10 cm)
    assert any(s < 0 for s in seen.speeds)                           # backing off a wall at least once


def test_reverse_turns_the_robot_toward_a_target_behind_it_in_the_narrow_corridor(tmp_path):
    """Between room 1's and room 2's walls (46 cm apart) the curve needs a K-turn: back, forward, back."""
    behind = [1.15, 1.40]
    scenario, seen, _ = run_loop(tmp_path, 200, f'behaviours = ["reverse"]\nwaypoints = [{behind}]',
                                 start=(1.15, 1.80, math.pi / 2))
    poses = np.array(seen.poses)
    x, y, theta = poses[-1]
    bearing = math.atan2(behind[1] - y, behind[0] - x) - theta
    bearing = math.atan2(math.sin(bearing), math.cos(bearing))
    assert abs(bearing) < math.radians(20.0) + 0.02                  # it ends facing the target
    assert seen.collisions == 0 and clearance_m(scenario, poses) > 0.01
    assert min(seen.speeds) < 0 and seen.speeds[-1] == 0.0           # backed up, then stopped
    assert max(seen.speeds) > 0                                      # with a forward leg when the rear was near


def test_vital_is_deterministic_in_process_and_over_zenoh(tmp_path):
    from bus.launcher import run_zenoh
    sequencer = 'behaviours = ["wander", "avoid"]'
    scenario = load_scenario(trinity_scenario(tmp_path, 100, START, sequencer, world=BOX_IN_THE_CORRIDOR))
    first, second = run_scenario(scenario), run_scenario(scenario)
    assert first.fingerprint == second.fingerprint
    assert run_scenario(scenario.with_overrides(seed=4)).fingerprint != first.fingerprint
    over_zenoh = run_zenoh(scenario, tmp_path / "z", "det-vital", record=False)
    assert over_zenoh.fingerprint == first.fingerprint
    assert over_zenoh.dropped == 0 and over_zenoh.forged == 0


def test_a_differential_robot_reaches_room3_through_its_door(tmp_path):
    """The same role on a differential robot of the same size: `wheels` commands instead of `drive`."""
    robot = textwrap.dedent("""
        kind = "differential"
        length_m = 0.08
        width_m = 0.06
        height_m = 0.06
        wheel_radius_m = 0.01
        axle_m = 0.05
        max_speed_mps = 0.3
    """)
    to_room3 = [[1.30, 0.85], [1.60, 0.53], [1.84, 0.53], [2.00, 0.53], [2.15, 0.40]]
    scenario = load_scenario(trinity_scenario(
        tmp_path, 360, START, f'behaviours = ["goto", "avoid"]\nwaypoints = {to_room3}\nadvance_m = 0.10',
        robot=robot))
    seen = Observer()
    run_scenario(scenario, observer=seen)
    poses = np.array(seen.poses)
    assert seen.collisions == 0 and clearance_m(scenario, poses) > 0.02
    assert np.hypot(*(poses[-1, :2] - np.array(to_room3[-1]))) < 0.05 and poses[-1, 0] > 1.84 + 0.05


class WanderOrder(Participant):
    """A stand-in functional layer that only ever asks for wander + avoid (it reads nothing)."""

    role = "functional"
    period = 1

    def step(self, tick: int, bb) -> dict:
        return {"state": {"state": "wandering", "behaviours": ["wander", "avoid"], "goal_index": -1, "goal_m": None,
                          "reason": "start", "since_tick": 0}}


def test_hot_swap_from_the_scripted_driver_to_the_behaviours(tmp_path):
    """The scripted tour's table runs the behaviours too: swapped at tick 40, vital starts cold from the
    blackboard, wanders on without collision, and the swapped run is the same twice."""
    from bus.inproc import Swap
    text = trinity_scenario(tmp_path, 220, START, "").read_text()
    text = text.replace('[roles.sequencer]\nimpl = "tests.test_vital_closed_loop:Sequencer"',
                        '[roles.functional]\nimpl = "tests.test_vital_closed_loop:WanderOrder"')
    start = text.index("[roles.vital]")
    end = text.index("[world]")
    text = text[:start] + ('[roles.vital]\nimpl = "layers.scripted:ScriptedDriver"\nspeed_mps = 0.085\n'
                           'path = [{straight_m = 0.40}]\n\n') + text[end:]
    (tmp_path / "scenario.toml").write_text(text)
    scenario = load_scenario(tmp_path / "scenario.toml")
    runs = []
    for _ in range(2):
        seen = Observer()
        runs.append(run_scenario(scenario, observer=seen, swaps=[Swap("vital", "layers.vital:Vital", 40)]).fingerprint)
    poses = np.array(seen.poses)
    assert runs[0] == runs[1]
    assert seen.view_ticks[0] == 40                                    # the behaviours' view from the swap on
    assert seen.collisions == 0 and clearance_m(scenario, poses) > 0.005
    script_end = 0.40 / 0.085 / 0.05                                   # ~94 ticks: the script would stop there
    assert np.hypot(*(poses[-1, :2] - poses[int(script_end) + 10, :2])) > 0.05   # but the robot wanders on


def test_the_pipca_robot_with_default_params_enters_a_room_through_its_door(tmp_path):
    """The same defaults, scaled from the 30 x 50 cm PIPCA robot (5 m sonars): from the 2 m corridor
    through a 0.9 m door into room s2, stopping within arrive_m = L / 2 = 25 cm of the goal."""
    from shapely.geometry import LineString
    from shapely.ops import unary_union

    from scenarios.robot import robot_config
    from world.floorplans import pipca
    from world.participant import footprint_at
    shipped = (ROOT / "scenarios" / "pipca" / "scenario.toml").read_text()
    robot_and_sensors = shipped[shipped.index("[robot]"):].replace("start_pose = [3.0, 8.5, 0.0]",
                                                                     "start_pose = [10.0, 8.5, 0.0]")
    waypoints = [[12.0, 8.2], [12.0, 7.5], [12.0, 6.5], [12.5, 5.0]]
    (tmp_path / "plan.dxf").write_bytes((ROOT / "scenarios" / "pipca" / "plan.dxf").read_bytes())
    (tmp_path / "scenario.toml").write_text(f"""
[run]
name = "vital_pipca"
seed = 3
dt_s = 0.05
ticks = 480

[roles.world]
impl = "world.participant:World"

[roles.sequencer]
impl = "tests.test_vital_closed_loop:Sequencer"
behaviours = ["goto", "avoid"]
waypoints = {waypoints}
advance_m = 0.6

[roles.vital]
impl = "layers.vital:Vital"
estimate_key = "sequencer/estimate"
state_key = "sequencer/state"
target_key = "sequencer/target"

[world]
plan = "plan.dxf"
wall_height_m = 2.5
wall_thickness_m = 0.1

{robot_and_sensors}""")
    scenario = load_scenario(tmp_path / "scenario.toml")
    seen = Observer()
    run_scenario(scenario, observer=seen)
    poses = np.array(seen.poses)
    robot = robot_config(scenario)
    walls = unary_union([LineString(w) for w in pipca().walls])
    least = min(footprint_at(robot, tuple(p)).distance(walls) - 0.05 for p in poses)
    assert seen.collisions == 0 and least > 0.03
    assert np.hypot(*(poses[-1, :2] - np.array(waypoints[-1]))) < 0.25 + 0.02
    assert poses[-1, 1] < 7.5 - 0.5 and seen.active[-1] == ["stop"]        # inside the room, stopped
    assert max(seen.speeds) > 0.4                                          # cruising near 0.5 m/s (L/s)

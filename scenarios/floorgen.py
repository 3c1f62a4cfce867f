"""Seeded procedural floor plans with a robot and a scripted tour that never collides (docs/generated-floors.md).

A floor is a pure function of (seed, size): every random choice comes from the R250 stream
`bus.r250.stream_for(seed, "floorgen")`. Layout: a corridor along x across the whole floor, a band of
rooms on each side (random widths), one door per room onto the corridor, furniture boxes against the
rooms' outer walls. The robot (Ackermann on even seeds, differential on odd ones; a sonar ring when
seed // 2 is even, a laser ring otherwise) is sized from the floor. Its tour drives the corridor west to
east and into every room whose visit keeps `clearance_m` off walls and furniture (the generator checks
the swept footprint with shapely); Ackermann robots turn round in a room by a keyhole (270° one way,
90° the other), differential ones on the spot.

`python -m scenarios.floorgen SEED WIDTH_M DEPTH_M [FOLDER]` writes scenario.toml, plan.dxf, regions.dxf
and topology.txt; `simrob run FOLDER/scenario.toml` runs it.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import ezdxf
import numpy as np
from shapely import affinity
from shapely.geometry import LineString, Polygon, box
from shapely.ops import unary_union
from shapely.prepared import prep

from bus.errors import ScenarioError
from bus.r250 import stream_for
from world.floorplans import (FURNITURE_LAYER, WALL_LAYER, Floorplan, Region, _new_doc, topology_text,
                              write_regions_dxf)

#: the benchmark's floor sizes (width along x, depth along y), smallest first
SIZES_M = ((3.0, 3.0), (6.0, 5.0), (12.0, 8.0), (25.0, 12.0), (50.0, 20.0))
WIDTH_RANGE_M = (3.0, 50.0)
DEPTH_RANGE_M = (3.0, 20.0)
WALL_THICKNESS_M = 0.10
WALL_HEIGHT_M = 1.0
FURNITURE_HEIGHT_M = 0.6
DT_S = 0.1
#: the swept footprint's sampling step along the tour, as a share of the robot's length
SAMPLE_PER_LENGTH = 0.25
#: a room visit tries up to VISIT_DEPTHS depths, each VISIT_DEPTH_STEP robot lengths shallower than the last
VISIT_DEPTHS = 8
VISIT_DEPTH_STEP = 0.25

Point = tuple[float, float]


@dataclass(frozen=True)
class Robot:
    """The generated robot: kind, footprint (m), wheelbase / axle (m), turn radius of the tour (m), speed
    (m/s), sensor kind ('sonar' | 'laser') and its ring's size and range (m)."""

    kind: str
    length_m: float
    width_m: float
    wheelbase_m: float
    axle_m: float
    turn_radius_m: float
    speed_mps: float
    sensor: str
    ring: int
    max_range_m: float

    @property
    def center_x_m(self) -> float:
        return self.wheelbase_m / 2 if self.kind == "ackermann" else 0.0


@dataclass(frozen=True)
class GeneratedFloor:
    """A floor plan (walls, regions, adjacency), furniture footprints (closed polygons, m), the robot, its
    start pose (x_m, y_m, theta_rad), its tour (path pieces of layers.scripted), the tour's length (m) and
    its nearest approach to a wall or furniture (m), the clearance it was checked against, and the rooms
    the tour visits."""

    seed: int
    size_m: tuple[float, float]
    plan: Floorplan
    furniture: tuple[tuple[Point, ...], ...]
    robot: Robot
    start_pose: tuple[float, float, float]
    path: tuple[dict, ...]
    tour_length_m: float
    min_clearance_m: float
    clearance_m: float
    visited: tuple[str, ...]

    @property
    def name(self) -> str:
        return f"floor_{self.size_m[0]:g}x{self.size_m[1]:g}_s{self.seed}"

    @property
    def ticks(self) -> int:
        """Run length: the tour's pieces (rounded to whole ticks as the driver does) plus 20 still ticks."""
        return tour_ticks(self.path, self.robot) + 20


# --- validation ----------------------------------------------------------------------------------------
def check_size(size_m: Any, file: str = "floorgen") -> tuple[float, float]:
    """[width_m, depth_m] -> floats; ScenarioError naming size_m when it is not a floor we can generate."""
    if (not isinstance(size_m, (list, tuple)) or len(size_m) != 2 or
            not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in size_m)):
        raise ScenarioError(file, "size_m", f"expected [width_m, depth_m], got {size_m!r}", "give two numbers in metres")
    w, h = float(size_m[0]), float(size_m[1])
    if not WIDTH_RANGE_M[0] <= w <= WIDTH_RANGE_M[1] or not DEPTH_RANGE_M[0] <= h <= DEPTH_RANGE_M[1]:
        raise ScenarioError(file, "size_m", f"{w:g} x {h:g} m is outside the generator's range "
                            f"(width {WIDTH_RANGE_M[0]:g}-{WIDTH_RANGE_M[1]:g} m, depth {DEPTH_RANGE_M[0]:g}-"
                            f"{DEPTH_RANGE_M[1]:g} m)", "give e.g. size_m = [6, 5]; the corridor runs along the width")
    return w, h


def check_seed(seed: Any, file: str = "floorgen") -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2 ** 63:
        raise ScenarioError(file, "seed", f"{seed!r} is not an integer in [0, 2**63)", "give e.g. seed = 1")
    return seed


# --- the robot -----------------------------------------------------------------------------------------
def make_robot(seed: int, size_m: tuple[float, float]) -> Robot:
    """The robot of a floor: length 5 % of the smaller side (16-50 cm), width 80 % of it; the tour's turn
    radius 1.25 lengths (an Ackermann robot's wheelbase is 75 % of its length and steers 35°, so it can);
    speed 1.5 lengths per second (0.2-0.6 m/s); sonars reach 3 m on floors under 8 m, 5 m beyond."""
    s = min(size_m)
    length = round(min(0.5, max(0.16, 0.05 * s)), 3)
    width = round(0.8 * length, 3)
    kind = "ackermann" if seed % 2 == 0 else "differential"
    sensor = "sonar" if (seed // 2) % 2 == 0 else "laser"
    return Robot(kind=kind, length_m=length, width_m=width, wheelbase_m=round(0.75 * length, 3),
                 axle_m=round(0.8 * width, 3), turn_radius_m=round(1.25 * length, 3),
                 speed_mps=round(min(0.6, max(0.2, 1.5 * length)), 3), sensor=sensor,
                 ring=16 if sensor == "sonar" else 24,
                 max_range_m=(3.0 if s < 8 else 5.0) if sensor == "sonar" else 10.0)


# --- the layout ----------------------------------------------------------------------------------------
def _split(rng: Any, x0: float, x1: float, lo: float, hi: float) -> list[tuple[float, float]]:
    """Cut [x0, x1] into pieces of lo..hi metres (the last piece absorbs a remainder shorter than lo)."""
    cuts, x = [x0], x0
    while x1 - x >= 2 * lo:
        step = lo + (min(hi, x1 - x - lo) - lo) * float(rng.uniform())
        x = round(x + step, 2)
        cuts.append(x)
    cuts[-1] = x1
    return list(zip(cuts[:-1], cuts[1:]))


def _rect(x0: float, y0: float, x1: float, y1: float) -> tuple[Point, ...]:
    return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))


@dataclass(frozen=True)
class _Room:
    name: str
    side: int              # -1 south of the corridor, +1 north
    x0: float
    x1: float
    y_door: float          # the corridor wall's line
    y_far: float           # the outer wall's line
    door_x: float
    door_w: float


def _layout(rng: Any, w: float, h: float, robot: Robot, clearance: float):
    L, r = robot.length_m, robot.turn_radius_m
    # an Ackermann robot on a floor 5 m deep or more gets a corridor it can turn round in (a keyhole sweeps 2 r)
    turn = 4 * r + robot.length_m if robot.kind == "ackermann" and h >= 5.0 else 2 * r
    cw = round(max(0.9, turn + robot.width_m + 2 * clearance) * (1.0 + 0.3 * float(rng.uniform())), 2)
    cw = min(cw, h - 2.0)
    yc0 = round((h - cw) / 2 + (float(rng.uniform()) - 0.5) * 0.3 * (h - cw - 2.0), 2)
    yc1 = round(yc0 + cw, 2)
    door_w = round(max(0.6, robot.width_m + 2 * clearance + 0.2, 2.0 * L), 2)
    room_lo = max(1.2, door_w + 0.6)
    room_hi = max(room_lo + 0.5, min(6.0, w / 2))
    rooms: list[_Room] = []
    for side, y_door, y_far in ((-1, yc0, 0.0), (1, yc1, h)):
        for k, (x0, x1) in enumerate(_split(rng, 0.0, w, room_lo, room_hi)):
            slack = (x1 - x0) - door_w - 0.4
            door_x = round(x0 + 0.2 + door_w / 2 + slack * float(rng.uniform()), 2)
            rooms.append(_Room(f"room_{'s' if side < 0 else 'n'}{k + 1}", side, x0, x1, y_door, y_far, door_x, door_w))
    return (yc0, yc1), rooms


def _walls(w: float, h: float, rooms: list[_Room]) -> list[tuple[Point, Point]]:
    walls: list[tuple[Point, Point]] = [((0.0, 0.0), (w, 0.0)), ((w, 0.0), (w, h)), ((w, h), (0.0, h)),
                                        ((0.0, h), (0.0, 0.0))]
    for room in rooms:
        if room.x0 > 0:
            walls.append(((room.x0, room.y_door), (room.x0, room.y_far)))
        a, b = room.door_x - room.door_w / 2, room.door_x + room.door_w / 2
        walls.append(((room.x0, room.y_door), (round(a, 3), room.y_door)))
        walls.append(((round(b, 3), room.y_door), (room.x1, room.y_door)))
    return walls


def _furniture(rng: Any, room: _Room, robot: Robot) -> tuple[Point, ...] | None:
    """A box against the room's outer wall (60 % of rooms), away from the door's line; None for no box."""
    if float(rng.uniform()) >= 0.6:
        return None
    depth = abs(room.y_door - room.y_far)
    bw = round((0.2 + 0.3 * float(rng.uniform())) * (room.x1 - room.x0), 2)
    bd = round(min(0.35 * depth, 3 * robot.length_m * (0.5 + float(rng.uniform()))), 2)
    left = float(rng.uniform()) < 0.5
    inset = WALL_THICKNESS_M / 2 + 0.02
    x0 = room.x0 + inset if left else room.x1 - inset - bw
    y_wall = room.y_far + (inset if room.side < 0 else -inset)
    y0, y1 = (y_wall, y_wall + bd) if room.side < 0 else (y_wall - bd, y_wall)
    return _rect(round(x0, 3), round(y0, 3), round(x0 + bw, 3), round(y1, 3))


# --- the tour ------------------------------------------------------------------------------------------
def trace(path: tuple[dict, ...] | list[dict], start: tuple[float, float, float], robot: Robot,
          step_m: float) -> np.ndarray:
    """Poses (n, 3) every step_m or less along a path of straights and arcs (exact geometry, no noise)."""
    x, y, th = start
    out = [(x, y, th)]
    for piece in path:
        back = -1.0 if piece.get("reverse", False) else 1.0      # a reverse piece retraces the forward one
        if "straight_m" in piece:
            n = max(1, math.ceil(piece["straight_m"] / step_m))
            for i in range(1, n + 1):
                d = back * piece["straight_m"] * i / n
                out.append((x + d * math.cos(th), y + d * math.sin(th), th))
            x, y = out[-1][0], out[-1][1]
            continue
        angle, radius = back * math.radians(piece["turn_deg"]), piece["radius_m"]
        n = max(1, math.ceil(max(abs(angle) * radius, abs(angle) * robot.length_m / 2) / step_m))
        if radius == 0:
            for i in range(1, n + 1):
                out.append((x, y, th + angle * i / n))
        else:
            sign = back * math.copysign(1.0, angle)          # the centre stays on the steering's side
            cx, cy = x - sign * radius * math.sin(th), y + sign * radius * math.cos(th)
            for i in range(1, n + 1):
                t = th + angle * i / n
                out.append((cx + sign * radius * math.sin(t), cy - sign * radius * math.cos(t), t))
        x, y, th = out[-1]
    return np.array(out, dtype=np.float64)


def tour_length(path: tuple[dict, ...] | list[dict], robot: Robot) -> float:
    total = 0.0
    for piece in path:
        if "straight_m" in piece:
            total += piece["straight_m"]
        else:
            radius = piece["radius_m"] if piece["radius_m"] > 0 else robot.axle_m / 2
            total += abs(math.radians(piece["turn_deg"])) * radius
    return total


def tour_ticks(path: tuple[dict, ...] | list[dict], robot: Robot) -> int:
    """Ticks the scripted driver takes for the path (each piece a whole number of ticks)."""
    return sum(max(1, round(tour_length([p], robot) / (robot.speed_mps * DT_S))) for p in path)


def _footprint(robot: Robot) -> Polygon:
    hl, hw = robot.length_m / 2, robot.width_m / 2
    return box(robot.center_x_m - hl, -hw, robot.center_x_m + hl, hw)


def clearance_along(poses: np.ndarray, robot: Robot, obstacles: Any) -> float:
    """The smallest distance (m) from the robot's footprint at any of the poses (n, 3) to the obstacles."""
    foot = _footprint(robot)
    best = math.inf
    for x, y, th in poses:
        placed = affinity.translate(affinity.rotate(foot, th, origin=(0, 0), use_radians=True), x, y)
        best = min(best, placed.distance(obstacles))
    return best


def _keyhole(sign: int, r: float) -> list[dict]:
    """Turn round: 270° to one side (sign +1: left), 90° back; ends on the same line 2 r behind."""
    return [{"turn_deg": 270.0 * sign, "radius_m": r}, {"turn_deg": -90.0 * sign, "radius_m": r}]


def _visit(room: _Room, yc: float, robot: Robot, clearance: float, side_choice: float) -> list[tuple[list[dict], float]]:
    """Candidate visits, [(pieces, x_m where it ends)]: from (door_x - r, yc) heading east into the room and back
    to (door_x + r, yc) heading east; the deepest first (as deep as the turn-round allows), then shallower ones
    in quarter lengths and (Ackermann) the keyhole to the other side, then (Ackermann) driving in and backing out
    the same way to (door_x - r, yc), so furniture or a small room leaves another to try."""
    r = robot.turn_radius_m
    into = room.side                          # turning into a south room (side -1) is a right turn
    reach = math.hypot(robot.length_m / 2 + robot.center_x_m, robot.width_m / 2) + clearance
    back_extra = 2 * r if robot.kind == "ackermann" else 0.0
    # drive in as deep as the turn-round allows (it sweeps r further on for a keyhole)
    depth_in = abs(yc - room.y_far) - r - reach - WALL_THICKNESS_M / 2 - (r if robot.kind == "ackermann" else 0.0)
    deepest = math.floor(1000.0 * depth_in) / 1000.0
    shallowest = max(back_extra + 0.01, abs(yc - room.y_door) - r)
    signs = [0]
    if robot.kind == "ackermann":
        west_room = room.door_x - room.x0
        east_room = room.x1 - room.door_x
        toward_west = west_room > east_room if abs(west_room - east_room) > 0.2 else side_choice < 0.5
        # heading south (into = -1), a right turn (-) sweeps west; heading north a left turn (+) sweeps west
        sign = -1 if toward_west else 1
        if room.side > 0:
            sign = -sign
        signs = [sign, -sign]
    out = []
    for k in range(VISIT_DEPTHS):
        in_m = round(deepest - k * VISIT_DEPTH_STEP * robot.length_m, 3)
        if in_m <= shallowest:
            break
        for sign in signs:
            pieces = [{"turn_deg": 90.0 * into, "radius_m": r}, {"straight_m": in_m}]
            if robot.kind == "ackermann":
                pieces += _keyhole(sign, r) + [{"straight_m": round(in_m - back_extra, 3)}]
            else:
                pieces += [{"turn_deg": 180.0, "radius_m": 0.0}, {"straight_m": in_m}]
            pieces.append({"turn_deg": 90.0 * into, "radius_m": r})
            out.append((pieces, room.door_x + r))
    if robot.kind == "ackermann":
        # too tight for a keyhole: drive in and back out the same way (ends where it turned in)
        deepest = math.floor(1000.0 * (depth_in + r)) / 1000.0
        for k in range(VISIT_DEPTHS):
            in_m = round(deepest - k * VISIT_DEPTH_STEP * robot.length_m, 3)
            if in_m <= abs(yc - room.y_door) - r:
                break
            turn = {"turn_deg": 90.0 * into, "radius_m": r}
            out.append(([turn, {"straight_m": in_m}, {"straight_m": in_m, "reverse": True}, {**turn, "reverse": True}],
                        room.door_x - r))
    return out


def _return(pieces: list[dict], start: tuple[float, float, float], robot: Robot, clearance: float, fast: Any,
            step: float) -> list[dict]:
    """Turn round at the corridor's east end and drive back to the start's x, when that keeps the clearance
    (Ackermann: a keyhole to whichever side fits; differential: on the spot); [] when neither fits."""
    end = trace(pieces, start, robot, step)[-1]
    r = robot.turn_radius_m
    turns = [[{"turn_deg": 180.0, "radius_m": 0.0}]] if robot.kind == "differential" else \
        [_keyhole(1, r), _keyhole(-1, r)]
    foot = _footprint(robot).buffer(clearance)
    for turn in turns:
        back = round(float(end[0]) - start[0] - (2 * r if robot.kind == "ackermann" else 0.0), 3)
        if back <= 0.01:
            continue
        trial = turn + [{"straight_m": back}]
        poses = trace(trial, tuple(end), robot, step)
        if not any(fast.intersects(affinity.translate(affinity.rotate(foot, th, origin=(0, 0), use_radians=True), x, y))
                   for x, y, th in poses):
            return trial
    return []


def generate(seed: int, size_m: Any) -> GeneratedFloor:
    """The floor of (seed, size_m = [width_m, depth_m]); ScenarioError for a size or seed out of range."""
    seed = check_seed(seed)
    w, h = check_size(size_m)
    rng = stream_for(seed, f"floorgen:{w:g}x{h:g}")
    robot = make_robot(seed, (w, h))
    clearance = round(max(0.05, 0.5 * robot.width_m), 3)
    (yc0, yc1), rooms = _layout(rng, w, h, robot, clearance)
    yc = round((yc0 + yc1) / 2, 3)
    walls = _walls(w, h, rooms)
    furniture = [f for f in (_furniture(rng, room, robot) for room in rooms) if f is not None]
    obstacles = unary_union([LineString(seg).buffer(WALL_THICKNESS_M / 2, cap_style="square") for seg in walls] +
                            [Polygon(f) for f in furniture])
    fast = prep(obstacles)
    step = SAMPLE_PER_LENGTH * robot.length_m
    r = robot.turn_radius_m
    start = (round(r + robot.length_m + clearance + WALL_THICKNESS_M, 3), yc, 0.0)
    x_end = w - (r + robot.length_m + clearance + WALL_THICKNESS_M)
    pieces: list[dict] = []
    x_now = start[0]
    visited: list[str] = []
    for room in sorted(rooms, key=lambda rm: (rm.door_x, rm.side)):
        choice = float(rng.uniform())
        if room.door_x - r - x_now < 0.01 or room.door_x + r > x_end:
            continue
        foot = _footprint(robot).buffer(clearance)
        for k, visit in enumerate(_visit(room, yc, robot, clearance, choice)):
            trial = [{"straight_m": round(room.door_x - r - x_now, 3)}] + visit[0]
            # the other candidates pass closer to furniture and jambs: sampled four times finer
            poses = trace(trial, (x_now, yc, 0.0), robot, step if k == 0 else step / 4)
            if not any(fast.intersects(affinity.translate(affinity.rotate(foot, th, origin=(0, 0), use_radians=True), x, y))
                       for x, y, th in poses):
                break
        else:
            continue
        pieces += [p for p in trial if p.get("straight_m", 1.0) > 0]
        x_now = visit[1]
        visited.append(room.name)
    if x_end - x_now > 0.01:
        pieces.append({"straight_m": round(x_end - x_now, 3)})
    pieces += _return(pieces, start, robot, clearance, fast, step)
    poses = trace(pieces, start, robot, step)
    min_clear = clearance_along(poses, robot, obstacles)
    if min_clear < clearance - 1e-6:
        raise ScenarioError("floorgen", "size_m", f"the tour of seed {seed} on {w:g} x {h:g} m comes "
                            f"{min_clear:.3f} m from a wall (needs {clearance:g})", "try another seed")
    plan = _floorplan(seed, w, h, walls, rooms, (yc0, yc1))
    return GeneratedFloor(seed, (w, h), plan, tuple(furniture), robot, start, tuple(pieces),
                          round(tour_length(pieces, robot), 3), min_clear, clearance, tuple(visited))


def _floorplan(seed: int, w: float, h: float, walls, rooms: list[_Room], corridor: tuple[float, float]) -> Floorplan:
    regions, adjacency = [], []
    corridor_id = 1
    regions.append(Region(corridor_id, "corridor", "room", "-", _rect(0.0, corridor[0], w, corridor[1])))
    next_id = 2
    for room in rooms:
        ylo, yhi = sorted((room.y_door, room.y_far))
        a, b = room.door_x - room.door_w / 2, room.door_x + room.door_w / 2
        depth = WALL_THICKNESS_M + 0.04
        regions.append(Region(next_id, room.name, "room", "-", _rect(room.x0, ylo, room.x1, yhi)))
        regions.append(Region(next_id + 1, room.name.replace("room", "door"), "door", "open",
                              _rect(round(a, 3), room.y_door - depth / 2, round(b, 3), room.y_door + depth / 2)))
        adjacency += [(next_id, next_id + 1), (next_id + 1, corridor_id)]
        next_id += 2
    return Floorplan(f"floor_{w:g}x{h:g}_s{seed}", (w, h), tuple(walls), tuple(regions), tuple(adjacency))


# --- writing -------------------------------------------------------------------------------------------
def write_plan(floor: GeneratedFloor, path: Path) -> None:
    """Walls as LINEs on WALLS, furniture as closed LWPOLYLINEs on FURNITURE (docs/scenario-format.md)."""
    doc: ezdxf.document.Drawing = _new_doc()
    doc.layers.add(WALL_LAYER)
    doc.layers.add(FURNITURE_LAYER)
    msp = doc.modelspace()
    for a, b in floor.plan.walls:
        msp.add_line(a, b, dxfattribs={"layer": WALL_LAYER})
    for footprint in floor.furniture:
        msp.add_lwpolyline(footprint, close=True, dxfattribs={"layer": FURNITURE_LAYER})
    doc.saveas(path)


def scenario_text(floor: GeneratedFloor) -> str:
    """The scenario TOML of a floor: world, scripted tour, the thesis's localizer from an unknown start."""
    rb = floor.robot
    value = lambda v: ("true" if v else "false") if isinstance(v, bool) else repr(v)  # noqa: E731
    path = ",\n  ".join("{" + ", ".join(f"{k} = {value(v)}" for k, v in p.items()) + "}" for p in floor.path)
    if rb.kind == "ackermann":
        kinematics = (f"wheelbase_m = {rb.wheelbase_m!r}\ntrack_m = {round(0.8 * rb.width_m, 3)!r}\n"
                      "max_steer_deg = 35.0\nsteer_encoder_error_rel = 0.05\n")
    else:
        kinematics = f"axle_m = {rb.axle_m!r}\n"
    sensors = (f"ring = {rb.ring}\npreset = \"{rb.sensor}\"\nz_m = 0.05\nmax_range_m = {rb.max_range_m!r}\n" +
               ("min_range_m = 0.05\n" if rb.sensor == "laser" else ""))
    x, y, th = floor.start_pose
    return f"""# Generated by scenarios.floorgen (seed {floor.seed}, {floor.size_m[0]:g} x {floor.size_m[1]:g} m): a corridor,
# {len(floor.plan.regions) // 2} rooms with doors, {len(floor.furniture)} furniture boxes; the tour visits {len(floor.visited)} rooms
# ({floor.tour_length_m:g} m, at least {floor.min_clearance_m:.3f} m off walls and furniture). docs/generated-floors.md
[run]
name = "{floor.name}"
description = "generated floor {floor.size_m[0]:g} x {floor.size_m[1]:g} m, seed {floor.seed}: scripted tour, global localization"
seed = {floor.seed}
dt_s = {DT_S!r}
ticks = {floor.ticks}

[roles.world]
impl = "world.participant:World"

[roles.vital]
impl = "layers.scripted:ScriptedDriver"
speed_mps = {rb.speed_mps!r}
path = [
  {path},
]

[roles.localizer]
impl = "localizer.participant:Localizer"
init = "uniform"
wall_thickness_m = {WALL_THICKNESS_M!r}

[world]
plan = "plan.dxf"
wall_height_m = {WALL_HEIGHT_M!r}
wall_thickness_m = {WALL_THICKNESS_M!r}
furniture_height_m = {FURNITURE_HEIGHT_M!r}

[maps]
plan = "plan.dxf"
regions = "regions.dxf"
topology = "topology.txt"

[robot]
kind = "{rb.kind}"
length_m = {rb.length_m!r}
width_m = {rb.width_m!r}
height_m = 0.1
wheel_radius_m = {round(0.15 * rb.length_m, 3)!r}
{kinematics}max_speed_mps = {round(2 * rb.speed_mps, 3)!r}
start_pose = [{x!r}, {y!r}, {th!r}]
actuator_error_rel = 0.01
encoder_error_rel = 0.05

[sensors]
{sensors}"""


def write_floor(floor: GeneratedFloor, folder: Path) -> Path:
    """Write scenario.toml, plan.dxf, regions.dxf and topology.txt into folder; returns the scenario's path."""
    folder.mkdir(parents=True, exist_ok=True)
    write_plan(floor, folder / "plan.dxf")
    write_regions_dxf(floor.plan, folder / "regions.dxf")
    (folder / "topology.txt").write_text(topology_text(floor.plan), encoding="utf-8")
    path = folder / "scenario.toml"
    path.write_text(scenario_text(floor), encoding="utf-8")
    return path


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) not in (3, 4):
        print("usage: python -m scenarios.floorgen SEED WIDTH_M DEPTH_M [FOLDER]", file=sys.stderr)
        return 2
    try:
        floor = generate(int(argv[0]), [float(argv[1]), float(argv[2])])
    except (ScenarioError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    folder = Path(argv[3]) if len(argv) == 4 else Path("runs") / "floors" / floor.name
    print(write_floor(floor, folder))
    return 0


if __name__ == "__main__":
    sys.exit(main())

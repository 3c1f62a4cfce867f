"""The Trinity and PIPCA floor plans as data, and the writer of their plan/regions DXF and topology files.

Run `python -m world.floorplans` to regenerate `scenarios/trinity/` and `scenarios/pipca/` geometry
files (the generated files are committed; docs/scenario-format.md describes their conventions).
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import ezdxf

Point = tuple[float, float]
Segment = tuple[Point, Point]

WALL_LAYER = "WALLS"
FURNITURE_LAYER = "FURNITURE"
REGION_LAYER_PREFIX = "REGION_"
REGION_TYPES = ("room", "door", "light_furniture", "heavy_furniture")


@dataclass(frozen=True)
class Region:
    """A functional region: numeric id, name, type (REGION_TYPES), state ('open'/'closed' for doors, '-'),
    and its outline as a closed polygon (n, 2) in metres, counter-clockwise, first point not repeated."""

    id: int
    name: str
    type: str
    state: str
    polygon: tuple[Point, ...]


@dataclass(frozen=True)
class Floorplan:
    """A floor: its size in metres, wall centre lines, regions and the adjacent region id pairs."""

    name: str
    size_m: Point
    walls: tuple[Segment, ...]
    regions: tuple[Region, ...]
    adjacency: tuple[tuple[int, int], ...]


def _rect(x0: float, y0: float, x1: float, y1: float) -> tuple[Point, ...]:
    return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))


def _door_across_vertical(x: float, y0: float, y1: float, depth_m: float) -> tuple[Point, ...]:
    return _rect(x - depth_m / 2, y0, x + depth_m / 2, y1)


def _door_across_horizontal(y: float, x0: float, x1: float, depth_m: float) -> tuple[Point, ...]:
    return _rect(x0, y - depth_m / 2, x1, y + depth_m / 2)


def trinity() -> Floorplan:
    """The Trinity College Fire-Fighting Home Robot Contest arena: 2.48 x 2.48 m, four rooms, 46 cm
    corridors and doors.

    ```
     y=2.48 +-----------+----+--------------+
            |  room1    :    |    room2     |
            |  (NW)     d1   |    (NE)      |
     y=1.46 +-----------+    +-d2-----------+ y=1.72
            | corridor_w       corridor_e   |
     y=1.00 +--d4---+---+    +-----+--------+ y=1.26
            |  room4    |    |     |  room3 |
            |  (SW)     |    |     d3 (SE)  |
        y=0 +-----------+----+-----+--------+
           x=0        0.92  1.38  1.84    2.48      (corridor_c: 0.92 <= x <= 1.38)
    ```
    """
    s = 2.48
    walls = (
        ((0.0, 0.0), (s, 0.0)), ((s, 0.0), (s, s)), ((s, s), (0.0, s)), ((0.0, s), (0.0, 0.0)),
        # room1 (NW): south wall, east wall with door 1 at 1.90 <= y <= 2.36
        ((0.0, 1.46), (0.92, 1.46)), ((0.92, 1.46), (0.92, 1.90)), ((0.92, 2.36), (0.92, s)),
        # room4 (SW): north wall with door 4 at 0.40 <= x <= 0.86, east wall
        ((0.0, 1.00), (0.40, 1.00)), ((0.86, 1.00), (0.92, 1.00)), ((0.92, 0.0), (0.92, 1.00)),
        # room2 (NE): west wall, south wall with door 2 at 1.50 <= x <= 1.96
        ((1.38, 1.72), (1.38, s)), ((1.38, 1.72), (1.50, 1.72)), ((1.96, 1.72), (s, 1.72)),
        # room3 (SE): north wall, west wall with door 3 at 0.30 <= y <= 0.76
        ((1.84, 1.26), (s, 1.26)), ((1.84, 0.0), (1.84, 0.30)), ((1.84, 0.76), (1.84, 1.26)),
    )
    depth = 0.06
    regions = (
        Region(1, "room1", "room", "-", _rect(0.0, 1.46, 0.92, s)),
        Region(2, "room2", "room", "-", _rect(1.38, 1.72, s, s)),
        Region(3, "room3", "room", "-", _rect(1.84, 0.0, s, 1.26)),
        Region(4, "room4", "room", "-", _rect(0.0, 0.0, 0.92, 1.00)),
        Region(5, "corridor_w", "room", "-", _rect(0.0, 1.00, 0.92, 1.46)),
        Region(6, "corridor_c", "room", "-", _rect(0.92, 0.0, 1.38, s)),
        Region(7, "corridor_e", "room", "-",
               ((1.38, 0.0), (1.84, 0.0), (1.84, 1.26), (s, 1.26), (s, 1.72), (1.38, 1.72))),
        Region(8, "door1", "door", "open", _door_across_vertical(0.92, 1.90, 2.36, depth)),
        Region(9, "door2", "door", "open", _door_across_horizontal(1.72, 1.50, 1.96, depth)),
        Region(10, "door3", "door", "open", _door_across_vertical(1.84, 0.30, 0.76, depth)),
        Region(11, "door4", "door", "open", _door_across_horizontal(1.00, 0.40, 0.86, depth)),
    )
    adjacency = ((1, 8), (8, 6), (2, 9), (9, 7), (3, 10), (10, 7), (4, 11), (11, 5), (5, 6), (6, 7))
    return Floorplan("trinity", (s, s), walls, regions, adjacency)


def trinity_dynamic_walls(level: int) -> tuple[Segment, ...]:
    """The world's walls for the dynamic levels (thesis Fig. 7.7): level 1 removes two walls (room1's
    south wall and room3's north wall); level 2 also puts two walls elsewhere (in room2 and room4,
    clear of the scripted tour)."""
    removed = {((0.0, 1.46), (0.92, 1.46)), ((1.84, 1.26), (2.48, 1.26))}
    walls = tuple(w for w in trinity().walls if w not in removed)
    if level >= 2:
        walls += (((2.30, 2.48), (2.30, 2.10)), ((0.15, 0.0), (0.15, 0.60)))
    return walls


def pipca() -> Floorplan:
    """The PIPCA floor at Unisinos: 50 x 17 m, a 2 m corridor along x (7.5 <= y <= 9.5), six rooms to
    the south and eight to the north, each with a 0.9 m door onto the corridor."""
    w, h = 50.0, 17.0
    yc0, yc1 = 7.5, 9.5
    south = (0.0, 8.0, 16.0, 25.0, 34.0, 42.0, 50.0)
    north = tuple(6.25 * i for i in range(9))
    door_w, depth = 0.9, 0.2
    walls: list[Segment] = [((0.0, 0.0), (w, 0.0)), ((w, 0.0), (w, h)), ((w, h), (0.0, h)), ((0.0, h), (0.0, 0.0))]
    regions: list[Region] = []
    adjacency: list[tuple[int, int]] = []
    corridor_cuts = (0.0, 16.0, 34.0, 50.0)
    corridor_ids = {i: 100 + i for i in range(3)}

    def corridor_of(x: float) -> int:
        for i in range(3):
            if corridor_cuts[i] <= x < corridor_cuts[i + 1]:
                return corridor_ids[i]
        return corridor_ids[2]

    rid = 1
    for side, xs, y_wall, y_far in (("s", south, yc0, 0.0), ("n", north, yc1, h)):
        for k in range(len(xs) - 1):
            x0, x1 = xs[k], xs[k + 1]
            if k > 0:
                walls.append(((x0, y_wall), (x0, y_far)))
            mid = (x0 + x1) / 2
            walls.append(((x0, y_wall), (mid - door_w / 2, y_wall)))
            walls.append(((mid + door_w / 2, y_wall), (x1, y_wall)))
            ylo, yhi = (y_far, y_wall) if side == "s" else (y_wall, y_far)
            room_id, door_id = rid, rid + 1
            rid += 2
            regions.append(Region(room_id, f"room_{side}{k + 1}", "room", "-", _rect(x0, ylo, x1, yhi)))
            regions.append(Region(door_id, f"door_{side}{k + 1}", "door", "open",
                                  _door_across_horizontal(y_wall, mid - door_w / 2, mid + door_w / 2, depth)))
            adjacency += [(room_id, door_id), (door_id, corridor_of(mid))]
    for i in range(3):
        regions.append(Region(corridor_ids[i], f"corridor_{i + 1}", "room", "-",
                              _rect(corridor_cuts[i], yc0, corridor_cuts[i + 1], yc1)))
    adjacency += [(100, 101), (101, 102)]
    return Floorplan("pipca", (w, h), tuple(walls), tuple(regions), tuple(adjacency))


def _new_doc() -> ezdxf.document.Drawing:
    # no timestamps or GUIDs in the files (the CLASSES section's order still follows PYTHONHASHSEED)
    ezdxf.options.write_fixed_meta_data_for_testing = True
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = 6  # metres
    doc.header["$MEASUREMENT"] = 1
    return doc


def write_plan_dxf(walls: tuple[Segment, ...], path: Path) -> None:
    """Walls as LINE entities on layer WALLS, in metres."""
    doc = _new_doc()
    doc.layers.add(WALL_LAYER)
    doc.layers.add(FURNITURE_LAYER)
    msp = doc.modelspace()
    for a, b in walls:
        msp.add_line(a, b, dxfattribs={"layer": WALL_LAYER})
    doc.saveas(path)


def write_regions_dxf(plan: Floorplan, path: Path) -> None:
    """One closed LWPOLYLINE per region on layer REGION_<id>, with a TEXT holding the id inside it."""
    doc = _new_doc()
    msp = doc.modelspace()
    for region in plan.regions:
        layer = f"{REGION_LAYER_PREFIX}{region.id}"
        doc.layers.add(layer)
        msp.add_lwpolyline(region.polygon, close=True, dxfattribs={"layer": layer})
        inside = _inside_point(region.polygon)
        msp.add_text(str(region.id), dxfattribs={"layer": layer, "height": max(plan.size_m) / 80, "insert": inside})
    doc.saveas(path)


def _inside_point(polygon: tuple[Point, ...]) -> Point:
    from shapely.geometry import Polygon
    p = Polygon(polygon).representative_point()
    return (round(p.x, 6), round(p.y, 6))


def topology_text(plan: Floorplan) -> str:
    """The topology file: one `region` line per region, then the adjacency matrix (docs/scenario-format.md)."""
    ids = [r.id for r in plan.regions]
    pairs = {(a, b) for a, b in plan.adjacency} | {(b, a) for a, b in plan.adjacency}
    lines = [f"# simrob topology 1: {plan.name}",
             "# region <id> <type: room|door|light_furniture|heavy_furniture> <state: open|closed|-> <name>"]
    lines += [f"region {r.id} {r.type} {r.state} {r.name}" for r in plan.regions]
    lines.append("adjacency")
    lines.append("# columns: " + " ".join(str(i) for i in ids))
    for a in ids:
        lines.append(" ".join("1" if (a, b) in pairs else "0" for b in ids))
    return "\n".join(lines) + "\n"


def write_all(root: Path) -> list[Path]:
    """Write every generated geometry file under `root` (the scenarios folder); returns the paths."""
    written = []
    for plan in (trinity(), pipca()):
        folder = root / plan.name
        folder.mkdir(parents=True, exist_ok=True)
        write_plan_dxf(plan.walls, folder / "plan.dxf")
        write_regions_dxf(plan, folder / "regions.dxf")
        (folder / "topology.txt").write_text(topology_text(plan), encoding="utf-8")
        written += [folder / "plan.dxf", folder / "regions.dxf", folder / "topology.txt"]
    for level in (1, 2):
        path = root / "trinity" / f"world_dynamic{level}.dxf"
        write_plan_dxf(trinity_dynamic_walls(level), path)
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    root = Path(argv[0]) if argv else Path(__file__).resolve().parent.parent / "scenarios"
    for path in write_all(root):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

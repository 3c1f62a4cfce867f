"""How well MMAA (layers/mmaa.py) puts what the map lacks into it (ours; the thesis's §6.2.5.2, Tab. 7.10).

`simrob experiment map-update [--seeds N] [--jobs N] [--particles N] [--ticks N] [--json] [--png PATH]`:
the five-role stack of scenarios/trinity from the known start, in three worlds: trinity_furniture (a
table, a cabinet, a sofa and a desk the map lacks; the goals FURNITURE_GOALS take the robot past each),
trinity_dynamic1 (two mapped walls absent from the world, room1's south wall among them; the goals
REMOVED_WALL_GOALS take the robot along under it) and trinity_movers (seven people walking; trinity's
five goals). Measured from the run's recording against the world's truth: per piece of furniture the
inserted polygon nearest to it, the Hausdorff distance of its outline to the true one (`hausdorff_m`),
their area overlap (intersection over union, `iou`), the farthest of its vertices from the true
outline (`distance_m`) and the share of the polygon's area on the object; the polygons near no object
(`stray`); per mapped wall the world lacks, how much of its length the map still holds at the end
(`removed_walls`: the removal path of MMAA); and whether any polygon ever inserted covered a place a
mover stood (the movers must stay out of the map).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import tomllib
from pathlib import Path

import numpy as np
import shapely
from shapely.affinity import rotate, translate
from shapely.geometry import LineString, Point, Polygon, box
from shapely.ops import unary_union

from bus.codec import Envelope
from bus.inproc import run_scenario
from layers.mmaa import PREFIX
from maps.polygon_map import Wall
from maps.scenario import load_maps
from recorder.reader import RunReader
from recorder.writer import RunWriter
from scenarios.experiments.navigation import NAV
from scenarios.experiments.navigation_global import copy_arena
from scenarios.experiments.pool import run_pool
from scenarios.loader import load_scenario

SCENARIOS = NAV.parents[1]
#: Goals 12-15 cm off a face of each piece of furniture of trinity_furniture: the cabinet (room4), the
#: table (room1), the sofa (room2), the desk (room3), then the corridor.
FURNITURE_GOALS = [(0.70, 0.28), (0.42, 1.70), (2.15, 1.90), (2.08, 1.02), (1.15, 1.24)]
#: Along corridor_w under room1's south wall (wall_4, y = 1.46), back, then along corridor_e over room3's
#: north wall (wall_13, y = 1.26): the two walls trinity_dynamic1's world lacks.
REMOVED_WALL_GOALS = [(0.40, 1.22), (1.15, 1.24), (2.30, 1.45)]
#: A mapped wall whose centre line runs farther than this from every wall of the world is absent from it.
ABSENT_M = 0.015
#: An inserted polygon farther than this from every object is stray (not the object's, a wall's shadow or noise).
NEAR_M = 0.10


def true_outline(spec: dict) -> Polygon:
    """A `[[world.objects]]` table (box, cylinder or polygon) -> its outline in the world frame."""
    x, y, theta = (float(v) for v in spec["pose"])
    if spec["shape"] == "box":
        length, width = float(spec["size_m"][0]), float(spec["size_m"][1])
        shape = box(-length / 2, -width / 2, length / 2, width / 2)
    elif spec["shape"] == "cylinder":
        shape = Point(0.0, 0.0).buffer(float(spec["radius_m"]), quad_segs=16)
    else:
        shape = Polygon(spec["points"])
    return translate(rotate(shape, theta, origin=(0.0, 0.0), use_radians=True), x, y)


def world_block(job: dict) -> str:
    """The [world] section of the run: job["world_toml"] when given, else that of the shipped scenario
    job["world"] (file names local to the arena)."""
    if "world_toml" in job:
        return job["world_toml"]
    world = (SCENARIOS / job["world"] / "scenario.toml").read_text()
    return world[world.index("[world]"):world.index("[maps]")].replace('"../trinity/', '"')


def scenario_text(job: dict) -> str:
    """trinity from the known start in the world of the job (world_block), its goals job["goals"]."""
    text = NAV.read_text().replace('particles = 500\ninit = "uniform"', f'particles = {job["particles"]}\ninit = "known"')
    block = world_block(job)
    text = text.replace(text[text.index("[world]"):text.index("[maps]")], block)
    start = text.index("goals = [")
    goals = ", ".join(f"[{x}, {y}]" for x, y in job["goals"])
    text = text[:start] + f"goals = [{goals}]" + text[text.index("\n", start):]
    return text.replace("ticks = 6000", f"ticks = {job['ticks']}").replace("seed = 1\n", f"seed = {job['seed']}\n")


def recorded_changes(run_dir: Path) -> dict:
    """From a recording: {inserted: {id: Polygon} as last in the map, ever: [Polygon] every version of every
    inserted polygon, ops: the last map update's ops, movers: {name: [(x, y), ...]} where each mover stood,
    goals_reached, collisions}."""
    inserted: dict[str, Polygon] = {}
    ops: list[dict] = []
    ever: list[Polygon] = []
    movers: dict[str, list[tuple[float, float]]] = {}
    reached = collisions = 0
    state = None
    for record in RunReader(run_dir, quiet=True).ticks():
        writes = {key: Envelope.decode(data).v for key, data in record.writes}
        update = writes.get("functional/map_updates")
        if update is not None:
            ops = list(update["ops"])
            inserted = {op["id"]: Polygon(np.asarray(op["points_m"]).reshape(-1, 2)) for op in update["ops"]
                        if op["op"] == "add" and str(op["id"]).startswith(PREFIX)}
            ever.extend(inserted.values())
        truth = writes.get("world/truth")
        if truth is not None:
            for name, pose in truth["obstacles"].items():
                movers.setdefault(name, []).append((float(pose[0]), float(pose[1])))
        if "world/collisions" in writes:
            collisions = int(writes["world/collisions"]["count"])
        new = writes.get("functional/state")
        if new is not None:
            if new["reason"] == "goal_reached" and (state is None or state["reason"] != "goal_reached"):
                reached += 1
            state = new
    return {"inserted": inserted, "ever": ever, "ops": ops, "movers": movers, "goals_reached": reached,
            "collisions": collisions}


def _line(wall: Wall) -> LineString:
    points = wall.points_m.tolist()
    return LineString(points + ([points[0]] if wall.closed else []))


def removed_walls(map_walls: tuple[Wall, ...], world_walls: tuple[Wall, ...], ops: list[dict]) -> list[dict]:
    """Per mapped wall the world lacks (its centre line farther than ABSENT_M from every world wall over
    most of its length): {id, length_m, held_m: how much of that centre line the map with `ops` applied
    still holds (the wall itself, or its cut-back runs `<id>~<j>`)}."""
    world = unary_union([_line(w) for w in world_walls]).buffer(ABSENT_M)
    out = []
    for wall in map_walls:
        line = _line(wall)
        if line.difference(world).length < 0.5 * line.length:
            continue
        held = 0.0
        if any(op["op"] == "remove" and op["id"] == wall.id for op in ops):
            pieces = [Polygon(np.asarray(op["points_m"]).reshape(-1, 2)) if op.get("closed")
                      else LineString(np.asarray(op["points_m"]).reshape(-1, 2)) for op in ops
                      if op["op"] == "add" and str(op["id"]).startswith(f"{wall.id}~")]
            if pieces:
                held = line.intersection(unary_union(pieces).buffer(0.002)).length
        else:
            held = line.length
        out.append({"id": wall.id, "length_m": float(line.length), "held_m": float(held)})
    return out


def measure(changes: dict, objects: list[dict], mover_specs: list[dict]) -> dict:
    """Per object the nearest inserted polygon and its distance to the true outline; stray polygons; the
    movers' places any inserted polygon covered."""
    outlines = {o["name"]: true_outline(o) for o in objects}
    per_object = []
    for name, truth in outlines.items():
        near = [(pid, poly) for pid, poly in changes["inserted"].items() if poly.distance(truth) <= NEAR_M]
        if not near:
            per_object.append({"name": name, "inserted": None})
            continue
        pid, poly = min(near, key=lambda item: item[1].distance(truth))
        distance = max(truth.exterior.distance(Point(p)) for p in poly.exterior.coords)
        per_object.append({"name": name, "inserted": pid, "distance_m": float(distance),
                           "hausdorff_m": float(shapely.hausdorff_distance(poly.exterior, truth.exterior, densify=0.05)),
                           "iou": float(poly.intersection(truth).area / poly.union(truth).area),
                           "on_object": float(poly.intersection(truth).area / poly.area)})
    stray = [pid for pid, poly in changes["inserted"].items()
             if all(poly.distance(t) > NEAR_M for t in outlines.values())]
    radius = {m["name"]: float(m["radius_m"]) for m in mover_specs}
    covered = {}
    for name, track in changes["movers"].items():
        if name not in radius or len(track) < 2:
            continue
        swept = LineString(track).buffer(radius[name])
        hits = sum(poly.intersects(swept) for poly in changes["ever"])
        if hits:
            covered[name] = hits
    return {"objects": per_object, "stray": stray, "movers_inserted": covered,
            "polygons": len(changes["inserted"])}


def run_job(job: dict) -> dict:
    """One recorded run of job {world, world_toml?, goals, seed, ticks, particles}; the measures of `measure`."""
    world = tomllib.loads(world_block(job))["world"]
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        copy_arena(folder)
        path = folder / "scenario.toml"
        path.write_text(scenario_text(job))
        scenario = load_scenario(path)
        writer = RunWriter(folder / "run.mcap", scenario, "map-update", list(scenario.role_names))
        run_scenario(scenario, sinks=[writer], run_id="map-update")
        changes = recorded_changes(folder)
        world_walls = load_maps(scenario, {"plan": world["plan"]}).plan.walls
        walls = removed_walls(load_maps(scenario).plan.walls, world_walls, changes["ops"])
    out = measure(changes, world.get("objects", []), world.get("movers", []))
    return {"job": job, "goals_reached": changes["goals_reached"], "collisions": changes["collisions"],
            "removed_walls": walls, **out}


def report(results: list[dict]) -> list[str]:
    lines = []
    for r in results:
        job = r["job"]
        lines.append(f"{job['world']} seed {job['seed']}: goals reached {r['goals_reached']} of {len(job['goals'])}, "
                     f"collisions {r['collisions']}, polygons in the map {r['polygons']} (stray {len(r['stray'])})"
                     f", movers ever inserted: {r['movers_inserted'] or 'none'}")
        for o in r["objects"]:
            if o["inserted"] is None:
                lines.append(f"  {o['name']:<14} not inserted")
            else:
                lines.append(f"  {o['name']:<14} {o['inserted']}: Hausdorff {100 * o['hausdorff_m']:.1f} cm, "
                             f"IoU {100 * o['iou']:.0f} %, farthest vertex {100 * o['distance_m']:.1f} cm from the "
                             f"true outline, {100 * o['on_object']:.0f} % of its area on the object")
        for w in r["removed_walls"]:
            lines.append(f"  {w['id']:<14} absent from the world ({100 * w['length_m']:.0f} cm): the map still holds "
                         f"{100 * w['held_m']:.0f} cm ({100 * w['held_m'] / w['length_m']:.0f} %)")
    return lines


def jobs(args) -> list[dict]:
    trinity = [tuple(g) for g in tomllib.loads(NAV.read_text())["roles"]["functional"]["goals"]]
    worlds = [("trinity_furniture", FURNITURE_GOALS), ("trinity_dynamic1", REMOVED_WALL_GOALS),
              ("trinity_movers", trinity)]
    return [{"world": w, "goals": [list(g) for g in goals], "seed": s, "ticks": args.ticks,
             "particles": args.particles} for w, goals in worlds for s in range(1, args.seeds + 1)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="simrob experiment", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("name", choices=("map-update",))
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--particles", type=int, default=500)
    parser.add_argument("--ticks", type=int, default=6000)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--png", type=Path, default=None, help="write the experiment's figure (PNG) here")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.jobs < 1 or args.ticks < 1:
        parser.error("--seeds, --jobs and --ticks must be at least 1")
    work = jobs(args)
    results = run_pool(run_job, work, args.jobs)
    print(json.dumps(results) if args.json else "\n".join(report(results)))
    if args.png is not None:
        from scenarios.experiments.figures import write
        write(args.name, results, args.png)
    ok = all(not r["movers_inserted"] and r["collisions"] == 0 for r in results)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

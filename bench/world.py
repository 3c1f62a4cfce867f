"""Range-sensor ray casting on the Trinity and PIPCA meshes: rays/s of the world's batched caster
(one Embree call per batch through trimesh/embreex, plus the exact float64 re-computation of the
distances) against trimesh's pure-Python `ray_triangle` caster on the same rays, as a ratio.

`simrob bench world [--json] [--rays N]`; pinned to one core unless --all-cores. With --json the last
line is one JSON object.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import math
import os
import time

import numpy as np
import shapely
from trimesh.ray.ray_triangle import ray_triangle_id

from bus.r250 import R250
from scenarios.loader import load_scenario
from scenarios.robot import robot_config
from world.config import parse_world
from world.participant import build_environment

WORLDS = ("trinity", "pipca")
BATCHES = (16, 160, 1_600, 16_000)      # rays per call: one robot's sonars, ten robots, ... (how the cost grows)


def _rays(scenario_name: str, n: int, rng: R250):
    """n horizontal rays from random points of the floor at the sensors' height, random headings."""
    scenario = load_scenario(scenario_name)
    robot = robot_config(scenario)
    env, _ = build_environment(parse_world(str(scenario.path), scenario.section("world"), scenario.directory), robot)
    lo, hi = env.mesh().bounds
    u = rng.uniform_array(3 * n).reshape(n, 3)
    z = robot.sensors[0].z_m if robot.sensors else 0.5 * robot.height_m
    origins = np.column_stack([lo[0] + u[:, 0] * (hi[0] - lo[0]), lo[1] + u[:, 1] * (hi[1] - lo[1]), np.full(n, z)])
    angle = 2 * math.pi * u[:, 2]
    directions = np.column_stack([np.cos(angle), np.sin(angle), np.zeros(n)])
    return env, origins, directions


class _BroadPhase:
    """The rtree interface trimesh's ray_triangle uses (`bounds`, `intersection(box)`), on a shapely
    STRtree of the triangles' xy boxes (a superset of the 3D box overlaps), as rtree is not installed."""

    def __init__(self, triangles: np.ndarray):
        lo, hi = triangles.min(axis=1), triangles.max(axis=1)
        self.bounds = np.concatenate([lo.min(axis=0), hi.max(axis=0)])
        self.tree = shapely.STRtree(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]))

    def intersection(self, bounds) -> np.ndarray:
        return self.tree.query(shapely.box(bounds[0], bounds[1], bounds[3], bounds[4]))


def _pure_python(triangles: np.ndarray, tree: _BroadPhase, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """First-hit distances (n,) of trimesh's ray_triangle (inf = miss)."""
    _, index_ray, locations = ray_triangle_id(triangles, o, d, tree=tree, multiple_hits=False)
    dist = np.full(o.shape[0], np.inf)
    dist[index_ray] = np.sqrt(((locations - o[index_ray]) ** 2).sum(axis=1))
    return dist


def _best_seconds(run, min_s: float = 0.3) -> float:
    best, spent, calls = math.inf, 0.0, 0
    while calls < 3 or spent < min_s:
        t0 = time.perf_counter()
        run()
        dt = time.perf_counter() - t0
        best, spent, calls = min(best, dt), spent + dt, calls + 1
    return best


def measure(name: str, n_rays: int, n_baseline: int) -> dict:
    env, origins, directions = _rays(name, n_rays, R250(2002))
    env.cast(origins[:10], directions[:10])                 # builds the Embree scene
    batched_s = _best_seconds(lambda: env.cast(origins, directions))
    by_batch = {str(n): n / _best_seconds(lambda n=n: env.cast(origins[:n], directions[:n]), min_s=0.1)
                for n in BATCHES if n < n_rays}
    by_batch[str(n_rays)] = n_rays / batched_s
    embree_s = _best_seconds(lambda: env._caster.intersects_first(origins, directions))
    triangles = env.mesh().triangles
    tree = _BroadPhase(triangles)
    o, d = origins[:n_baseline], directions[:n_baseline]
    t0 = time.perf_counter()
    dist = _pure_python(triangles, tree, o, d)
    baseline_s = time.perf_counter() - t0
    ours, _ = env.cast(o, d)
    hit = np.isfinite(dist)
    agree = bool(np.array_equal(hit, np.isfinite(ours)))
    max_diff = float(np.max(np.abs(dist[hit] - ours[hit]))) if agree and hit.any() else math.nan
    return {"world": name, "triangles": env.triangle_count, "rays": n_rays,
            "batched_rays_per_s": n_rays / batched_s, "embree_only_rays_per_s": n_rays / embree_s,
            "baseline_rays": n_baseline, "baseline_rays_per_s": n_baseline / baseline_s,
            "ratio": (n_rays / batched_s) / (n_baseline / baseline_s), "batched_rays_per_s_by_batch": by_batch,
            "same_hits_as_baseline": agree, "max_distance_difference_m": max_diff}


def step_rate(name: str, steps: int) -> dict:
    """World participant steps per second on a scenario's world (its sonars; one `drive` command held: the
    robot circles at 5 cm/s without touching anything), beside one Embree cast of the same rays per step
    (what a step cannot go below)."""
    from bus.assembly import make_participant
    from bus.participant import Entry, Snapshot
    from scenarios.loader import load_scenario
    scenario = load_scenario(name)
    participant, ctx = make_participant(scenario, scenario.role("world"))
    participant.setup(ctx)
    command = {"op": "drive", "speed_mps": 0.05, "steer_rad": -0.3}   # a 19 cm circle clear of the walls
    entries = {key: Entry(command, 0, 1) for key in participant.reads if key.endswith("/command")}

    def run() -> None:
        for tick in range(steps):
            participant.step(tick, Snapshot("world", tick, frozenset(participant.reads), entries, ()))
    step_s = _best_seconds(run, min_s=0.5) / steps
    env, origins, directions = _rays(name, getattr(participant, "ray_count", 80), R250(2002))
    env.cast(origins, directions)
    cast_s = _best_seconds(lambda: env.cast(origins, directions))
    return {"world": name, "steps_per_s": 1.0 / step_s, "rays_per_step": origins.shape[0],
            "cast_only_per_s": 1.0 / cast_s, "step_over_cast": cast_s / step_s}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="simrob bench world", description=__doc__)
    parser.add_argument("--json", action="store_true", help="print the numbers as one JSON object on the last line")
    parser.add_argument("--rays", type=int, default=40_000, help="rays per batch (default 40000)")
    parser.add_argument("--baseline-rays", type=int, default=2_000, help="rays for the pure-Python caster")
    parser.add_argument("--png", type=Path, default=None, help="also draw the numbers as a PNG figure here")
    parser.add_argument("--all-cores", action="store_true", help="do not pin the process to one core")
    parser.add_argument("--steps", type=int, default=200, help="world steps per timing of the step rate")
    args = parser.parse_args(argv)
    if not args.all_cores and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    results = [measure(name, args.rays, args.baseline_rays) for name in WORLDS]
    for r in results:
        print(f"{r['world']:>8}: {r['triangles']} triangles, batched {r['batched_rays_per_s'] / 1e6:.2f} M rays/s "
              f"(Embree alone {r['embree_only_rays_per_s'] / 1e6:.2f} M), pure-Python ray_triangle "
              f"{r['baseline_rays_per_s'] / 1e3:.1f} k rays/s: x{r['ratio']:.0f}; same hits: {r['same_hits_as_baseline']}, "
              f"max distance difference {r['max_distance_difference_m']:.1e} m")
    steps = [step_rate(name, args.steps) for name in ("trinity",)]
    for r in steps:
        print(f"{r['world']:>8}: {r['steps_per_s']:.0f} world steps/s; one cast of its {r['rays_per_step']} rays "
              f"alone {r['cast_only_per_s']:.0f}/s (step/cast {r['step_over_cast']:.2f}x)")
    report = {"bench": "world", "one_core": not args.all_cores, "results": results, "steps": steps}
    if args.png is not None:
        from bench.figures import write
        write("world", report, args.png)
    if args.json:
        print(json.dumps(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

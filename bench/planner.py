"""Path planning speed on the Trinity grid (124 x 124 at 2 cm) and the PIPCA grid (2,500 x 850 at 2 cm):
the longest shortest path and random start/goal pairs, A* with and without the topological pre-plan,
against a plain heapq Dijkstra on the same grid in the same run (ratios and absolute times).

`simrob bench planner [--json] [--pairs N] [--pipca-cell-m C] [--floors trinity pipca]`. The longest
path is found by two Dijkstra sweeps (from the start pose to the farthest cell, from there to the
farthest again). Times are the best of three calls, wall and CPU time of this process (on a shared
machine the CPU time is the closer measure of one core); the ratios are of CPU times.
"""
from __future__ import annotations

import argparse
import heapq
import json
import time
from dataclasses import replace

import numpy as np

from bus.r250 import R250
from layers.deliberative import build_planner
from layers.planner import DIAGONAL_COST, STRAIGHT_COST, Planner, PlannerConfig, astar
from scenarios.loader import load_scenario

FLOORS = ("trinity", "pipca")


def dijkstra_reference(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> tuple[int | None, int]:
    """Plain heapq Dijkstra, 8-connected, costs 5 straight / 7 diagonal (as layers.planner.astar, which
    also lets a diagonal step pass between two blocked cells); returns (cost or None, cells popped)."""
    nx, ny = blocked.shape
    free = np.logical_not(blocked).ravel().tolist()
    steps = [(dx, dy, STRAIGHT_COST if dx == 0 or dy == 0 else DIAGONAL_COST)
             for dx in (-1, 0, 1) for dy in (-1, 0, 1) if dx or dy]
    best = {start[0] * ny + start[1]: 0}
    target = goal[0] * ny + goal[1]
    heap = [(0, start[0] * ny + start[1])]
    done = bytearray(nx * ny)
    popped = 0
    while heap:
        cost, index = heapq.heappop(heap)
        if done[index]:
            continue
        done[index] = 1
        popped += 1
        if index == target:
            return cost, popped
        ix, iy = divmod(index, ny)
        for dx, dy, step in steps:
            jx, jy = ix + dx, iy + dy
            if 0 <= jx < nx and 0 <= jy < ny:
                other = jx * ny + jy
                if free[other] and not done[other] and cost + step < best.get(other, 1 << 62):
                    best[other] = cost + step
                    heapq.heappush(heap, (cost + step, other))
    return None, popped


def farthest(blocked: np.ndarray, start: tuple[int, int]) -> tuple[int, int]:
    """The reachable cell farthest from start (ties: the smallest flat index)."""
    import tcod.path
    graph = tcod.path.SimpleGraph(cost=np.logical_not(blocked).astype(np.int8), cardinal=STRAIGHT_COST,
                                  diagonal=DIAGONAL_COST)
    finder = tcod.path.Pathfinder(graph)
    finder.add_root(start)
    finder.resolve()
    d = finder.distance.astype(np.int64)
    d[d == np.iinfo(np.intc).max] = -1
    flat = int(np.argmax(d))
    return divmod(flat, blocked.shape[1])


def _best_s(run, repeats: int = 3) -> tuple[float, float]:
    """The shortest wall and the shortest CPU time (s) of `repeats` calls: on a shared machine the CPU
    time of this process is the closer measure of one core's speed."""
    wall = cpu = float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        run()
        wall, cpu = min(wall, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
    return wall, cpu


def _pair(planner: Planner, start: tuple[int, int], goal: tuple[int, int], reference: bool) -> dict:
    grid = planner.grid
    start_m, goal_m = grid.centre_of([start])[0], grid.centre_of([goal])[0]
    row = {"start_m": start_m.round(3).tolist(), "goal_m": goal_m.round(3).tolist()}
    for name, preplan in (("astar", False), ("preplan", True)):
        p = Planner(grid, replace(planner.config, preplan=preplan), planner.raster, planner.graph)
        plan = p.plan(start_m, goal_m)
        wall, cpu = _best_s(lambda: p.plan(start_m, goal_m))
        row[f"{name}_ms"], row[f"{name}_cpu_ms"] = 1000 * wall, 1000 * cpu
        row[f"{name}_expanded"] = plan.expanded_cells
        row[f"{name}_length_m"] = plan.length_m
        row[f"{name}_status"] = plan.status
    search = astar(grid.occupied, start, goal)
    row["astar_cost"] = search.cost
    if reference:
        t0, c0 = time.perf_counter(), time.process_time()
        cost, popped = dijkstra_reference(grid.occupied, start, goal)
        row["dijkstra_ms"] = 1000 * (time.perf_counter() - t0)
        row["dijkstra_cpu_ms"] = 1000 * (time.process_time() - c0)
        row["dijkstra_popped"] = popped
        row["same_cost"] = cost == search.cost
        row["dijkstra_over_astar"] = row["dijkstra_cpu_ms"] / row["astar_cpu_ms"]        # ratios of CPU times
        row["dijkstra_over_preplan"] = row["dijkstra_cpu_ms"] / row["preplan_cpu_ms"]
    return row


def measure_floor(name: str, cell_m: float, pairs: int, reference_pairs: int) -> dict:
    scenario = load_scenario(name)
    planner, _ = build_planner(scenario, PlannerConfig(cell_m=cell_m))
    grid = planner.grid
    start_xy = scenario.section("planning").get("start_pose", scenario.section("robot")["start_pose"])[:2]
    first = grid.cell_of(start_xy)
    a = farthest(grid.occupied, first)
    b = farthest(grid.occupied, a)
    longest = _pair(planner, a, b, reference=True)
    free = np.argwhere(~grid.occupied)
    rng = R250(11)
    picks = np.minimum((np.asarray(rng.uniform_array(2 * pairs)) * free.shape[0]).astype(np.int64), free.shape[0] - 1)
    rows = [_pair(planner, tuple(free[picks[2 * i]]), tuple(free[picks[2 * i + 1]]), reference=i < reference_pairs)
            for i in range(pairs)]
    return {"floor": name, "cell_m": cell_m, "shape": list(grid.shape), "free_cells": int(free.shape[0]),
            "longest": longest, "pairs": rows}


def measure(floors=FLOORS, pairs: int = 10, pipca_cell_m: float = 0.02) -> dict:
    out = []
    for name in floors:
        cell = pipca_cell_m if name == "pipca" else 0.02
        out.append(measure_floor(name, cell, pairs, reference_pairs=pairs if name == "trinity" else min(pairs, 2)))
    return {"floors": out}


def _summary(rows: list[dict], key: str) -> float:
    values = [r[key] for r in rows if key in r]
    return float(np.median(values)) if values else float("nan")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="simrob bench planner", description=__doc__)
    parser.add_argument("--json", action="store_true", help="print the numbers as JSON")
    parser.add_argument("--pairs", type=int, default=10, help="random start/goal pairs per floor")
    parser.add_argument("--pipca-cell-m", type=float, default=0.02, help="PIPCA cell size (m)")
    parser.add_argument("--floors", nargs="+", choices=FLOORS, default=list(FLOORS))
    args = parser.parse_args(argv)
    result = measure(tuple(args.floors), args.pairs, args.pipca_cell_m)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    for f in result["floors"]:
        lo = f["longest"]
        print(f"{f['floor']}: {f['shape'][0]} x {f['shape'][1]} cells of {f['cell_m'] * 100:g} cm, "
              f"{f['free_cells']} free")
        print(f"  longest path {lo['astar_length_m']:.2f} m, wall (CPU) ms: A* {lo['astar_ms']:.1f} "
              f"({lo['astar_cpu_ms']:.1f}), {lo['astar_expanded']} cells; pre-plan + A* {lo['preplan_ms']:.1f} "
              f"({lo['preplan_cpu_ms']:.1f}), {lo['preplan_expanded']} cells; heapq Dijkstra {lo['dijkstra_ms']:.0f} "
              f"({lo['dijkstra_cpu_ms']:.0f}), {lo['dijkstra_popped']} popped: x{lo['dijkstra_over_astar']:.0f} / "
              f"x{lo['dijkstra_over_preplan']:.0f}; same length {'yes' if lo['same_cost'] else 'NO'}")
        rows = f["pairs"]
        print(f"  {len(rows)} random pairs, medians: A* {_summary(rows, 'astar_ms'):.2f} ms, pre-plan + A* "
              f"{_summary(rows, 'preplan_ms'):.2f} ms, Dijkstra / A* x{_summary(rows, 'dijkstra_over_astar'):.0f}, "
              f"same length in {sum(r.get('same_cost', False) for r in rows)} of "
              f"{sum('same_cost' in r for r in rows)} checked")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The thesis's planning experiments on our matrix and topology, printed beside its numbers:

* `plan-static` (Tab. 7.8, §7.2.1): from the `[planning]` start pose to each of its goals, A* only (no
  pre-plan): planning time and path length;
* `topology-gain` (§7.2.4): for each `[planning]` pair, planning with and without the topological
  pre-plan: expanded cells, time and path length, the gain in % per pair, its mean and maximum (the
  thesis: up to 87.1 %, 68.5 % on average). The same for a search without heuristic (Dijkstra) too.

`simrob experiment plan-static|topology-gain [--scenario NAME ...] [--json] [--cell-m C] [--limit N]`.
The planner's parameters come from the scenario's `[roles.deliberative]` (defaults when it has none);
times are the best of three calls of this process's CPU time (the machine may be shared), measured here
and never written to a blackboard.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from bus.errors import ScenarioError
from layers.deliberative import build_planner, planner_config
from layers.planner import Planner, PlannerConfig
from scenarios.loader import load_scenario
from scenarios.robot import Fields, parse_pose

#: Tab. 7.8: (planning time s on a 900 MHz Athlon, path length cm) of the ten goals
TAB_7_8 = [(2.92, 265.54), (0.71, 180.43), (0.79, 196.83), (2.25, 255.60), (0.43, 150.77), (1.01, 197.25),
           (0.10, 114.12), (0.08, 88.91), (0.13, 125.25), (0.62, 168.23)]
#: §7.2.4: the pre-plan's gain in planning performance
GAIN_MAX_PCT, GAIN_MEAN_PCT = 87.1, 68.5


@dataclass(frozen=True)
class PlanningSpec:
    """The `[planning]` table: start_pose (x_m, y_m, theta_rad), goals ((x_m, y_m), ...), pairs (((x, y), (x, y)), ...)."""

    start_pose: tuple[float, float, float]
    goals: tuple[tuple[float, float], ...]
    pairs: tuple[tuple[tuple[float, float], tuple[float, float]], ...]


def _point(file: str, field: str, value: Any) -> tuple[float, float]:
    ok = isinstance(value, (list, tuple)) and len(value) == 2 and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    if not ok:
        raise ScenarioError(file, field, f"expected [x_m, y_m], got {value!r}", "write two numbers in metres")
    return float(value[0]), float(value[1])


def parse_planning(scenario: Any) -> PlanningSpec:
    """The scenario's `[planning]` table; ScenarioError naming the field when it is missing or malformed."""
    file = str(scenario.path)
    table = scenario.section("planning")
    Fields(file, "planning", table, {"start_pose", "goals", "pairs"})
    if not table:
        raise ScenarioError(file, "planning", "missing", "add a [planning] table with start_pose, goals and pairs")
    start = parse_pose(file, "planning.start_pose", table.get("start_pose"))
    goals = table.get("goals", ())
    pairs = table.get("pairs", ())
    if not isinstance(goals, (list, tuple)) or not goals:
        raise ScenarioError(file, "planning.goals", "expected a list of [x_m, y_m] goals", "write goals = [[x, y], ...]")
    if not isinstance(pairs, (list, tuple)):
        raise ScenarioError(file, "planning.pairs", "expected a list of [[x, y], [x, y]] pairs",
                            "write pairs = [[[x0, y0], [x1, y1]], ...]")
    parsed_pairs = []
    for i, pair in enumerate(pairs):
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise ScenarioError(file, f"planning.pairs[{i}]", f"expected [[x0, y0], [x1, y1]], got {pair!r}",
                                "give a start and a goal")
        parsed_pairs.append((_point(file, f"planning.pairs[{i}][0]", pair[0]),
                             _point(file, f"planning.pairs[{i}][1]", pair[1])))
    return PlanningSpec(start, tuple(_point(file, f"planning.goals[{i}]", g) for i, g in enumerate(goals)),
                        tuple(parsed_pairs))


def scenario_planner(scenario: Any, cell_m: float | None = None) -> Planner:
    """The planner the scenario's deliberative role would use (defaults without one), cell size overridable."""
    names = scenario.role_names
    config = planner_config(scenario, scenario.role("deliberative").params) if "deliberative" in names \
        else PlannerConfig()
    if cell_m is not None:
        config = replace(config, cell_m=cell_m)
    return build_planner(scenario, config)[0]


def _timed(planner: Planner, start, goal) -> dict:
    """One plan with its best wall and CPU time of three calls (`ms` is the CPU time of this process: on a
    shared machine the closer measure of one core; `wall_ms` beside it)."""
    wall = cpu = float("inf")
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        plan = planner.plan(start, goal)
        wall, cpu = min(wall, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
    return {"status": plan.status, "ms": 1000 * cpu, "wall_ms": 1000 * wall, "length_m": plan.length_m,
            "expanded": plan.expanded_cells,
            "preplanned": plan.preplanned, "fallback": plan.fallback, "regions": list(plan.regions)}


def _variant(planner: Planner, preplan: bool, heuristic: bool = True) -> Planner:
    return Planner(planner.grid, replace(planner.config, preplan=preplan), planner.raster, planner.graph, heuristic)


def plan_static(name: str, cell_m: float | None, limit: int | None) -> dict:
    scenario = load_scenario(name)
    spec = parse_planning(scenario)
    planner = _variant(scenario_planner(scenario, cell_m), preplan=False)
    rows = [{"goal_m": list(goal), **_timed(planner, spec.start_pose[:2], goal)}
            for goal in spec.goals[:limit]]
    return {"scenario": name, "start_pose": list(spec.start_pose), "cell_m": planner.grid.cell_m,
            "shape": list(planner.grid.shape), "rows": rows}


def _gain(without: float, with_: float) -> float:
    return 100.0 * (1.0 - with_ / without) if without > 0 else 0.0


def topology_gain(name: str, cell_m: float | None, limit: int | None) -> dict:
    scenario = load_scenario(name)
    spec = parse_planning(scenario)
    base = scenario_planner(scenario, cell_m)
    rows = []
    for start, goal in spec.pairs[:limit]:
        row = {"start_m": list(start), "goal_m": list(goal)}
        for label, heuristic in (("astar", True), ("dijkstra", False)):
            without = _timed(_variant(base, False, heuristic), start, goal)
            with_ = _timed(_variant(base, True, heuristic), start, goal)
            row[label] = {"without": without, "with": with_,
                          "gain_cells_pct": _gain(without["expanded"], with_["expanded"]),
                          "gain_time_pct": _gain(without["ms"], with_["ms"])}
        rows.append(row)
    summary = {}
    for label in ("astar", "dijkstra"):
        for what in ("cells", "time"):
            values = [r[label][f"gain_{what}_pct"] for r in rows]
            summary[f"{label}_{what}_mean_pct"] = sum(values) / len(values) if values else 0.0
            summary[f"{label}_{what}_max_pct"] = max(values) if values else 0.0
    return {"scenario": name, "cell_m": base.grid.cell_m, "shape": list(base.grid.shape), "rows": rows,
            "summary": summary}


def _print_static(result: dict) -> None:
    print(f"\nTab. 7.8 on {result['scenario']} ({result['shape'][0]} x {result['shape'][1]} cells of "
          f"{result['cell_m'] * 100:g} cm), A* only, from {result['start_pose'][:2]} (ours | thesis)")
    print(f"{'sim':>3} {'goal m':>14} {'status':>8} {'CPU time s':>17} {'length cm':>19} {'cells':>8}")
    for i, r in enumerate(result["rows"]):
        t = TAB_7_8[i] if result["scenario"] == "trinity" and i < len(TAB_7_8) else None
        thesis_t, thesis_l = (f"{t[0]:.2f}", f"{t[1]:.2f}") if t else ("-", "-")
        print(f"{i + 1:>3} {str(r['goal_m']):>14} {r['status']:>8} {r['ms'] / 1000:>8.4f} | {thesis_t:>5} "
              f"{r['length_m'] * 100:>8.2f} | {thesis_l:>7} {r['expanded']:>8}")


def _print_gain(result: dict) -> None:
    print(f"\n§7.2.4 on {result['scenario']} ({result['shape'][0]} x {result['shape'][1]} cells of "
          f"{result['cell_m'] * 100:g} cm): cells expanded and CPU ms without | with the pre-plan, gain %")
    print(f"{'pair':>4} {'A* cells':>17} {'A* ms':>15} {'gain cells':>10} {'gain ms':>8} "
          f"{'Dijkstra cells':>17} {'gain cells':>10} {'length m':>15}")
    for i, r in enumerate(result["rows"]):
        a, d = r["astar"], r["dijkstra"]
        print(f"{i + 1:>4} {a['without']['expanded']:>8} | {a['with']['expanded']:>6} "
              f"{a['without']['ms']:>6.1f} | {a['with']['ms']:>6.1f} {a['gain_cells_pct']:>10.1f} "
              f"{a['gain_time_pct']:>8.1f} {d['without']['expanded']:>8} | {d['with']['expanded']:>6} "
              f"{d['gain_cells_pct']:>10.1f} {a['without']['length_m']:>6.2f} | {a['with']['length_m']:>6.2f}")
    s = result["summary"]
    print(f"gain, mean | max %: A* cells {s['astar_cells_mean_pct']:.1f} | {s['astar_cells_max_pct']:.1f}, "
          f"A* time {s['astar_time_mean_pct']:.1f} | {s['astar_time_max_pct']:.1f}, Dijkstra cells "
          f"{s['dijkstra_cells_mean_pct']:.1f} | {s['dijkstra_cells_max_pct']:.1f}; "
          f"thesis {GAIN_MEAN_PCT} | {GAIN_MAX_PCT}")


EXPERIMENTS = {"plan-static": (plan_static, _print_static, ("trinity",)),
               "topology-gain": (topology_gain, _print_gain, ("trinity", "pipca"))}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog=f"simrob experiment {argv[0]}", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("name", choices=sorted(EXPERIMENTS))
    parser.add_argument("--scenario", nargs="+", default=None, help="scenarios with a [planning] table")
    parser.add_argument("--cell-m", type=float, default=None, help="override the matrix cell size (m)")
    parser.add_argument("--limit", type=int, default=None, help="only the first N goals or pairs")
    parser.add_argument("--json", action="store_true", help="print the numbers as JSON")
    parser.add_argument("--png", type=Path, default=None, help="write the experiment's figure (PNG) here")
    args = parser.parse_args(argv)
    run, show, defaults = EXPERIMENTS[args.name]
    results = [run(name, args.cell_m, args.limit) for name in (args.scenario or defaults)]
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        print(f"experiment {args.name}")
        for result in results:
            show(result)
    if args.png is not None:
        from scenarios.experiments.figures import write
        write(args.name, results, args.png)
        if not args.json:
            print(f"PNG: {args.png}")
    return 0

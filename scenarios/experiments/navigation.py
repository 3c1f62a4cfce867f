"""The navigation experiment of §7.2.1 (Tab. 7.8) on the five-role stack of scenarios/trinity.

`python -m scenarios.experiments.navigation NAME [--seeds N] [--jobs N] [--particles N] [--ticks N] [--json]`:

* `navigate-static`: ten goals, each from the known start (1.15, 0.68), each its own run; per goal
  whether it was reached (the estimate within the goal tolerance minus its margin) with no collision,
  the true distance to the goal then, the plan's length, the time to reach it, the mean real
  localization error on the way and the relocalizations (falls back to Wandering). Printed beside the thesis's Tab. 7.8.
* `navigate-unmapped` (§7.2.2) and `navigate-moving` (§7.2.3): trinity's five goals in one run from
  the known start, in the world of trinity_furniture (furniture the map lacks) or trinity_movers (seven
  people walking); goals reached, collisions, plan requests by reason, map edits, mean real error.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import tomllib
from pathlib import Path

from bus.inproc import run_scenario
from scenarios.experiments.pool import run_pool
from scenarios.loader import load_scenario

NAV = Path(__file__).resolve().parents[1] / "trinity" / "scenario.toml"
ARENA = NAV.parent

#: The ten goals of Tab. 7.8 / Fig. 7.8 as the [planning] table of scenarios/trinity gives them.
GOALS = [tuple(g) for g in tomllib.loads(NAV.read_text())["planning"]["goals"]]


def absolute_paths(text: str) -> str:
    """A Trinity scenario's text with its file names (local, or ../trinity/ from a sibling scenario) made
    absolute, so that it can be written anywhere."""
    for item in sorted(ARENA.iterdir()):
        for quoted in (f'"{item.name}"', f'"../trinity/{item.name}"'):
            text = text.replace(quoted, f'"{item}"')
    return text
#: Tab. 7.8: path length (cm) per simulation; every goal reached.
THESIS_LENGTH_CM = [265.54, 180.43, 196.83, 255.60, 150.77, 197.25, 114.12, 88.91, 125.25, 168.23]


def scenario_text(goal: tuple[float, float], seed: int, ticks: int, particles: int) -> str:
    """trinity from the known start, one goal."""
    text = absolute_paths(NAV.read_text())
    text = text.replace('particles = 500\ninit = "uniform"', f'particles = {particles}\ninit = "known"')
    start = text.index("goals = [")
    text = text[:start] + f"goals = [[{goal[0]}, {goal[1]}]]" + text[text.index("\n", start):]
    return text.replace("ticks = 6000", f"ticks = {ticks}").replace("seed = 1\n", f"seed = {seed}\n")


def run_goal(job: dict) -> dict:
    """One run: the measures of the module docstring for job {goal, seed, ticks, particles}."""
    goal = tuple(job["goal"])
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "scenario.toml"
        path.write_text(scenario_text(goal, job["seed"], job["ticks"], job["particles"]))
        scenario = load_scenario(path)
        seen = {"truth": None, "estimate": None, "errors": [], "reached": None, "collisions": 0,
                "lost": 0, "plan_m": None, "requests": 0, "error_at_goal_m": None}

        def observer(tick: int, writes: dict) -> None:
            if "world/truth" in writes:
                seen["truth"] = writes["world/truth"]["pose"]
            if "world/collisions" in writes:
                seen["collisions"] = int(writes["world/collisions"]["count"])
            est = writes.get("localizer/estimate")
            if est is not None and est["localized"] and seen["truth"] is not None and seen["reached"] is None:
                seen["errors"].append(math.hypot(est["x_m"] - seen["truth"][0], est["y_m"] - seen["truth"][1]))
            if "functional/plan_request" in writes:
                seen["requests"] += 1
            plan = writes.get("deliberative/plan")
            if plan is not None and plan["status"] == "ok" and seen["plan_m"] is None:
                seen["plan_m"] = float(plan["length_m"])
            state = writes.get("functional/state")
            if state is not None:
                if state["reason"] == "lost" and state["since_tick"] == tick:
                    seen["lost"] += 1
                if state["reason"] == "goal_reached" and seen["reached"] is None:
                    seen["reached"] = tick
                    t = seen["truth"]
                    seen["error_at_goal_m"] = math.hypot(t[0] - goal[0], t[1] - goal[1])

        run_scenario(scenario, observer=observer)
    errors = seen["errors"]
    return {"goal": list(goal), "seed": job["seed"], "reached": seen["reached"] is not None and seen["collisions"] == 0,
            "ticks_to_reach": seen["reached"], "time_s": None if seen["reached"] is None else seen["reached"] * 0.05,
            "plan_length_m": seen["plan_m"], "true_distance_to_goal_m": seen["error_at_goal_m"],
            "collisions": seen["collisions"], "relocalizations": seen["lost"], "plan_requests": seen["requests"],
            "mean_error_m": sum(errors) / len(errors) if errors else None}


def world_block(name: str) -> str:
    """The [world] section (with its objects and movers) of a shipped scenario, paths made absolute."""
    text = (NAV.parents[1] / name / "scenario.toml").read_text()
    block = text[text.index("[world]"):text.index("[maps]")]
    return absolute_paths(block)


def run_tour(job: dict) -> dict:
    """trinity's five goals from the known start in the world of job["world"] (a shipped scenario)."""
    text = absolute_paths(NAV.read_text())
    text = text.replace('particles = 500\ninit = "uniform"', f'particles = {job["particles"]}\ninit = "known"')
    text = text.replace(text[text.index("[world]"):text.index("[maps]")], world_block(job["world"]))
    text = text.replace("ticks = 6000", f"ticks = {job['ticks']}").replace("seed = 1\n", f"seed = {job['seed']}\n")
    seen = {"truth": None, "errors": [], "reached": [], "collisions": 0, "reasons": {}, "versions": 0,
            "inserted": 0, "removed": 0}

    def observer(tick: int, writes: dict) -> None:
        if "world/truth" in writes:
            seen["truth"] = writes["world/truth"]["pose"]
        if "world/collisions" in writes:
            seen["collisions"] = int(writes["world/collisions"]["count"])
        est = writes.get("localizer/estimate")
        if est is not None and est["localized"] and seen["truth"] is not None:
            seen["errors"].append(math.hypot(est["x_m"] - seen["truth"][0], est["y_m"] - seen["truth"][1]))
        request = writes.get("functional/plan_request")
        if request is not None:
            seen["reasons"][request["reason"]] = seen["reasons"].get(request["reason"], 0) + 1
        if "functional/map_updates" in writes:
            seen["versions"] = int(writes["functional/map_updates"]["version"])
        if "functional/mmaa" in writes:
            seen["inserted"] = len(writes["functional/mmaa"]["inserted"])
            seen["removed"] = len(writes["functional/mmaa"]["removed"])
        state = writes.get("functional/state")
        if state is not None and state["reason"] == "goal_reached" and state["since_tick"] == tick:
            seen["reached"].append(tick)

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "scenario.toml"
        path.write_text(text)
        run_scenario(load_scenario(path), observer=observer)
    errors = seen["errors"]
    return {"world": job["world"], "seed": job["seed"], "goals_reached": len(seen["reached"]),
            "reached_ticks": seen["reached"], "collisions": seen["collisions"], "plan_requests": seen["reasons"],
            "map_versions": seen["versions"], "polygons_inserted": seen["inserted"],
            "removed": seen["removed"], "mean_error_m": sum(errors) / len(errors) if errors else None}


def report_tour(results: list[dict]) -> list[str]:
    lines = []
    for r in results:
        error = "-" if r["mean_error_m"] is None else f"{100 * r['mean_error_m']:.2f}"
        thesis = " (thesis §7.2.2: 2.16 cm)" if r["world"] == "trinity_furniture" else ""
        lines.append(f"{r['world']} seed {r['seed']}: goals reached {r['goals_reached']} of 5 (thesis: all), "
                     f"collisions {r['collisions']}, plan requests {r['plan_requests']}, map edits "
                     f"{r['map_versions']} ({r['polygons_inserted']} polygons in, {r['removed']} removed), "
                     f"mean real error {error} cm{thesis}")
    return lines


def report(results: list[dict]) -> list[str]:
    lines = [f"{'goal':>3} {'x, y (m)':>12} {'reached':>8} {'plan (cm)':>10} {'thesis (cm)':>11} {'time (s)':>8} "
             f"{'at goal (cm)':>12} {'error (cm)':>10} {'reloc.':>6} {'requests':>8}"]
    for i, goal in enumerate(GOALS):
        rows = [r for r in results if tuple(r["goal"]) == goal]
        for r in rows:
            cm = lambda v: "-" if v is None else f"{100 * v:.1f}"   # noqa: E731
            time_s = "-" if r["time_s"] is None else f"{r['time_s']:.1f}"
            lines.append(f"{i + 1:>3} {goal[0]:>5.2f}, {goal[1]:<5.2f} {'yes' if r['reached'] else 'NO':>8} "
                         f"{cm(r['plan_length_m']):>10} {THESIS_LENGTH_CM[i]:>11.2f} {time_s:>8} "
                         f"{cm(r['true_distance_to_goal_m']):>12} {cm(r['mean_error_m']):>10} {r['relocalizations']:>6} "
                         f"{r['plan_requests']:>8}")
    reached = sum(r["reached"] for r in results)
    lines.append(f"reached without collision: {reached} of {len(results)} (thesis: 10 of 10); relocalizations: "
                 f"{sum(r['relocalizations'] for r in results)} (thesis: none)")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="simrob experiment", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("name", choices=("navigate-static", "navigate-unmapped", "navigate-moving"))
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--particles", type=int, default=500)
    parser.add_argument("--ticks", type=int, default=None, help="default 2400 per goal, 6000 per tour")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--png", type=Path, default=None, help="write the experiment's figure (PNG) here")
    args = parser.parse_args(argv)
    if args.name == "navigate-static":
        work, show = run_goal, report
        jobs = [{"goal": g, "seed": s, "ticks": args.ticks or 2400, "particles": args.particles}
                for g in GOALS for s in range(1, args.seeds + 1)]
    else:
        work, show = run_tour, report_tour
        world = "trinity_furniture" if args.name == "navigate-unmapped" else "trinity_movers"
        jobs = [{"world": world, "seed": s, "ticks": args.ticks or 6000, "particles": args.particles}
                for s in range(1, args.seeds + 1)]
    results = run_pool(work, jobs, args.jobs)
    for line in show(results):
        print(line)
    if args.json:
        print(json.dumps(results))
    if args.png is not None:
        from scenarios.experiments.figures import write
        write(args.name, results, args.png)
    return 0 if all(r.get("reached", r.get("goals_reached") == 5) for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())

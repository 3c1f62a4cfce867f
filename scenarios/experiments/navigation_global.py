"""Navigation from an unknown start (ours, after §7.2.1): the five-role stack of scenarios/trinity is not told
where the robot is; it wanders until the localizer is localized, then plans to and reaches the ten goals of
Tab. 7.8 in order, in one run.

`simrob experiment navigate-global [--seeds N] [--jobs N] [--particles N] [--ticks N] [--kidnap-tick T]
[--json] [--png PATH]`: per seed the cycles to localize, goals reached (the functional layer's
`goal_reached`) and collisions, the true distance to each goal and the real localization error when it
was reached, and the relocalizations (falls back to Wandering). The kidnap variant (the same seeds) moves
the robot at tick T (`teleport_robot`, a director event) to KIDNAP_POSE: the robot must notice (the
localized rule fails, back to Wandering), relocalize (the error then), and reach the goal it was going to.
Everything is measured from the run's recording against the world's truth (scenarios.metrics.navigation_trace).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from bus.inproc import run_scenario
from recorder.writer import RunWriter
from scenarios.experiments.navigation import ARENA, GOALS, NAV
from scenarios.experiments.pool import run_pool
from scenarios.loader import load_scenario
from scenarios.metrics import NavigationTrace, navigation_trace

#: Where the kidnapped robot is put: room2, facing west, far from every goal path it is on at tick T.
KIDNAP_POSE = (1.9, 2.1, math.pi)
KIDNAP_TICK = 2000
#: The relocalized estimate counts as settled once its real error stays within this.
SETTLED_M = 0.05
TICKS = 12000


def scenario_text(seed: int, ticks: int, particles: int, kidnap_tick: int | None) -> str:
    """trinity from an unknown start through the ten goals; a teleport at `kidnap_tick` when given. Its file
    names are trinity's own, relative: the file goes beside a copy of the arena (copy_arena)."""
    text = NAV.read_text().replace("particles = 500\n", f"particles = {particles}\n")
    start = text.index("goals = [")
    goals = ", ".join(f"[{x}, {y}]" for x, y in GOALS)
    text = text[:start] + f"goals = [{goals}]" + text[text.index("\n", start):]
    text = text.replace("ticks = 6000", f"ticks = {ticks}").replace("seed = 1\n", f"seed = {seed}\n")
    if kidnap_tick is not None:
        text += (f"\n[[events]]\nat_tick = {kidnap_tick}\naction = \"teleport_robot\"\n"
                 f"pose = [{KIDNAP_POSE[0]}, {KIDNAP_POSE[1]}, {KIDNAP_POSE[2]}]\n")
    return text


def copy_arena(folder: Path) -> None:
    """The files of scenarios/trinity but its scenario.toml, copied into `folder` (a recording carries the
    scenario's files, so their names stay relative)."""
    for item in ARENA.iterdir():
        if item.name != "scenario.toml":
            (folder / item.name).write_bytes(item.read_bytes())


def record(job: dict, folder: Path) -> NavigationTrace:
    """Run job {seed, ticks, particles, kidnap_tick} recorded into `folder`; its trace."""
    copy_arena(folder)
    path = folder / "scenario.toml"
    path.write_text(scenario_text(job["seed"], job["ticks"], job["particles"], job.get("kidnap_tick")))
    scenario = load_scenario(path)
    writer = RunWriter(folder / "run.mcap", scenario, "navigate-global", list(scenario.role_names))
    run_scenario(scenario, sinks=[writer], run_id="navigate-global")
    return navigation_trace(folder)


def goals_reached(trace: NavigationTrace, goals: list[tuple[float, float]]) -> list[dict]:
    """Every `goal_reached` in tick order: {goal_index, tick, true_distance_m (the true position to the goal), error_m (the
    estimate's real error then)}."""
    error = trace.error_m()
    out = []
    for i in trace.entered("stopped", "goal_reached"):
        index = int(trace.goal_index[i - 1])        # the row before still names the goal just reached
        gx, gy = goals[index]
        true = trace.true_m[i - 1]                  # the state of tick k saw the world of tick k-1
        out.append({"goal_index": index, "tick": int(trace.tick[i]),
                    "true_distance_m": float(math.hypot(true[0] - gx, true[1] - gy)), "error_m": float(error[i])})
    return out


def kidnap_measures(trace: NavigationTrace, at_tick: int, reached: list[dict]) -> dict:
    """After the teleport at `at_tick`: the tick the robot noticed (back to Wandering, `lost`), the tick it was
    localized again and the real error then, the tick from which the error stayed within SETTLED_M up to
    the next goal (`settled_tick`), and the next goal reached (tick, true distance)."""
    error = trace.error_m()
    after = np.flatnonzero(trace.tick >= at_tick)
    goal_then = int(trace.goal_index[after[0]]) if after.size else -1
    noticed = next((i for i in trace.entered("wandering", "lost") if trace.tick[i] > at_tick), None)
    relocalized = None
    if noticed is not None:
        relocalized = next((int(i) for i in np.flatnonzero(trace.localized) if i > noticed), None)
    goal = next((g for g in reached if g["tick"] > at_tick), None)
    settled = None
    if relocalized is not None and goal is not None:
        end = int(np.flatnonzero(trace.tick == goal["tick"])[0])
        above = np.flatnonzero(~(error[relocalized:end + 1] <= SETTLED_M))
        settled = relocalized + (int(above[-1]) + 1 if above.size else 0)
        settled = int(trace.tick[settled]) if settled <= end else None
    return {"tick": at_tick, "goal_index": goal_then,
            "noticed_tick": None if noticed is None else int(trace.tick[noticed]),
            "relocalized_tick": None if relocalized is None else int(trace.tick[relocalized]),
            "relocalized_error_m": None if relocalized is None else float(error[relocalized]),
            "settled_tick": settled, "next_goal": goal}


def run_job(job: dict) -> dict:
    """One recorded run; the measures of the module docstring."""
    with tempfile.TemporaryDirectory() as folder:
        trace = record(job, Path(folder))
    localized = np.flatnonzero(trace.localized)
    reached = goals_reached(trace, GOALS)
    out = {"job": job, "cycles_to_localize": int(trace.tick[localized[0]]) if localized.size else None,
           "goals_reached": len(reached), "goals": reached, "collisions": int(trace.collisions[-1]),
           "relocalizations": len(trace.entered("wandering", "lost")),
           "final_state": str(trace.state[-1])}
    if job.get("kidnap_tick") is not None:
        out["kidnap"] = kidnap_measures(trace, job["kidnap_tick"], reached)
    return out


def _cm(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f}"


def report(results: list[dict]) -> list[str]:
    lines = []
    for r in results:
        kind = "kidnapped" if "kidnap" in r else "plain"
        goals = r["goals"]
        lines.append(f"seed {r['job']['seed']} ({kind}): localized at cycle {r['cycles_to_localize']}, goals reached "
                     f"{r['goals_reached']} of {len(GOALS)}, collisions {r['collisions']}, relocalizations "
                     f"{r['relocalizations']}, true distance at goal mean "
                     f"{_cm(float(np.mean([g['true_distance_m'] for g in goals])) if goals else None)} cm, max "
                     f"{_cm(max((g['true_distance_m'] for g in goals), default=None))} cm; real error at goal mean "
                     f"{_cm(float(np.mean([g['error_m'] for g in goals])) if goals else None)} cm")
        k = r.get("kidnap")
        if k is not None:
            goal = k["next_goal"]
            lines.append(f"  kidnap at tick {k['tick']} (pursuing goal {k['goal_index'] + 1}): noticed at "
                         f"{k['noticed_tick']}, relocalized at {k['relocalized_tick']} (error "
                         f"{_cm(k['relocalized_error_m'])} cm; within {_cm(SETTLED_M)} cm from {k['settled_tick']}), next goal "
                         + ("never reached" if goal is None else
                            f"{goal['goal_index'] + 1} reached at {goal['tick']} ({_cm(goal['true_distance_m'])} cm)"))
    lines.append("(the thesis starts its navigation runs localized and reports no relocalization, Tab. 7.8)")
    return lines


def succeeded(r: dict) -> bool:
    ok = r["goals_reached"] == len(GOALS) and r["collisions"] == 0
    return ok and ("kidnap" not in r or r["kidnap"]["next_goal"] is not None)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="simrob experiment", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("name", choices=("navigate-global",))
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--particles", type=int, default=500)
    parser.add_argument("--ticks", type=int, default=TICKS)
    parser.add_argument("--kidnap-tick", type=int, default=KIDNAP_TICK, help="0: no kidnap variant")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--png", type=Path, default=None, help="write the experiment's figure (PNG) here")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.jobs < 1 or args.ticks < 1 or args.kidnap_tick < 0:
        parser.error("--seeds, --jobs and --ticks must be at least 1, --kidnap-tick at least 0")
    if args.kidnap_tick >= args.ticks:
        parser.error(f"--kidnap-tick {args.kidnap_tick} is not before the run's end (--ticks {args.ticks})")
    kidnaps = [None] + ([args.kidnap_tick] if args.kidnap_tick else [])
    jobs = [{"seed": s, "ticks": args.ticks, "particles": args.particles, "kidnap_tick": k}
            for k in kidnaps for s in range(1, args.seeds + 1)]
    results = run_pool(run_job, jobs, args.jobs)
    if args.json:
        print(json.dumps(results))
    else:
        print("\n".join(report(results)))
    if args.png is not None:
        from scenarios.experiments.figures import write
        write(args.name, results, args.png)
    return 0 if all(succeeded(r) for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())

"""The thesis's localizer experiments (§7.1) run on our stack and printed beside its Tables 7.1–7.7.

`simrob experiment NAME [--seeds N] [--jobs N] [--json] [--impl thesis|amcl] [--ticks N] [--png PATH]`
with NAME one of localize-global, localize-local-pipca, relocalize, localize-dynamic, figure-7-4
(localize-generated: scenarios.experiments.generated); --png
writes the experiment's figure (scenarios.experiments.figures), figure-7-4 always (by default under
runs/experiments/) and also its series as PATH with the suffix .rrd for Rerun. plan-static and
topology-gain are the planning experiments (scenarios.experiments.planning, their own options).
"""
from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import sys
from pathlib import Path
from typing import Any, Callable

import numpy as np

from scenarios.experiments import thesis
from scenarios.experiments.runner import run_job

#: Ten wrong initial poses for the relocalization runs (the thesis's Fig. 7.6 shows its own ten): one in
#: each room and corridor of Trinity, facing various ways; the robot really starts at (1.15, 0.68).
WRONG_POSES = [(0.45, 2.0, 0.0), (1.9, 2.1, math.pi), (2.15, 0.6, math.pi / 2), (0.45, 0.5, -math.pi / 2),
               (0.45, 1.23, 0.0), (1.6, 1.5, math.pi), (1.15, 2.1, -math.pi / 2), (0.7, 1.8, math.pi / 2),
               (2.2, 2.2, -math.pi / 2), (1.6, 0.4, 0.0)]


#: Every thesis experiment decides "localized" by the thesis's literal rule (90 %, 2 cm, 90 %, re-draw
#: below 77 %; runner.build's default), which is what its tables measured; `--param
#: localized_rule="calibrated"` runs the rule derived from the map and the sensors instead.
RULE_NOTE = "localized rule: the thesis's constants (localized_rule = \"thesis\")"

#: The thesis sets the "low dispersion" limit per environment (§6.2.3.1); 2 cm is its Trinity value, it gives
#: none for PIPCA (where it measured 2.83 cm while localized); our PIPCA clouds are wider (the jitter
#: below), so we use 10 cm and a 15 cm group radius there.
PIPCA_DISPERSION_M = 0.10
#: Particle jitter and likelihood-field width for the PIPCA robot (30 x 50 cm at 0.7 m/s, sonars to 5 m):
#: the defaults suit the 6 x 8 cm Trinity robot; with them 100 particles lose the pose in the corridor.
#: A 2 mm jitter: the cloud 1.3 cm wide (5 mm: 4.3 cm; the thesis measured 2.83 cm); a heading
#: jitter of 0.003 rad instead of 0.01 raised the error (3 seeds: 4.6 against 4.0 cm).
PIPCA_NOISE = {"noise_xy_m": 0.002, "noise_theta_rad": 0.01, "sigma_hit_m": 0.2}
#: Every particle compared on the readings the previous best keeps: with each particle's own filter the
#: converged cloud ignores the sensors that would correct it along the corridor and follows the encoders'
#: drift (10 cm after 15 m; the PIPCA error 9.0 cm, with the shared filter 4.88 cm over ten seeds).
PIPCA_FILTER = {"tracking_filter_shared": True}
#: The tracking weights sim ** k are a likelihood of length scale W_max / k (module docstring of
#: localizer.mcl): PIPCA's 16 sonars to 5 m give W_max = 20 m, so Trinity's k = 30 (13 cm there) is 67 cm
#: here and a particle 10 cm off along the corridor weighs nearly as much as the true pose; k = 200: 10 cm.
#: The estimate is the group's weighted mean (the single best particle adds the readings' noise: seed 1,
#: 4.1 -> 3.7 cm).
PIPCA_TRACKING = {"selection_power": 200, "estimate": "group_mean"}
#: Trinity, unknown start, every particle count: the shared tracking filter (as PIPCA's) and k = 60 (a
#: tracking likelihood of 7 cm instead of 13). With each particle's own filter a 100-particle cloud that
#: localized a few centimetres off explained away the sensors that would correct it; with k = 30 it stayed
#: there (100 particles, 10 seeds: own filter 4 of 10 within 5 cm, 10.7 cm, 94 relocalizations; shared
#: 7 of 10, 3.13 cm, none; shared and k = 60 8 of 10, 2.28 cm, none). The relocalization runs track so
#: too (10 poses, cycles to relocalize with 100 / 500 / 1,000 particles: 1579 (7 found) / 1073 / 807 ->
#: 1150 (9 found) / 921 / 885), and the dynamic levels' (cycles localized on levels 1 / 2 / 3: 920 / 1003 /
#: 930 -> 1029 / 1063 / 1068; error after localizing 2.75 / 1.63 / 3.97 -> 1.43 / 1.30 / 1.77 cm).
TRINITY_TRACKING = {"tracking_filter_shared": True, "selection_power": 60}


def _fmt(v: Any, digits: int = 2) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _mean(values: list) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


# --- experiment definitions: a list of jobs and a report ---------------------------------------------
def jobs_global(args) -> list[dict]:
    return [{"set": n, "scenario": "trinity_tour", "seed": s, "ticks": args.ticks, "impl": args.impl,
             "params": {"particles": n, "init": "uniform", **TRINITY_TRACKING}}
            for n in (100, 500, 1000) for s in range(1, args.seeds + 1)]


def _params_line(results: list[dict], skip: tuple = ()) -> str:
    """The localizer parameters the experiment set (those of its first run, minus `skip`), one line."""
    params = results[0]["job"]["params"] if results else {}
    return "  parameters: " + ", ".join(f"{k} = {json.dumps(v)}" for k, v in params.items() if k not in skip)


def report_global(results: list[dict]) -> list[str]:
    lines = []
    for n in (100, 500, 1000):
        rows = sorted((r for r in results if r["job"]["set"] == n), key=lambda r: r["job"]["seed"])
        if not rows:
            continue
        lines.append(f"\nTables 7.1-7.3, {n} particles, Trinity, unknown start (ours | thesis)")
        lines.append(f"{'seed':>4} {'cycles':>13} {'error cm':>19} {'std cm':>11} {'prob':>11} {'disp cm; grouped':>25}")
        for r in rows:
            m, s = r["metrics"], r["job"]["seed"]
            t = thesis.GLOBAL[n][s - 1] if s <= 10 else None
            lines.append(f"{s:>4} {_fmt(m['cycles_to_localize']):>6} | {_fmt(t and t[0]):>4} "
                         f"{_fmt(m.get('error_mean_cm')):>8} | {_fmt(t and t[1]):>5} "
                         f"{_fmt(m.get('error_std_cm')):>5} | {_fmt(t and t[2]):>4} "
                         f"{_fmt(m.get('probability')):>4} | {_fmt(t and t[3]):>4} "
                         f"{_fmt(m.get('dispersion_cm')):>5}; {_fmt(m.get('grouped')):>4} | "
                         f"{_fmt(t and t[4]):>4}; {_fmt(t and t[5]):>4}")
        ms = [r["metrics"] for r in rows]
        ok = [m for m in ms if m["localized"]]
        tm = thesis.GLOBAL_MEANS[n]
        lines.append(f"mean {_fmt(_mean([m['cycles_to_localize'] for m in ok]), 1):>6} | {tm[0]:>7} "
                     f"{_fmt(_mean([m['error_mean_cm'] for m in ok])):>5} | {tm[1]:>5} "
                     f"{_fmt(_mean([m['error_std_cm'] for m in ok])):>5} | {tm[2]:>4} "
                     f"{_fmt(_mean([m['probability'] for m in ok])):>4} | {tm[3]:>4} "
                     f"{_fmt(_mean([m['dispersion_cm'] for m in ok])):>5}; {_fmt(_mean([m['grouped'] for m in ok])):>4} | "
                     f"{tm[4]:>4}; {tm[5]:>4}")
        lines.append(f"success {len(ok)}/{len(ms)} ({100 * len(ok) / len(ms):.0f} %) | thesis {100 * tm[6]:.0f} %; "
                     f"relocalizations after localizing: {sum(m.get('relocalizations', 0) for m in ok)} | thesis 0; "
                     f"within 5 cm after localizing: {sum(1 for m in ok if m['error_mean_cm'] < 5)}/{len(ms)} | thesis "
                     f"{sum(1 for t in thesis.GLOBAL[n] if t and t[1] < 5)}/10")
    if results:
        lines.append(_params_line(results, skip=("particles",)))
    return lines


def jobs_pipca(args) -> list[dict]:
    return [{"set": "pipca", "scenario": "pipca", "seed": s, "ticks": args.ticks, "impl": args.impl,
             "params": {"particles": 100, "init": "known", "table_cell_m": 0.05, "table_n_theta": 180,
                        "localized_dispersion_m": PIPCA_DISPERSION_M, "group_radius_m": 0.15, **PIPCA_NOISE,
                        **PIPCA_FILTER, **PIPCA_TRACKING}}
            for s in range(1, args.seeds + 1)]


def _summary_lines(title: str, rows: list[dict], ref: dict) -> list[str]:
    ms = [r["metrics"] for r in rows]
    ok = [m for m in ms if m["localized"]]
    vals = {"error_cm": _mean([m["error_all_mean_cm"] for m in ms]),
            "probability": _mean([m.get("probability") for m in ok]),
            "dispersion_cm": _mean([m.get("dispersion_cm") for m in ok]),
            "grouped": _mean([m.get("grouped") for m in ok]),
            "relocalizations": _mean([m.get("relocalizations") for m in ok]),
            "cycles_localized": _mean([m["cycles_localized"] for m in ms])}
    lines = [f"\n{title} ({len(ms)} runs; ours | thesis)"]
    for k, v in vals.items():
        lines.append(f"  {k:<17} {_fmt(v):>9} | {ref[k]}")
    lines.append(f"  {'max error cm':<17} {_fmt(max(m['error_all_max_cm'] for m in ms)):>9} | -")
    return lines


def report_pipca(results: list[dict]) -> list[str]:
    return _summary_lines("PIPCA, known start, 100 particles", results, thesis.LOCAL_PIPCA) + [_params_line(results)]


def jobs_relocalize(args) -> list[dict]:
    return [{"set": n, "scenario": "trinity_tour", "seed": 1, "pose": i + 1, "ticks": args.ticks, "impl": args.impl,
             "params": {"particles": n, "init": "known", "init_pose": list(WRONG_POSES[i]), "init_probability": 0.99,
                        **TRINITY_TRACKING}}
            for n in (100, 500, 1000) for i in range(min(args.seeds, len(WRONG_POSES)))]


def report_relocalize(results: list[dict]) -> list[str]:
    lines = ["\nTable 7.4, cycles to relocalize from a wrong pose believed at 99 % (ours | thesis)",
             f"{'pose':>4} " + " ".join(f"{str(n) + ' particles':>21}" for n in (100, 500, 1000))]
    by = {(r["job"]["set"], r["job"]["pose"]): r["metrics"] for r in results}
    poses = sorted({r["job"]["pose"] for r in results})
    for p in poses:
        cells = []
        for n in (100, 500, 1000):
            m = by.get((n, p))
            cells.append(f"{_fmt(m and m['cycles_to_correct']):>10} | {thesis.RELOCALIZE[n][p - 1]:>8}")
        lines.append(f"{p:>4} " + " ".join(cells))
    cells = []
    for n in (100, 500, 1000):
        vals = [by[(n, p)]["cycles_to_correct"] for p in poses if (n, p) in by]
        ok = [v for v in vals if v is not None]
        cells.append(f"{_fmt(_mean(ok), 1):>10} | {thesis.RELOCALIZE_MEANS[n]:>8}")
        cells[-1] += f" ({len(ok)}/{len(vals)})"
    lines.append("mean " + " ".join(cells))
    if results:
        lines.append(_params_line(results, skip=("particles", "init_pose")))
    return lines


def jobs_dynamic(args) -> list[dict]:
    jobs = [{"set": level, "scenario": f"trinity_dynamic{level}", "seed": s, "ticks": args.ticks, "impl": args.impl,
             "params": {"particles": 500, "init": "uniform", **TRINITY_TRACKING}}
            for level in (1, 2, 3) for s in range(1, args.seeds + 1)]
    jobs += [{"set": "3-known", "scenario": "trinity_dynamic3", "seed": s, "ticks": args.ticks, "impl": args.impl,
              "params": {"particles": 500, "init": "known", **TRINITY_TRACKING}} for s in range(1, args.seeds + 1)]
    return jobs


def report_dynamic(results: list[dict]) -> list[str]:
    lines = []
    for level in (1, 2, 3):
        rows = sorted((r for r in results if r["job"]["set"] == level), key=lambda r: r["job"]["seed"])
        if not rows:
            continue
        lines.append(f"\nTable 7.{4 + level}, dynamic level {level}, 500 particles (ours | thesis)")
        lines.append(f"{'seed':>4} {'cycles to localize':>20} {'relocalizations':>16} {'cycles localized':>18} "
                     f"{'filtered':>13}")
        for r in rows:
            m, s = r["metrics"], r["job"]["seed"]
            t = thesis.DYNAMIC[level][s - 1] if s <= 10 else None
            lines.append(f"{s:>4} {_fmt(m['cycles_to_localize']):>11} | {_fmt(t and t[0]):>6} "
                         f"{_fmt(m.get('relocalizations')):>7} | {_fmt(t and t[1]):>6} "
                         f"{m['cycles_localized']:>9} | {_fmt(t and t[2]):>6} "
                         f"{_fmt(m['filtered_mean']):>5} | {_fmt(t and t[3]):>5}")
        ms = [r["metrics"] for r in rows]
        ok = [m for m in ms if m["localized"]]
        tm = thesis.DYNAMIC_MEANS[level]
        lines.append(f"mean {_fmt(_mean([m['cycles_to_localize'] for m in ok]), 1):>11} | {tm[0]:>6} "
                     f"{_fmt(_mean([m.get('relocalizations') for m in ok])):>7} | {tm[1]:>6} "
                     f"{_fmt(_mean([m['cycles_localized'] for m in ok]), 1):>9} | {tm[2]:>6} "
                     f"{_fmt(_mean([m['filtered_mean'] for m in ms])):>5} | {tm[3]:>5}")
        lines.append(f"success {len(ok)}/{len(ms)} | thesis {100 * tm[4]:.0f} %; real error after localizing "
                     f"{_fmt(_mean([m.get('error_mean_cm') for m in ok]))} cm")
    rows = [r for r in results if r["job"]["set"] == "3-known"]
    if rows:
        lines += _summary_lines("Level 3 with a known start (4 cm, 4 degrees), 500 particles", rows,
                                thesis.DYNAMIC3_KNOWN)
    if results:
        lines.append(_params_line(results, skip=("particles", "init")))
    return lines


def jobs_figure(args) -> list[dict]:
    return [{"set": "fig", "scenario": "trinity_tour", "seed": 1, "ticks": args.ticks or 500, "impl": args.impl,
             "params": {"particles": 500, "init": "uniform"}, "series": True}]


def report_figure(results: list[dict]) -> list[str]:
    m = results[0]["metrics"]
    return [f"\nFig. 7.4: 500 particles, {m['cycles']} cycles: localized from cycle {_fmt(m['cycles_to_localize'])} "
            f"(thesis: 346)"]


EXPERIMENTS: dict[str, tuple[Callable, Callable]] = {
    "localize-global": (jobs_global, report_global),
    "localize-local-pipca": (jobs_pipca, report_pipca),
    "relocalize": (jobs_relocalize, report_relocalize),
    "localize-dynamic": (jobs_dynamic, report_dynamic),
    "figure-7-4": (jobs_figure, report_figure),
}


def parse_params(items: list[str]) -> dict[str, Any]:
    """["key=value", ...] (values in TOML syntax) -> {key: value}; ValueError naming the bad item."""
    import tomllib
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--param {item!r}: write KEY=VALUE, e.g. --param selection_power=1")
        try:
            out[key.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            raise ValueError(f"--param {item!r}: {value.strip()!r} is not a TOML value (strings need quotes)") from None
    return out


def check_jobs(jobs: list[dict]) -> None:
    """Build every distinct job's scenario once, so a bad parameter fails before any run starts."""
    from scenarios.experiments.runner import build
    seen = set()
    for job in jobs:
        key = (job["scenario"], job["impl"], json.dumps(job["params"], sort_keys=True))
        if key not in seen:
            seen.add(key)
            build(job)


def run_all(jobs: list[dict], n_jobs: int, progress: bool = True) -> list[dict]:
    """Run jobs (in a process pool when n_jobs > 1) with a rich progress bar; results in job order."""
    from rich.progress import Progress
    results: list[dict | None] = [None] * len(jobs)
    indexed = list(enumerate(jobs))
    with Progress(disable=not progress, transient=False) as bar:
        task = bar.add_task("runs", total=len(jobs))
        if n_jobs > 1:
            with multiprocessing.get_context("fork").Pool(n_jobs, initializer=_worker_signals) as pool:
                for i, result in pool.imap_unordered(_indexed_run, indexed):
                    results[i] = result
                    bar.advance(task)
        else:
            for i, job in indexed:
                results[i] = run_job(job)
                bar.advance(task)
    return [r for r in results if r is not None]


def _worker_signals() -> None:
    """Pool workers end quietly when the pool terminates them (the CLI's SIGTERM handler would print a
    KeyboardInterrupt traceback from every worker); Ctrl-C is left to the parent."""
    import signal
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _indexed_run(item: tuple[int, dict]) -> tuple[int, dict]:
    return item[0], run_job(item[1])


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "navigate-global":             # unknown start and a kidnap (ours)
        from scenarios.experiments import navigation_global
        return navigation_global.main(argv)
    if argv and argv[0] == "map-update":                  # MMAA against the world's truth (ours)
        from scenarios.experiments import map_update
        return map_update.main(argv)
    if argv and argv[0].startswith("navigate-"):          # the five-role stack's experiments (§7.2)
        from scenarios.experiments import navigation
        return navigation.main(argv)
    if argv and argv[0] == "localize-generated":          # generated floors, default parameters
        from scenarios.experiments import generated
        return generated.main(argv)
    from scenarios.experiments import planning
    if argv and argv[0] in planning.EXPERIMENTS:
        return planning.main(list(argv))
    parser = argparse.ArgumentParser(prog="simrob experiment", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("name", choices=sorted([*EXPERIMENTS, *planning.EXPERIMENTS]))
    parser.add_argument("--seeds", type=int, default=10, help="runs per set (seeds 1..N; poses for relocalize)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel processes")
    parser.add_argument("--json", action="store_true", help="print every run's metrics as JSON")
    parser.add_argument("--impl", choices=("thesis", "amcl"), default="thesis")
    parser.add_argument("--ticks", type=int, default=None, help="override the run length")
    parser.add_argument("--png", type=Path, default=None, help="write the experiment's figure (PNG) here")
    parser.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                        help="set a [roles.localizer] parameter in every run (TOML value), e.g. selection_power=1")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.jobs < 1:
        parser.error("--seeds and --jobs must be at least 1")
    try:
        overrides = parse_params(args.param)
    except ValueError as error:
        parser.error(str(error))
    if args.png is not None:
        from scenarios.experiments.figures import FIGURES
        if args.name not in FIGURES:
            parser.error(f"--png: experiment {args.name} has no figure yet (scenarios.experiments.figures)")
    make_jobs, report = EXPERIMENTS[args.name]
    jobs = [{**job, "params": {**job["params"], **overrides}} for job in make_jobs(args)]
    check_jobs(jobs)
    results = run_all(jobs, args.jobs, progress=not args.json and sys.stderr.isatty())
    if args.json:
        print(json.dumps([{k: r[k] for k in ("job", "metrics", "series") if k in r} for r in results], indent=2))
    else:
        print(f"experiment {args.name}, implementation {args.impl}")
        rules = {job["params"].get("localized_rule", "thesis") for job in jobs}
        if rules == {"thesis"}:
            print(RULE_NOTE)
        print("\n".join(report(results)))
    path = args.png
    if path is None and args.name == "figure-7-4":
        path = Path(os.getcwd()) / "runs" / "experiments" / f"figure-7-4-{args.impl}.png"
    if path is not None:
        from scenarios.experiments.figures import write
        write(args.name, results, path)
        if not args.json:
            print(f"PNG: {path}")
    if args.name == "figure-7-4":
        from scenarios.experiments.series_rrd import rerun_series
        rrd = rerun_series(results[0]["series"], path.with_suffix(".rrd"), f"figure-7-4-{args.impl}")
        if not args.json:
            print(f"Rerun: {rrd}")
    return 0

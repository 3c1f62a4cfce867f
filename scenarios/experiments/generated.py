"""Global localization on generated floor plans with default parameters (docs/generated-floors.md).

`simrob experiment localize-generated [--floors N] [--seeds N] [--impl thesis|amcl] [--sizes 3x3,6x5]
[--jobs N] [--json] [--png PATH] [--param KEY=VALUE]`: floor i (0 ≤ i < N) is scenarios.floorgen's floor of
size i mod K of the K sizes and seed i div K, so each size meets the kinematics and sensors in turn; each floor runs
`--seeds` times (run seeds 1..N) from a uniform start with each implementation (both unless --impl).
The localizer's parameters are the defaults (the calibrated rule) unless --param sets one. Per run:

* success — declared localized, and the mean real error over the cycles declared localized under 5 cm;
* cycles to localize — the first cycle declared localized;
* error after localizing — the mean real error from that cycle to the end;
* wrong pose held — some cycle declared localized more than 10 cm from the truth.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from bus.errors import ScenarioError
from scenarios import floorgen

SUCCESS_ERROR_M = 0.05
WRONG_POSE_M = 0.10
NAME = "localize-generated"


def parse_sizes(text: str) -> list[tuple[float, float]]:
    """'3x3,6x5' -> [(3.0, 3.0), (6.0, 5.0)]; ValueError naming the bad item."""
    out = []
    for item in text.split(","):
        w, sep, h = item.strip().partition("x")
        try:
            size = floorgen.check_size([float(w), float(h)] if sep else None, "--sizes")
        except (ValueError, ScenarioError) as error:
            raise ValueError(f"--sizes {item!r}: {error}") from None
        out.append(size)
    return out


def floor_scenarios(n_floors: int, sizes: list[tuple[float, float]], folder: Path) -> list[tuple[Path, Any]]:
    """Generate and write floors 0..n_floors-1 under folder (floor i: size i mod len(sizes), seed i div len(sizes),
    so every size meets both kinematics and both sensors); [(scenario path, GeneratedFloor)]."""
    out = []
    for i in range(n_floors):
        floor = floorgen.generate(i // len(sizes), sizes[i % len(sizes)])
        out.append((floorgen.write_floor(floor, folder / floor.name), floor))
    return out


def make_jobs(floors: list[tuple[Path, Any]], seeds: int, impls: tuple[str, ...], params: dict) -> list[dict]:
    return [{"set": floor.name, "floor": floor.name, "size_m": list(floor.size_m), "kind": floor.robot.kind,
             "sensor": floor.robot.sensor, "scenario": str(path), "seed": s, "impl": impl,
             "params": {"localized_rule": "calibrated", **params}, "series": True}
            for path, floor in floors for impl in impls for s in range(1, seeds + 1)]


def outcome(series: dict) -> dict:
    """Per-cycle series (runner.run_job's) -> the measures of the module docstring."""
    err = np.asarray(series["error_m"], dtype=np.float64)
    loc = np.asarray(series["localized"], dtype=np.float64) > 0
    first = int(np.argmax(loc)) if loc.any() else None
    held = err[loc]
    return {"localized": first is not None,
            "success": bool(first is not None and float(held.mean()) < SUCCESS_ERROR_M),
            "cycles_to_localize": first,
            "error_after_cm": None if first is None else float(err[first:].mean() * 100),
            "error_localized_max_cm": None if first is None else float(held.max() * 100),
            "wrong_pose_held": bool(held.size and float(held.max()) > WRONG_POSE_M),
            "localized_at_end": bool(loc[-1]) if loc.size else False,
            "error_end_cm": float(err[-1] * 100) if err.size else None}


def _fmt(v: Any, digits: int = 1) -> str:
    if v is None:
        return "-"
    return f"{v:.{digits}f}" if isinstance(v, float) else str(v)


def report(results: list[dict]) -> list[str]:
    lines = [f"{'floor':<22} {'robot':<19} {'impl':<6} {'seed':>4} {'ok':>3} {'cycles':>7} {'err cm':>7} "
             f"{'max cm':>7} {'wrong':>5}"]
    for r in results:
        j, g = r["job"], r["generated"]
        lines.append(f"{j['floor']:<22} {j['kind'] + '/' + j['sensor']:<19} {j['impl']:<6} {j['seed']:>4} "
                     f"{'yes' if g['success'] else 'no':>3} {_fmt(g['cycles_to_localize']):>7} "
                     f"{_fmt(g['error_after_cm']):>7} {_fmt(g['error_localized_max_cm']):>7} "
                     f"{'YES' if g['wrong_pose_held'] else '-':>5}")
    for impl in sorted({r["job"]["impl"] for r in results}):
        rows = [r["generated"] for r in results if r["job"]["impl"] == impl]
        ok = [g for g in rows if g["success"]]
        cycles = [g["cycles_to_localize"] for g in ok]
        errors = [g["error_after_cm"] for g in ok]
        lines.append(f"{impl}: success {len(ok)}/{len(rows)} ({100 * len(ok) / len(rows):.0f} %, goal >= 95 %), "
                     f"wrong pose held {sum(g['wrong_pose_held'] for g in rows)}/{len(rows)} (goal 0); successful runs: "
                     f"{_fmt(float(np.mean(cycles)) if cycles else None)} cycles to localize, "
                     f"{_fmt(float(np.mean(errors)) if errors else None, 2)} cm after")
    return lines


def figure(results: list[dict]):
    """Per floor and implementation: success share and wrong-pose share (bars), cycles to localize."""
    from scenarios import plotting
    fig, (a, b) = plotting.figure(1, 2, height_in=2.8)
    floors = list(dict.fromkeys(r["job"]["floor"] for r in results))
    impls = sorted({r["job"]["impl"] for r in results})
    width = 0.8 / max(1, len(impls))
    for k, impl in enumerate(impls):
        colour = plotting.OURS if impl == "thesis" else plotting.THIRD
        share, wrong, cycles = [], [], []
        for f in floors:
            rows = [r["generated"] for r in results if r["job"]["floor"] == f and r["job"]["impl"] == impl]
            share.append(100 * sum(g["success"] for g in rows) / len(rows) if rows else np.nan)
            wrong.append(100 * sum(g["wrong_pose_held"] for g in rows) / len(rows) if rows else np.nan)
            c = [g["cycles_to_localize"] for g in rows if g["success"]]
            cycles.append(float(np.mean(c)) if c else np.nan)
        x = np.arange(len(floors)) + (k - (len(impls) - 1) / 2) * width
        a.bar(x, share, width, color=colour, label=f"{impl} success")
        a.bar(x, wrong, width * 0.4, color="#c02020", label="wrong pose held" if k == 0 else None)
        b.bar(x, cycles, width, color=colour, label=impl)
    for ax in (a, b):
        ax.set_xticks(np.arange(len(floors)), [f.replace("floor_", "") for f in floors], rotation=45, ha="right")
    a.axhline(95, color="#888888", linewidth=0.8, linestyle="--")
    a.set_ylabel("% of runs")
    a.set_ylim(0, 105)
    b.set_ylabel("cycles to localize (successful runs)")
    a.legend(loc="lower left")
    fig.suptitle("Global localization on generated floors, default parameters")
    return fig


def main(argv: list[str]) -> int:
    from scenarios.experiments import check_jobs, parse_params, run_all
    parser = argparse.ArgumentParser(prog=f"simrob experiment {NAME}", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("name", choices=[NAME])
    parser.add_argument("--floors", type=int, default=10, help="generated floors (floor seeds 0..N-1)")
    parser.add_argument("--seeds", type=int, default=3, help="runs per floor and implementation (seeds 1..N)")
    parser.add_argument("--impl", choices=("thesis", "amcl"), default=None, help="one implementation (default both)")
    parser.add_argument("--sizes", default=",".join(f"{w:g}x{h:g}" for w, h in floorgen.SIZES_M),
                        help="floor sizes WxD in metres, cycled over the floors")
    parser.add_argument("--jobs", type=int, default=1, help="parallel processes")
    parser.add_argument("--json", action="store_true", help="print every run's metrics as JSON")
    parser.add_argument("--png", type=Path, default=None, help="write the figure (PNG) here")
    parser.add_argument("--out", type=Path, default=Path(os.getcwd()) / "runs" / "experiments" / "floors",
                        help="where the generated floors are written")
    parser.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                        help="set a [roles.localizer] parameter in every run (TOML value)")
    args = parser.parse_args(argv)
    if args.floors < 1 or args.seeds < 1 or args.jobs < 1:
        parser.error("--floors, --seeds and --jobs must be at least 1")
    try:
        sizes = parse_sizes(args.sizes)
        overrides = parse_params(args.param)
    except ValueError as error:
        parser.error(str(error))
    floors = floor_scenarios(args.floors, sizes, args.out)
    impls = (args.impl,) if args.impl else ("thesis", "amcl")
    jobs = make_jobs(floors, args.seeds, impls, overrides)
    check_jobs(jobs)
    results = run_all(jobs, args.jobs, progress=not args.json and sys.stderr.isatty())
    for r in results:
        r["generated"] = outcome(r.pop("series"))
        r["job"] = {k: v for k, v in r["job"].items() if k != "series"}
    if args.json:
        print(json.dumps([{k: r[k] for k in ("job", "metrics", "generated")} for r in results], indent=2))
    else:
        print(f"experiment {NAME}: {args.floors} floors x {args.seeds} seeds, {', '.join(impls)}, "
              f"localized rule: {overrides.get('localized_rule', 'calibrated')}")
        print("\n".join(report(results)))
    if args.png is not None:
        from scenarios import plotting
        plotting.save(figure(results), args.png)
        if not args.json:
            print(f"PNG: {args.png}")
    return 0

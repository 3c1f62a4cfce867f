"""Localizer throughput on the Trinity plan: simulated beams/s of the range table against the plain
vectorised ray–segment cast, and full filter updates/s (motion + sensor update + resampling) of both
implementations at 100, 500, 1,000 and 5,000 particles, all measured in one run.

`simrob bench localizer [--json] [--particles N ...]`. A beam is one ray of one sonar of one particle
(Trinity: 16 sonars x 5 rays).
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from types import MappingProxyType, SimpleNamespace

import numpy as np

from bus.r250 import R250
from localizer.config import parse_config
from localizer.mcl import ThesisMCL
from localizer.amcl import AMCL
from localizer.motion import Kinematics
from localizer.sensor_model import SensorLayout, SensorModel
from maps.scenario import load_maps

TRINITY = Path(__file__).resolve().parents[1] / "scenarios" / "trinity"
ROBOT = SimpleNamespace(kind="ackermann", encoder_error_rel=0.10, steer_encoder_error_rel=0.10)  # Trinity's
SIZES = (100, 500, 1000, 5000)


def _plan():
    sc = SimpleNamespace(path=TRINITY / "scenario.toml", resolve=lambda rel: (TRINITY / rel).resolve(),
                         section=lambda name: MappingProxyType({}))
    return load_maps(sc, {"plan": "plan.dxf", "clearance_m": 0.03, "wall_thickness_m": 0.02}).plan


def _best_rate(count: int, run, min_s: float = 0.3) -> float:
    """count / seconds of the fastest of repeated calls (at least 3, at least min_s in all)."""
    best, spent, calls = math.inf, 0.0, 0
    while calls < 3 or spent < min_s:
        t0 = time.perf_counter()
        run()
        dt = time.perf_counter() - t0
        best, spent, calls = min(best, dt), spent + dt, calls + 1
    return count / best


def measure(sizes=SIZES) -> dict:
    plan = _plan()
    layout = SensorLayout.ring(16, 0.03)
    t0 = time.perf_counter()
    table = SensorModel(plan.segments_m, plan.bounds_m, layout, "table")
    build_s = time.perf_counter() - t0
    exact = SensorModel(plan.segments_m, plan.bounds_m, layout, "exact")
    rng = R250(7)
    readings = exact.simulate(np.array([[1.15, 0.68, math.pi / 2]]))[0]
    kin = Kinematics("ackermann", wheelbase_m=0.06)
    encoders = {"speed_mps": 0.085, "steer_rad": 0.1}
    rows = []
    for n in sizes:
        xy = plan.sample_free(rng, n)
        poses = np.column_stack([xy, np.asarray(rng.uniform_array(n)) * 2 * math.pi])
        beams = n * table.n_rays
        row = {"particles": n, "beams": beams,
               "table_beams_per_s": _best_rate(beams, lambda: table.rays(poses)),
               "exact_beams_per_s": _best_rate(beams, lambda: exact.rays(poses), min_s=0.1)}
        for name, model in (("thesis", table), ("thesis_exact", exact), ("amcl", table)):
            given = parse_config("bench", {"particles": n, "min_particles": min(100, n), "localized_rule": "thesis"},
                                 "amcl" if name == "amcl" else "thesis")
            config = given.resolved(ROBOT, plan.bounds_m)
            if name == "amcl":
                f = AMCL(model, plan, kin, config, R250(3))
            else:
                f = ThesisMCL(model, plan.free_grid, plan.inside_grid, kin, config.mcl_params(), R250(3))
            f.init_uniform()

            def cycle(f=f):
                f.motion(encoders, 0.05)
                f.update(readings)
            row[f"{name}_updates_per_s"] = _best_rate(1, cycle, min_s=0.1 if name == "thesis_exact" else 0.3)
        row["speedup"] = row["table_beams_per_s"] / row["exact_beams_per_s"]
        rows.append(row)
    return {"map": "trinity", "segments": int(plan.segments_m.shape[0]), "rays_per_particle": table.n_rays,
            "table": {"cell_m": table.table.cell_m, "n_theta": table.table.n_theta,
                      "shape": list(table.table.table.shape), "memory_bytes": table.memory_bytes, "build_s": build_s},
            "rows": rows}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="simrob bench localizer", description=__doc__)
    parser.add_argument("--json", action="store_true", help="print the numbers as JSON")
    parser.add_argument("--png", type=Path, default=None, help="also draw the numbers as a PNG figure here")
    parser.add_argument("--particles", type=int, nargs="+", default=list(SIZES), help="particle counts")
    args = parser.parse_args(argv)
    result = measure(tuple(args.particles))
    if args.png is not None:
        from bench.figures import write
        write("localizer", result, args.png)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    t = result["table"]
    print(f"Trinity plan: {result['segments']} segments, {result['rays_per_particle']} beams per particle")
    print(f"range table {t['shape']} ({t['cell_m'] * 100:g} cm, {t['n_theta']} angles): "
          f"{t['memory_bytes'] / 1e6:.1f} MB, built in {t['build_s']:.2f} s")
    print(f"{'particles':>9} {'table Mbeam/s':>14} {'exact Mbeam/s':>14} {'x':>6} "
          f"{'thesis upd/s':>13} {'thesis exact':>13} {'amcl upd/s':>11}")
    for r in result["rows"]:
        print(f"{r['particles']:>9} {r['table_beams_per_s'] / 1e6:>14.2f} {r['exact_beams_per_s'] / 1e6:>14.2f} "
              f"{r['speedup']:>6.1f} {r['thesis_updates_per_s']:>13.1f} {r['thesis_exact_updates_per_s']:>13.1f} "
              f"{r['amcl_updates_per_s']:>11.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""`simrob bench detmath`: values per second of bus.detmath's array functions beside numpy's own (libm/SIMD) ones.

numpy's functions are the baseline of the same run (they are what detmath replaces, and they are not
CPU-independent); the ratio detmath/numpy says what determinism costs. Arrays of `--n` values (default
1 M), best of `--repeats`. `sincos` counts angles whose sine and cosine are both computed (numpy: np.sin
and np.cos); `sin+cos` is detmath.sin and detmath.cos called apart, what sincos replaces.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from bus import detmath
from bus.r250 import R250


def _best_rate(fn, args, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        fn(*args)
        best = min(best, time.perf_counter() - started)
    return args[0].size / best


def measure(n: int, repeats: int) -> list[dict]:
    u = R250(2026).uniform_array(2 * n)
    angle = -10.0 + 20.0 * u[:n]
    positive = 1e-3 + 10.0 * u[n:]
    cases = [("sin", detmath.sin, np.sin, (angle,)), ("cos", detmath.cos, np.cos, (angle,)),
             ("sincos", detmath.sincos, lambda a: (np.sin(a), np.cos(a)), (angle,)),
             ("sin+cos", lambda a: (detmath.sin(a), detmath.cos(a)), lambda a: (np.sin(a), np.cos(a)), (angle,)),
             ("log", detmath.log, np.log, (positive,)), ("exp", detmath.exp, np.exp, (angle,)),
             ("atan2", detmath.atan2, np.arctan2, (angle, angle[::-1].copy()))]
    rows = []
    with np.errstate(all="ignore"):
        for name, ours, theirs, args in cases:
            mine, base = _best_rate(ours, args, repeats), _best_rate(theirs, args, repeats)
            rows.append({"function": name, "detmath_values_per_s": mine, "numpy_values_per_s": base,
                         "detmath_over_numpy": mine / base})
    return rows


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="simrob bench detmath", description=__doc__)
    parser.add_argument("--n", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rows = measure(args.n, args.repeats)
    if args.json:
        print(json.dumps({"n": args.n, "functions": rows}))
        return 0
    print(f"bus.detmath on arrays of {args.n} float64 values (best of {args.repeats})")
    print(f"  {'function':<8}{'detmath M/s':>12}{'numpy M/s':>11}{'ratio':>8}")
    for r in rows:
        print(f"  {r['function']:<8}{r['detmath_values_per_s'] / 1e6:>12.1f}{r['numpy_values_per_s'] / 1e6:>11.1f}"
              f"{r['detmath_over_numpy']:>7.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""R250 throughput: vectorised words and normals against a plain scalar generator, measured in one run.

`simrob bench r250 [--json] [--words N] [--normals N]`. The baseline is a 250-word ring with one
XOR per word and the polar method one candidate at a time, in plain Python; the bench first checks
that it produces the same numbers as `bus.r250.R250`.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import math
import time
from collections.abc import Callable

import numpy as np

from bus import detmath
from bus.r250 import RING, R250

SEED = 2026


class ScalarR250:
    """The plain generator: one XOR per word on a 250-word ring, scalar uniforms and polar normals."""

    def __init__(self, rng: R250) -> None:
        self.ring = rng.state()["ring"]
        self.index = 0

    def next_word(self) -> int:
        j = self.index
        word = self.ring[j] ^ self.ring[(j + 147) % RING]
        self.ring[j] = word
        self.index = (j + 1) % RING
        return word

    def uniform(self) -> float:
        return ((self.next_word() >> 5) * 67108864.0 + (self.next_word() >> 6)) / 9007199254740992.0

    def normal_pair(self) -> tuple[float, float]:
        while True:
            u = 2.0 * self.uniform() - 1.0
            v = 2.0 * self.uniform() - 1.0
            s = u * u + v * v
            if 0.0 < s < 1.0:
                f = math.sqrt(-2.0 * detmath.log(s) / s)
                return u * f, v * f


def _rate(count: int, run: Callable[[], object], repeats: int = 3) -> float:
    """Items per second, best of `repeats` runs."""
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return count / best


def _check_baseline() -> None:
    reference = ScalarR250(R250(SEED))
    rng = R250(SEED)
    if [reference.next_word() for _ in range(5000)] != rng.words(5000).tolist():
        raise RuntimeError("the scalar baseline's words differ from R250's")
    pairs = [v for _ in range(500) for v in reference.normal_pair()]
    if not np.array_equal(pairs, rng.normal_array(1000)):
        raise RuntimeError("the scalar baseline's normals differ from R250's")


def measure(n_words: int, n_normals: int) -> dict:
    """Rates (items/s) and ratios of the vectorised and scalar paths."""
    _check_baseline()
    rng = R250(SEED)
    scalar = ScalarR250(R250(SEED))
    n_scalar_words = max(1, n_words // 20)
    n_scalar_normals = max(2, n_normals // 20)
    result = {
        "words_per_s": _rate(n_words, lambda: rng.words(n_words)),
        "scalar_words_per_s": _rate(n_scalar_words, lambda: [scalar.next_word() for _ in range(n_scalar_words)]),
        "api_next_word_per_s": _rate(n_scalar_words, lambda: [rng.next_word() for _ in range(n_scalar_words)]),
        "normals_per_s": _rate(n_normals, lambda: rng.normal_array(n_normals)),
        "scalar_normals_per_s": _rate(n_scalar_normals, lambda: [scalar.normal_pair() for _ in range(n_scalar_normals // 2)]),
        "api_normal_per_s": _rate(n_scalar_normals, lambda: [rng.normal() for _ in range(n_scalar_normals)]),
        "uniforms_per_s": _rate(n_normals, lambda: rng.uniform_array(n_normals)),
        "construct_per_s": _rate(200, lambda: [R250(s) for s in range(200)]),
    }
    result["words_ratio"] = result["words_per_s"] / result["scalar_words_per_s"]
    result["normals_ratio"] = result["normals_per_s"] / result["scalar_normals_per_s"]
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="simrob bench r250", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--words", type=int, default=4_000_000, help="words per vectorised draw")
    parser.add_argument("--png", type=Path, default=None, help="also draw the numbers as a PNG figure here")
    parser.add_argument("--normals", type=int, default=1_000_000, help="normals per vectorised draw")
    args = parser.parse_args(argv)
    if args.words < 1 or args.normals < 2:
        parser.error("--words must be >= 1 and --normals >= 2")
    result = measure(args.words, args.normals)
    if args.png is not None:
        from bench.figures import write
        write("r250", result, args.png)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"words    vectorised {result['words_per_s'] / 1e6:8.2f} M/s   scalar ring {result['scalar_words_per_s'] / 1e6:6.2f} M/s"
          f"   ratio {result['words_ratio']:6.1f}x   (R250.next_word {result['api_next_word_per_s'] / 1e6:.2f} M/s)")
    print(f"normals  vectorised {result['normals_per_s'] / 1e6:8.2f} M/s   scalar polar {result['scalar_normals_per_s'] / 1e6:5.2f} M/s"
          f"   ratio {result['normals_ratio']:6.1f}x   (R250.normal {result['api_normal_per_s'] / 1e6:.2f} M/s)")
    print(f"uniforms vectorised {result['uniforms_per_s'] / 1e6:8.2f} M/s   new generator {result['construct_per_s']:.0f}/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

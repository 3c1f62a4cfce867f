"""Writes tests/data/wire_golden.json: the wire protocol's golden vectors (docs/wire-protocol.md), made by today's
Python code, for a participant in any language to check its codec, R250 and detmath against.

Values are written in a typed JSON form, so a reader in any language knows exactly what to build:
{"nil": null}, {"bool": b}, {"int": n}, {"float": "<hex float>"}, {"str": s}, {"bin": "<hex>"},
{"array": [typed, ...]}, {"map": [[key, typed], ...]} (keys in any order), and
{"ndarray": {"dtype": "<f8", "shape": [2, 3], "data": "<hex of little-endian bytes>"}}.
Floats as hex floats (Python float.hex, C99 %a) carry their exact bits.
"""
from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from bus import detmath  # noqa: E402
from bus.codec import Envelope, encode_value  # noqa: E402
from bus.fingerprint import GENESIS, fold  # noqa: E402
from bus.messages import Done, Grant  # noqa: E402
from bus.r250 import R250, stream_for, stream_seed  # noqa: E402

OUT = Path(__file__).with_name("wire_golden.json")
BULK = 1_000_000  # words, normals and detmath arguments behind each SHA-256


def typed(value):
    """A Python blackboard value -> its typed JSON form."""
    if value is None:
        return {"nil": None}
    if isinstance(value, bool):
        return {"bool": value}
    if isinstance(value, int):
        return {"int": value}
    if isinstance(value, float):
        return {"float": value.hex()}
    if isinstance(value, str):
        return {"str": value}
    if isinstance(value, bytes):
        return {"bin": value.hex()}
    if isinstance(value, np.ndarray):
        little = np.ascontiguousarray(value, dtype=value.dtype.newbyteorder("<"))
        return {"ndarray": {"dtype": little.dtype.str, "shape": list(little.shape), "data": little.tobytes().hex()}}
    if isinstance(value, (list, tuple)):
        return {"array": [typed(v) for v in value]}
    if isinstance(value, dict):
        return {"map": [[k, typed(v)] for k, v in value.items()]}
    raise TypeError(type(value))


def value_cases() -> list[tuple[str, object]]:
    """Values that exercise every width of every msgpack type the codec emits."""
    return [
        ("nil", None), ("true", True), ("false", False),
        ("int_0", 0), ("int_127", 127), ("int_128", 128), ("int_255", 255), ("int_256", 256),
        ("int_65535", 65535), ("int_65536", 65536), ("int_2p32", 2**32), ("int_u64_max", 2**64 - 1),
        ("int_m1", -1), ("int_m32", -32), ("int_m33", -33), ("int_m128", -128), ("int_m129", -129),
        ("int_m32768", -32768), ("int_m32769", -32769), ("int_m2p31", -2**31), ("int_m2p31_1", -2**31 - 1),
        ("int_i64_min", -2**63),
        ("float_1_5", 1.5), ("float_0_1", 0.1), ("float_m0", -0.0), ("float_inf", float("inf")),
        ("float_tiny", 5e-324), ("float_big", 1.7976931348623157e308),
        ("str_empty", ""), ("str_fix", "alpha/count"), ("str_31", "x" * 31), ("str_32", "y" * 32),
        ("str_256", "z" * 256), ("str_utf8", "ação"),
        ("bin_empty", b""), ("bin_3", b"\x00\x01\xff"), ("bin_256", bytes(range(256))),
        ("array_empty", []), ("array_mixed", [1, -2, 2.5, "s", None, True]), ("array_16", list(range(16))),
        ("map_empty", {}), ("map_sorted", {"zeta": 1, "alpha": 2, "Beta": 3, "a": 4, "ab": 5, "é": 6}),
        ("map_16", {f"k{i:02d}": i for i in range(16)}),
        ("nested", {"pose": [1.0, 2.0, 0.5], "meta": {"n": 3, "ok": False}, "tags": [{"b": 1, "a": 2}]}),
        ("nd_f8_2x3", np.arange(6, dtype=np.float64).reshape(2, 3) / 3.0),
        ("nd_f8_empty", np.zeros((0, 3), dtype=np.float64)),
        ("nd_f8_scalar", np.array(2.5)),
        ("nd_f4", np.array([1.5, -2.25], dtype=np.float32)),
        ("nd_i8", np.array([-1, 2**40], dtype=np.int64)),
        ("nd_i4_big_endian", np.array([1, -2, 3], dtype=">i4")),
        ("nd_u1", np.array([0, 255, 7], dtype=np.uint8)),
        ("nd_u4", np.array([1, 2**32 - 1], dtype=np.uint32)),
        ("nd_u2_fixext", np.array([1, 2, 3], dtype=np.uint16)),
        ("nd_b1", np.array([True, False, True])),
        ("nd_c16", np.array([1 + 2j], dtype=np.complex128)),
        ("nd_f8_big", np.linspace(0.0, 1.0, 40)),
    ]


def values() -> list[dict]:
    return [{"name": name, "value": typed(v), "hex": encode_value(v).hex()} for name, v in value_cases()]


def envelopes() -> list[dict]:
    cases = [(0, "alpha", 1, {"count": 42, "draw": 17, "u": 0.25}),
             (7, "world", 3, {"pose": np.array([1.0, -2.0, 0.5]), "t": 0.7}),
             (2**33, "beta", 2**17, None)]
    return [{"tick": t, "owner": o, "seq": s, "v": typed(v), "hex": Envelope(t, o, s, v).encode().hex()}
            for t, o, s, v in cases]


def messages() -> list[dict]:
    grant = Grant(5, 500_000_000, ("alpha", "beta"), 4, {"alpha/count": 5}, {"alpha/count": 5, "beta/count": 4},
                  bytes(range(32)), False, {"director": [{"action": "goal", "x_m": 1.5}]})
    final = Grant(10, 1_000_000_000, (), 9, {}, {"alpha/count": 10}, bytes(32), True)
    hello = Done("alpha", -1, {}, 0, (), impl="", extra={"resumed_at": -1, "instance": "0" * 32})
    done = Done("watch", 3, {"watch/seen": (2, bytes(range(32)))}, None, ("alpha/count",), 1, 2, "rust:watch",
                {}, checkpoint=Envelope(3, "watch", 4, {"tick": 3}).encode())
    unchanged = Done("watch", 4, {}, 5, ("alpha/count",), 1, 2, "rust:watch", {}, checkpoint_since=3)
    out = []
    for name, msg in (("grant", grant), ("grant_final", final), ("hello", hello), ("done_checkpoint_since", unchanged),
                      ("done_with_checkpoint", done)):
        out.append({"name": name, "hex": msg.encode().hex()})
    return out


def fingerprint() -> dict:
    digests = {"beta/count": hashlib.sha256(b"b").digest(), "alpha/count": hashlib.sha256(b"a").digest()}
    after0 = fold(GENESIS, 0, digests)
    return {"genesis": GENESIS.hex(), "tick": 0, "digests": {k: v.hex() for k, v in digests.items()},
            "after": after0.hex(), "after_empty_tick_1": fold(after0, 1, {}).hex()}


def sha256_le(array: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<")).tobytes()).hexdigest()


def r250_cases() -> list[dict]:
    """Per (run seed, role): the stream seed, then from a fresh stream, in this order: 8 words, 3 uniforms,
    3 normals(0, 1), 1 normal(10, 2), 5 integers in [0, 100), and the state after that."""
    out = []
    for run_seed, role in ((1, "alpha"), (42, "watch"), (0, "localizer"), (2**63 + 5, "ação")):
        rng = stream_for(run_seed, role)
        words = rng.words(8).tolist()
        uniforms = [rng.uniform() for _ in range(3)]
        normals = [rng.normal() for _ in range(3)]
        shifted = rng.normal(10.0, 2.0)
        ints = rng.integers(5, 100).tolist()
        state = rng.state()
        out.append({"run_seed": run_seed, "role": role, "stream_seed": stream_seed(run_seed, role),
                    "words": words, "uniforms": [u.hex() for u in uniforms], "normals": [z.hex() for z in normals],
                    "normal_10_2": shifted.hex(), "integers_100": ints,
                    "state_ring_first": state["ring"][:4], "state_spare": None if state["spare"] is None
                    else state["spare"].hex()})
    return out


def r250_bulk() -> dict:
    """SHA-256 of the first BULK words (uint32 LE), and of the first BULK normals (float64 LE) of another
    fresh stream, both for R250(stream_seed(7, "bulk"))."""
    seed = stream_seed(7, "bulk")
    return {"seed": seed, "count": BULK, "words_sha256": sha256_le(R250(seed).words(BULK)),
            "normals_sha256": sha256_le(R250(seed).normal_array(BULK))}


SPECIAL = [0.0, -0.0, 1.0, -1.0, 0.5, 2.0, 1e-310, 5e-324, 1e-300, 1e300, 709.78, 709.79, -745.2, -745.13,
           3.141592653589793, 1.5707963267948966, 0.7853981633974483, 1e6, 1.7e6, 3e7, 1e22,
           float("inf"), float("-inf"), float("nan")]


def bulk_args(seed: int, low: float, high: float) -> np.ndarray:
    """BULK arguments low + (high - low) * u from R250(seed)'s uniforms."""
    return low + (high - low) * R250(seed).uniform_array(BULK)


DETMATH_BULK = {"exp": (-30.0, 30.0), "log": (0.0, 1e6), "sin": (-100.0, 100.0), "cos": (-100.0, 100.0),
                "wrap_angle": (-1000.0, 1000.0)}


def hexes(array) -> list[str]:
    return [float(v).hex() for v in np.asarray(array, dtype=np.float64).ravel()]


def detmath_cases() -> dict:
    out: dict = {"unary": {}, "atan2": {}, "bulk": {}}
    args = np.array(SPECIAL, dtype=np.float64)
    for name in ("exp", "log", "sin", "cos", "wrap_angle"):
        out["unary"][name] = {"x": hexes(args), "y": hexes(getattr(detmath, name)(args))}
    ys = np.array([0.0, -0.0, 1.0, -1.0, 1.0, -1.0, 3.0, 1e-20, 1e300, float("inf"), float("-inf"), 2.5, float("nan")])
    xs = np.array([-0.0, -0.0, 0.0, 2.0, -2.0, -1e-300, float("inf"), -1.0, 1e-10, float("-inf"), 3.0, -7.0, 1.0])
    out["atan2"] = {"y": hexes(ys), "x": hexes(xs), "z": hexes(detmath.atan2(ys, xs))}
    for index, (name, (low, high)) in enumerate(DETMATH_BULK.items()):
        seed = stream_seed(index, f"detmath.{name}")
        out["bulk"][name] = {"seed": seed, "low": low.hex(), "high": high.hex(), "count": BULK,
                             "sha256": sha256_le(getattr(detmath, name)(bulk_args(seed, low, high)))}
    seed_y, seed_x = stream_seed(0, "detmath.atan2.y"), stream_seed(0, "detmath.atan2.x")
    z = detmath.atan2(bulk_args(seed_y, -10.0, 10.0), bulk_args(seed_x, -10.0, 10.0))
    out["bulk"]["atan2"] = {"seed_y": seed_y, "seed_x": seed_x, "low": (-10.0).hex(), "high": (10.0).hex(),
                            "count": BULK, "sha256": sha256_le(z)}
    return out


def golden() -> dict:
    return {"format": "simrob.wire_golden/1", "values": values(), "envelopes": envelopes(), "messages": messages(),
            "fingerprint": fingerprint(), "r250": r250_cases(), "r250_bulk": r250_bulk(), "detmath": detmath_cases()}


if __name__ == "__main__":
    OUT.write_text(json.dumps(golden(), indent=1) + "\n")
    print(f"wrote {OUT}")

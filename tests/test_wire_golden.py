"""Today's codec, messages, fingerprint, R250 and detmath against the language-neutral golden vectors
(tests/data/wire_golden.json, docs/wire-protocol.md): a change of any bit on the wire shows here."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from bus import detmath
from bus.codec import Envelope, decode_value, encode_value
from bus.fingerprint import GENESIS, fold
from bus.messages import Done, Grant
from bus.r250 import R250, stream_for, stream_seed
from tests.data.make_wire_golden import DETMATH_BULK, bulk_args, sha256_le

GOLDEN = json.loads((Path(__file__).parent / "data" / "wire_golden.json").read_text())


def build(typed):
    """Typed JSON (see tests/data/make_wire_golden.py) -> the Python value."""
    (kind, body), = typed.items()
    if kind == "nil":
        return None
    if kind in ("bool", "int", "str"):
        return body
    if kind == "float":
        return float.fromhex(body)
    if kind == "bin":
        return bytes.fromhex(body)
    if kind == "array":
        return [build(v) for v in body]
    if kind == "map":
        return {k: build(v) for k, v in body}
    if kind == "ndarray":
        return np.frombuffer(bytes.fromhex(body["data"]), dtype=np.dtype(body["dtype"])).reshape(body["shape"])
    raise ValueError(kind)


def canonical(value):
    """The value as a reader gets it back: maps in sorted key order, arrays little-endian."""
    if isinstance(value, dict):
        return {k: canonical(value[k]) for k in sorted(value)}
    if isinstance(value, list):
        return [canonical(v) for v in value]
    if isinstance(value, np.ndarray):
        return np.ascontiguousarray(value, dtype=value.dtype.newbyteorder("<"))
    return value


def same(a, b) -> bool:
    """Equal values, floats by their bits, arrays by dtype, shape and bytes."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and a.shape == b.shape and a.tobytes() == b.tobytes())
    if isinstance(a, float) and isinstance(b, float):
        return a.hex() == b.hex() or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return list(a) == list(b) and all(same(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


@pytest.mark.parametrize("case", GOLDEN["values"], ids=lambda c: c["name"])
def test_value_bytes_are_canonical(case):
    value = build(case["value"])
    assert encode_value(value).hex() == case["hex"]
    decoded = decode_value(bytes.fromhex(case["hex"]))
    assert same(decoded, canonical(value))
    assert encode_value(decoded).hex() == case["hex"]  # decode then encode is the identity on canonical bytes


def test_map_keys_go_in_code_point_order():
    case = next(c for c in GOLDEN["values"] if c["name"] == "map_sorted")
    assert list(decode_value(bytes.fromhex(case["hex"]))) == ["Beta", "a", "ab", "alpha", "zeta", "é"]


@pytest.mark.parametrize("case", GOLDEN["envelopes"], ids=lambda c: c["owner"])
def test_envelope_bytes(case):
    envelope = Envelope(case["tick"], case["owner"], case["seq"], build(case["v"]))
    assert envelope.encode().hex() == case["hex"]
    back = Envelope.decode(bytes.fromhex(case["hex"]))
    assert (back.tick, back.owner, back.seq) == (case["tick"], case["owner"], case["seq"])


def test_messages_decode_and_encode_back_to_the_same_bytes():
    kinds = {"grant": Grant, "grant_final": Grant, "hello": Done, "done_checkpoint_since": Done,
             "done_with_checkpoint": Done}
    for case in GOLDEN["messages"]:
        data = bytes.fromhex(case["hex"])
        assert kinds[case["name"]].decode(data).encode() == data, case["name"]
    done = Done.decode(bytes.fromhex(GOLDEN["messages"][-1]["hex"]))
    assert Envelope.decode(done.checkpoint).owner == "watch"


def test_fingerprint_chain():
    fp = GOLDEN["fingerprint"]
    assert GENESIS.hex() == fp["genesis"]
    after = fold(GENESIS, fp["tick"], {k: bytes.fromhex(v) for k, v in fp["digests"].items()})
    assert after.hex() == fp["after"]
    assert fold(after, 1, {}).hex() == fp["after_empty_tick_1"]


@pytest.mark.parametrize("case", GOLDEN["r250"], ids=lambda c: f"{c['run_seed']}-{c['role']}")
def test_r250_stream(case):
    assert stream_seed(case["run_seed"], case["role"]) == case["stream_seed"]
    rng = stream_for(case["run_seed"], case["role"])
    assert rng.words(8).tolist() == case["words"]
    assert [rng.uniform().hex() for _ in range(3)] == case["uniforms"]
    assert [rng.normal().hex() for _ in range(3)] == case["normals"]
    assert rng.normal(10.0, 2.0).hex() == case["normal_10_2"]
    assert rng.integers(5, 100).tolist() == case["integers_100"]
    state = rng.state()
    assert state["ring"][:4] == case["state_ring_first"]
    assert (None if state["spare"] is None else state["spare"].hex()) == case["state_spare"]


def test_r250_million_words_and_normals():
    bulk = GOLDEN["r250_bulk"]
    assert sha256_le(R250(bulk["seed"]).words(bulk["count"])) == bulk["words_sha256"]
    assert sha256_le(R250(bulk["seed"]).normal_array(bulk["count"])) == bulk["normals_sha256"]


@pytest.mark.parametrize("name", ["exp", "log", "sin", "cos", "wrap_angle"])
def test_detmath_special_arguments(name):
    case = GOLDEN["detmath"]["unary"][name]
    x = np.array([float.fromhex(v) for v in case["x"]])
    assert [float(v).hex() for v in getattr(detmath, name)(x)] == case["y"]
    assert [getattr(detmath, name)(float(v)).hex() for v in x] == case["y"]  # scalars: the same bits


def test_detmath_atan2_special_arguments():
    case = GOLDEN["detmath"]["atan2"]
    y = np.array([float.fromhex(v) for v in case["y"]])
    x = np.array([float.fromhex(v) for v in case["x"]])
    assert [float(v).hex() for v in detmath.atan2(y, x)] == case["z"]


@pytest.mark.parametrize("name", sorted(DETMATH_BULK))
def test_detmath_million_arguments(name):
    case = GOLDEN["detmath"]["bulk"][name]
    args = bulk_args(case["seed"], float.fromhex(case["low"]), float.fromhex(case["high"]))
    assert sha256_le(getattr(detmath, name)(args)) == case["sha256"]


def test_detmath_atan2_million_arguments():
    case = GOLDEN["detmath"]["bulk"]["atan2"]
    low, high = float.fromhex(case["low"]), float.fromhex(case["high"])
    z = detmath.atan2(bulk_args(case["seed_y"], low, high), bulk_args(case["seed_x"], low, high))
    assert sha256_le(z) == case["sha256"]

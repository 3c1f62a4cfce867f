"""Canonical msgpack encoding of blackboard values and envelopes `{tick, owner, seq, v}`.

Canonical means the same value always gives the same bytes: map keys are sorted, floats are
always float64, tuples travel as lists, numpy arrays as extension type 1 holding
`[dtype string with byte order, shape, raw little-endian bytes]`, numpy scalars as plain numbers.
"""
from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

NDARRAY_EXT = 1
_ALLOWED_KINDS = "biufc"  # bool, int, uint, float, complex
_PLAIN = frozenset({int, float, str, bool, bytes, type(None)})
_STR_ONLY = frozenset({str})


class CodecError(ValueError):
    """Bytes that are not a valid envelope, or a value that has no canonical encoding."""


def _canonical(value: Any, path: str = "v") -> Any:
    kind = type(value)  # exact built-in containers first (the common case), the same output as below
    if kind in _PLAIN:
        return value
    if kind is dict and set(map(type, value)) <= _STR_ONLY:
        return {k: (item if type(item) in _PLAIN else _canonical(item, f"{path}.{k}"))
                for k, item in sorted(value.items())}
    if kind is list or kind is tuple:
        return [item if type(item) in _PLAIN else _canonical(item, f"{path}[{i}]") for i, item in enumerate(value)]
    if value is None or isinstance(value, (bool, str, bytes)):
        return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return value
    if isinstance(value, np.generic):
        return _canonical(value.item(), path)
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in _ALLOWED_KINDS:
            raise CodecError(f"{path}: numpy dtype {value.dtype} cannot be encoded; use a numeric dtype")
        array = np.ascontiguousarray(value, dtype=value.dtype.newbyteorder("<"))
        return msgpack.ExtType(NDARRAY_EXT, _ndarray_header(array.dtype.str, array.shape) + array.tobytes())
    if isinstance(value, (list, tuple)):
        if all(type(item) in _PLAIN for item in value):  # fast path: msgpack encodes these canonically
            return list(value)
        return [_canonical(item, f"{path}[{i}]") for i, item in enumerate(value)]
    if isinstance(value, dict):
        for k in value:
            if not isinstance(k, str):
                raise CodecError(f"{path}: map key {k!r} is not a string; only string keys are canonical")
        if all(type(item) in _PLAIN for item in value.values()):  # fast path: only the order to fix
            return {k: value[k] for k in sorted(value)}
        return {k: _canonical(value[k], f"{path}.{k}") for k in sorted(value)}
    raise CodecError(f"{path}: a {type(value).__name__} cannot travel on the blackboard; "
                     "use numbers, strings, bytes, lists, str-keyed dicts or numpy arrays")


@functools.lru_cache(maxsize=256)
def _ndarray_header(dtype: str, shape: tuple[int, ...]) -> bytes:
    """The msgpack `[dtype, shape]` that starts an ndarray extension (the same few recur: kept)."""
    return msgpack.packb([dtype, list(shape)], use_bin_type=True)


def _ext_hook(code: int, data: bytes) -> Any:
    if code != NDARRAY_EXT:
        raise CodecError(f"unknown msgpack extension type {code}")
    unpacker = msgpack.Unpacker(raw=False)
    unpacker.feed(data)
    try:
        dtype_str, shape = unpacker.unpack()
        offset = unpacker.tell()
        dtype = np.dtype(dtype_str)
    except Exception as exc:  # noqa: BLE001 - any malformed header is a codec error
        raise CodecError(f"malformed ndarray header: {exc}") from exc
    if dtype.kind not in _ALLOWED_KINDS:
        raise CodecError(f"ndarray of dtype {dtype} is not allowed")
    count = int(np.prod(shape)) if shape else 1
    if len(data) - offset != count * dtype.itemsize:
        raise CodecError("ndarray payload size does not match its shape")
    array = np.frombuffer(data, dtype=dtype, offset=offset).reshape(shape)
    return array


def encode_value(value: Any) -> bytes:
    """A value -> its canonical bytes."""
    return msgpack.packb(_canonical(value), use_bin_type=True)


def decode_value(data: bytes) -> Any:
    """Canonical bytes -> the value; arrays come back read-only."""
    try:
        return msgpack.unpackb(data, raw=False, ext_hook=_ext_hook, strict_map_key=True)
    except CodecError:
        raise
    except Exception as exc:  # noqa: BLE001 - msgpack raises many types on garbage
        raise CodecError(f"not valid msgpack: {exc}") from exc


def _check_header(tick: Any, owner: Any, seq: Any) -> None:
    if not (isinstance(tick, int) and not isinstance(tick, bool) and tick >= 0):
        raise CodecError("envelope field tick must be a non-negative integer")
    if not (isinstance(seq, int) and not isinstance(seq, bool) and seq >= 1):
        raise CodecError("envelope field seq must be a positive integer")
    if not isinstance(owner, str):
        raise CodecError("envelope field owner must be a string")


@dataclass(frozen=True)
class Envelope:
    """One blackboard write: the tick it was made in, the writing role, its per-key sequence number."""

    tick: int
    owner: str
    seq: int
    v: Any

    def encode(self) -> bytes:
        return encode_value({"tick": self.tick, "owner": self.owner, "seq": self.seq, "v": self.v})

    @staticmethod
    def decode(data: bytes) -> "Envelope":
        """Bytes -> Envelope; raises CodecError for anything that is not a well-formed envelope."""
        obj = decode_value(data)
        if not isinstance(obj, dict) or set(obj) != {"tick", "owner", "seq", "v"}:
            raise CodecError("an envelope is a map with exactly the fields tick, owner, seq, v")
        _check_header(obj["tick"], obj["owner"], obj["seq"])
        return Envelope(obj["tick"], obj["owner"], obj["seq"], obj["v"])


def peek_envelope(data: bytes) -> tuple[int, str, int]:
    """(tick, owner, seq) of an envelope without decoding its value (for the recorder, which keeps bytes).

    The value is only skipped over, so its structure is checked but not its arrays' contents.
    """
    unpacker = msgpack.Unpacker(raw=False, strict_map_key=True)
    unpacker.feed(data)
    try:
        if unpacker.read_map_header() != 4:
            raise CodecError("an envelope is a map with exactly the fields tick, owner, seq, v")
        fields = {}
        for name in ("owner", "seq", "tick"):
            key = unpacker.unpack()
            if key != name:
                raise CodecError("an envelope is a map with exactly the fields tick, owner, seq, v")
            fields[name] = unpacker.unpack()
        if unpacker.unpack() != "v":
            raise CodecError("an envelope is a map with exactly the fields tick, owner, seq, v")
        unpacker.skip()
        if unpacker.tell() != len(data):
            raise CodecError("trailing bytes after the envelope")
    except CodecError:
        raise
    except Exception as exc:  # noqa: BLE001 - msgpack raises many types on garbage
        raise CodecError(f"not valid msgpack: {exc}") from exc
    _check_header(fields["tick"], fields["owner"], fields["seq"])
    return fields["tick"], fields["owner"], fields["seq"]


def digest(data: bytes) -> bytes:
    """SHA-256 of encoded bytes (32 bytes)."""
    return hashlib.sha256(data).digest()

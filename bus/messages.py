"""The clock protocol's messages (grant, hello, done) as canonical dicts, with strict decoding."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from bus.codec import CodecError, decode_value, encode_value

_EMPTY_CHECKPOINT = encode_value("checkpoint") + encode_value(b"")  # how an encoded done without one begins


def _int(obj: dict, name: str, minimum: int | None = None, optional: bool = False) -> int | None:
    value = obj.get(name)
    if value is None and optional:
        return None
    if not isinstance(value, int) or isinstance(value, bool) or (minimum is not None and value < minimum):
        raise CodecError(f"field {name!r} must be an integer" + (f" >= {minimum}" if minimum is not None else ""))
    return value


def _str_list(obj: dict, name: str) -> list[str]:
    value = obj.get(name)
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise CodecError(f"field {name!r} must be a list of strings")
    return value


def _seq_map(obj: dict, name: str) -> dict[str, int]:
    value = obj.get(name)
    if not isinstance(value, dict) or not all(isinstance(v, int) and not isinstance(v, bool) for v in value.values()):
        raise CodecError(f"field {name!r} must map keys to sequence numbers")
    return value


@dataclass(frozen=True)
class Grant:
    """Tick `tick` is granted to `due`; `manifest` = writes of tick `prev`; `latest` = newest seq of every key.

    `fingerprint` is the chain value after tick `prev`; `final` marks the closing grant after the last tick;
    `inject` hands a role inputs from outside the run for this tick: `{"director": [event, ...]}` carries
    the operator's actions (`simrob goal`, `simrob edit`), which the director publishes at this tick.
    """

    tick: int
    sim_ns: int
    due: tuple[str, ...]
    prev: int
    manifest: dict[str, int]
    latest: dict[str, int]
    fingerprint: bytes
    final: bool = False
    inject: dict[str, list] = field(default_factory=dict)

    def encode(self) -> bytes:
        return encode_value({"tick": self.tick, "sim_ns": self.sim_ns, "due": list(self.due), "prev": self.prev,
                             "manifest": self.manifest, "latest": self.latest, "fingerprint": self.fingerprint,
                             "final": self.final, "inject": self.inject})

    @staticmethod
    def decode(data: bytes) -> "Grant":
        obj = decode_value(data)
        if not isinstance(obj, dict):
            raise CodecError("a grant is a map")
        fp = obj.get("fingerprint")
        if not isinstance(fp, bytes) or not isinstance(obj.get("final"), bool):
            raise CodecError("grant fields fingerprint (bytes) and final (bool) are required")
        inject = obj.get("inject", {})
        if not isinstance(inject, dict) or not all(isinstance(v, list) for v in inject.values()):
            raise CodecError("field 'inject' must map roles to lists")
        return Grant(_int(obj, "tick", 0), _int(obj, "sim_ns", 0), tuple(_str_list(obj, "due")),
                     _int(obj, "prev", -1), _seq_map(obj, "manifest"), _seq_map(obj, "latest"), fp, obj["final"],
                     inject)


@dataclass(frozen=True)
class Done:
    """A role finished `tick`: what it wrote `{key: (seq, digest)}`, the tick it wants next, its drop counters.

    A hello (tick = -1) announces a role: `next` is its first wanted tick. `checkpoint` is the role's
    checkpoint after this step in full (an envelope), or empty; `checkpoint_since = T` (with an empty
    `checkpoint`) says that it equals, but for its `tick` and `done`, the full one this process sent at tick T.
    """

    role: str
    tick: int
    writes: dict[str, tuple[int, bytes]]
    next: int | None
    wakes_on: tuple[str, ...] = ()
    dropped: int = 0
    forged: int = 0
    impl: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    checkpoint: bytes = b""  # the role's checkpoint after this step (an envelope), served at P/state/<role>
    checkpoint_since: int | None = None  # or: unchanged since the full checkpoint of this tick

    @property
    def is_hello(self) -> bool:
        return self.tick == -1

    def encode(self) -> bytes:
        return encode_value({"role": self.role, "tick": self.tick,
                             "writes": {k: [s, d] for k, (s, d) in self.writes.items()},
                             "next": self.next, "wakes_on": list(self.wakes_on), "dropped": self.dropped,
                             "forged": self.forged, "impl": self.impl, "extra": self.extra,
                             "checkpoint": self.checkpoint, "checkpoint_since": self.checkpoint_since})

    @staticmethod
    def with_checkpoint(encoded: bytes, checkpoint: bytes) -> bytes:
        """The bytes of a done encoded without checkpoint (`encoded`, checkpoint = b"") with `checkpoint` put
        in, without encoding the rest again: `checkpoint` is the first key of the canonical (sorted) map."""
        if not encoded.startswith(_EMPTY_CHECKPOINT, 1):
            raise CodecError("a done to put a checkpoint in must be encoded with an empty one")
        cut = 1 + len(_EMPTY_CHECKPOINT)
        return encoded[:cut - 2] + encode_value(checkpoint) + encoded[cut:]

    @staticmethod
    def decode(data: bytes) -> "Done":
        obj = decode_value(data)
        if not isinstance(obj, dict) or not isinstance(obj.get("role"), str) or not isinstance(obj.get("impl"), str):
            raise CodecError("a done message is a map with role and impl strings")
        writes_raw = obj.get("writes")
        if not isinstance(writes_raw, dict):
            raise CodecError("field 'writes' must be a map")
        writes = {}
        for key, pair in writes_raw.items():
            if (not isinstance(pair, list) or len(pair) != 2 or not isinstance(pair[0], int)
                    or not isinstance(pair[1], bytes)):
                raise CodecError(f"write {key!r} must be [seq, digest]")
            writes[key] = (pair[0], pair[1])
        extra, checkpoint = obj.get("extra"), obj.get("checkpoint")
        if not isinstance(extra, dict) or not isinstance(checkpoint, bytes) or "checkpoint_since" not in obj:
            raise CodecError("fields 'extra' (a map), 'checkpoint' (bytes) and 'checkpoint_since' are required")
        since = _int(obj, "checkpoint_since", 0, optional=True)
        if since is not None and checkpoint:
            raise CodecError("field 'checkpoint_since' must be nil when 'checkpoint' is given")
        return Done(obj["role"], _int(obj, "tick", -1), writes, _int(obj, "next", 0, optional=True),
                    tuple(_str_list(obj, "wakes_on")), _int(obj, "dropped", 0), _int(obj, "forged", 0),
                    obj["impl"], extra, checkpoint, since)

"""The run fingerprint: a SHA-256 chain over `(tick, sorted (key, digest))` of every granted tick."""
from __future__ import annotations

import hashlib

from bus.codec import encode_value

GENESIS = hashlib.sha256(b"simrob fingerprint v1").digest()


def fold(previous: bytes, tick: int, digests: dict[str, bytes]) -> bytes:
    """The chain value after `tick`, given the value before it and the tick's `{key: digest}`."""
    body = encode_value([tick, [[key, digests[key]] for key in sorted(digests)]])
    return hashlib.sha256(previous + body).digest()

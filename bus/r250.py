"""R250 (Kirkpatrick & Stoll 1981) random streams: uint32 words, uniforms, normals, integers, checkpoints.

The generator
    32-bit words, ``x[k] = x[k-103] XOR x[k-250]``, period 2**250 - 1 per bit column; the state is
    the last 250 words (plus the spare normal, below). Bulk draws compute up to 103 new words per
    numpy XOR (each of them depends only on words already known).

Seeding (``R250(seed)``, ``0 <= seed < 2**64``)
    1. One splitmix64 step maps the seed to a 64-bit value ``z``; the Park–Miller minimal standard
       LCG (``s <- 16807 * s mod (2**31 - 1)``, the generator the thesis cites) starts at
       ``s0 = z mod (2**31 - 2) + 1``, which is never 0.
    2. Word ``j`` of the initial ring (``j = 0..249``, oldest first) takes the top 16 of the 31
       bits of two successive LCG outputs: ``((s_a >> 15) << 16) | (s_b >> 15)``.
    3. The fix of Kirkpatrick & Stoll (as in W. L. Maier's r250.c) that makes 32 of the words
       linearly independent over GF(2), so no bit column of the ring is degenerate: for
       ``i = 0..31``, ``word[7*i + 3] = (word[7*i + 3] & (0xFFFFFFFF >> i)) | (0x80000000 >> i)``.
    4. The first 1,000 words of the recurrence (four turns of the ring) are discarded.

Derived draws (each defined by the words it consumes, so bulk and scalar calls agree)
    * ``uniform()``: 53-bit float in [0, 1) from two words a, b:
      ``((a >> 5) * 2**26 + (b >> 6)) / 2**53``.
    * ``normal()``: Marsaglia's polar method. A candidate takes two uniforms (four words),
      ``u = 2*U1 - 1``, ``v = 2*U2 - 1``, ``s = u*u + v*v``; it is rejected unless ``0 < s < 1``,
      else gives ``f = sqrt(-2 * log(s) / s)``, ``z0 = u*f``, ``z1 = v*f``, with `bus.detmath.log`
      and IEEE sqrt only (no sin/cos: libm's float64 sin/cos differ in the last bit between CPUs
      with and without FMA). The normal stream is z0, z1, z0', z1', ...: a call that ends between
      z0 and z1 keeps z1 as the *spare*, which the next normal draw (scalar or bulk) returns first
      and which `state()` carries. ``normal(mean, std)`` returns ``mean + std * z``.
    * ``integers(n, high)``: one word per candidate, rejection of words at or above the largest
      multiple of ``high`` not above 2**32, then ``word % high``.

Streams
    ``stream_for(run_seed, role)`` seeds a role's generator with the first 8 bytes (big-endian) of
    SHA-256(``b"simrob.r250\0" + decimal run seed + b"\0" + UTF-8 role name``): the same stream on
    every host and in every process.
"""
from __future__ import annotations

import hashlib
import math
from typing import Any

import numpy as np

from bus import detmath

RING = 250
LAG = 103
WARMUP_WORDS = 1000
STATE_FORMAT = "r250/1"

_CHUNK = 1024  # words generated ahead for scalar draws
_LOOK_AHEAD_PAIRS = 8192  # normal_array: above this many pairs the first round draws exactly (see _standard_normals)
_LONGEST_SLICE = 1 << 16  # _extend stops doubling its lags here (slices of 103 * 2**k words)
_LCG_A = 16807
_LCG_M = 2**31 - 1
_MASK32 = 0xFFFFFFFF
_MASK64 = 0xFFFFFFFFFFFFFFFF
_TWO26 = 67108864.0
_TWO53 = 9007199254740992.0


def _splitmix64(seed: int) -> int:
    z = (seed + 0x9E3779B97F4A7C15) & _MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    return z ^ (z >> 31)


def seed_ring(seed: int) -> list[int]:
    """The 250 initial words (oldest first) for a seed, steps 1–3 of the module docstring."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**64:
        raise ValueError(f"R250 seed must be an int in [0, 2**64), got {seed!r}")
    s = _splitmix64(seed) % (_LCG_M - 1) + 1
    ring = []
    for _ in range(RING):
        s = (_LCG_A * s) % _LCG_M
        high = s >> 15
        s = (_LCG_A * s) % _LCG_M
        ring.append((high << 16) | (s >> 15))
    for i in range(32):
        k = 7 * i + 3
        ring[k] = (ring[k] & (_MASK32 >> i)) | (0x80000000 >> i)
    return ring


def _extend(ring: np.ndarray, n: int) -> np.ndarray:
    """The 250 ring words (oldest first) followed by the next n words: uint32 (250 + n,).

    x[k] = x[k-250] ^ x[k-103] also gives x[k] = x[k-500] ^ x[k-206] once k >= 500 (expand both terms
    once: the cross terms x[k-353] cancel), and so on with both lags doubled: the same words, computed
    in slices of 103, 206, 412, ... words instead of always 103.
    """
    out = np.empty(RING + n, dtype=np.uint32)
    out[:RING] = ring
    start, end, short, long = RING, RING + n, LAG, RING
    while start < end:
        m = min(short, end - start)
        np.bitwise_xor(out[start - long:start - long + m], out[start - short:start - short + m],
                       out=out[start:start + m])
        start += m
        if start >= 2 * long and short < _LONGEST_SLICE:
            short, long = 2 * short, 2 * long
    return out


def _uniform53(words: np.ndarray) -> np.ndarray:
    """Pairs of words (2n,) -> float64 (n,) in [0, 1) with 53 random bits: ((w0 >> 5) * 2**26 + (w1 >> 6)) / 2**53.

    The 53-bit integer is built in uint64 (each pair read as one little-endian word) and converted
    once; it is below 2**53, so the float is exactly the one the float formula gives."""
    pairs = np.ascontiguousarray(words, dtype="<u4").view("<u8")
    mantissa = (((pairs & np.uint64(_MASK32)) >> np.uint64(5)) << np.uint64(26)) | (pairs >> np.uint64(38))
    return mantissa.astype(np.float64) / _TWO53


def _polar_pairs(u: np.ndarray, pairs: int | None = None) -> tuple[np.ndarray, int]:
    """Uniforms (2m,) in [0, 1), m candidates (a, b) -> (the standard normals z0, z1 of the accepted
    candidates, the number of candidates used). With `pairs`, only the candidates up to the one that
    completes `pairs` accepted ones are used (all m when there are fewer)."""
    a = 2.0 * u[0::2] - 1.0
    b = 2.0 * u[1::2] - 1.0
    s = a * a + b * b
    keep = (s > 0.0) & (s < 1.0)
    used = a.shape[0]
    if pairs is not None:
        accepted = np.flatnonzero(keep)
        if accepted.shape[0] >= pairs:
            used = int(accepted[pairs - 1]) + 1 if pairs else 0
            keep[used:] = False
    a, b, s = a[keep], b[keep], s[keep]
    f = np.sqrt(-2.0 * detmath.log(s) / s)
    out = np.empty(2 * s.shape[0], dtype=np.float64)
    out[0::2] = a * f
    out[1::2] = b * f
    return out, used


def _count(n: Any, name: str) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"{name} must be a non-negative int, got {n!r}")
    return int(n)


class R250:
    """One R250 stream. Scalar and bulk draws share one word stream and may be mixed freely."""

    def __init__(self, seed: int) -> None:
        self._set_ring(np.asarray(seed_ring(seed), dtype=np.uint32), None)
        self.words(WARMUP_WORDS)

    def _set_ring(self, ring: np.ndarray, spare: float | None) -> None:
        # _buf = 250 ring words then _n_ahead words generated ahead; _pos of them are consumed. _ahead holds
        # up to _CHUNK of the ahead words from _ahead_at on as Python ints, for scalar draws.
        self._buf = ring.copy()
        self._n_ahead = 0
        self._ahead: list[int] = []
        self._ahead_at = 0
        self._pos = 0
        self._spare = spare

    def _refill(self) -> None:
        self._buf = _extend(self._buf[-RING:], _CHUNK)
        self._n_ahead = _CHUNK
        self._ahead, self._ahead_at = [], 0
        self._pos = 0

    def next_word(self) -> int:
        """The next word, a Python int in [0, 2**32)."""
        if self._pos == self._n_ahead:
            self._refill()
        i = self._pos - self._ahead_at
        if not 0 <= i < len(self._ahead):
            self._ahead = self._buf[RING + self._pos:RING + self._pos + _CHUNK].tolist()
            self._ahead_at, i = self._pos, 0
        word = self._ahead[i]
        self._pos += 1
        return word

    def words(self, n: int) -> np.ndarray:
        """The next n words: uint32 (n,)."""
        n = _count(n, "words(n): n")
        avail = self._n_ahead - self._pos
        start = RING + self._pos
        if n <= avail:
            self._pos += n
            return self._buf[start:start + n].copy()
        head = self._buf[start:]
        fresh = _extend(self._buf[-RING:], n - avail)
        self._set_ring(fresh[-RING:], self._spare)
        return np.concatenate([head, fresh[RING:]])

    def _peek(self, n: int) -> np.ndarray:
        """The next n words without consuming them: uint32 (n,), what words(n) would return (a view that
        the next draws may not overwrite). Words it has to generate stay ahead in the buffer, so drawing
        them afterwards costs no second generation."""
        avail = self._n_ahead - self._pos
        if n > avail:
            fresh = _extend(self._buf[-RING:], n - avail)
            self._buf = np.concatenate([self._buf[self._pos:], fresh[RING:]])
            self._n_ahead = self._buf.shape[0] - RING
            self._ahead, self._ahead_at = [], 0
            self._pos = 0
        start = RING + self._pos
        return self._buf[start:start + n]

    def uniform(self) -> float:
        """A float in [0, 1) with 53 random bits (two words)."""
        a = self.next_word() >> 5
        b = self.next_word() >> 6
        return (a * _TWO26 + b) / _TWO53

    def uniform_array(self, n: int) -> np.ndarray:
        """n floats in [0, 1): float64 (n,), the same numbers as n calls of `uniform()`."""
        n = _count(n, "uniform_array(n): n")
        return _uniform53(self.words(2 * n))

    def _standard_normals(self, n: int) -> np.ndarray:
        """n standard normals (n,): the spare first, then polar pairs; an unused z1 becomes the spare.

        The words consumed are those of drawing one candidate at a time: up to the candidate that
        completes the pairs. A round looks at more candidates than it may need (a candidate is accepted
        with probability pi/4) and consumes only the words of those it used; for more than
        _LOOK_AHEAD_PAIRS pairs the first round draws exactly as many candidates as pairs are missing
        (it cannot overshoot, and looking ahead would cost more than it saves).
        """
        out = np.empty(n, dtype=np.float64)
        filled = 0
        if n and self._spare is not None:
            out[0] = self._spare
            self._spare = None
            filled = 1
        first = True
        while filled < n:
            pairs = (n - filled + 1) // 2
            if first and pairs > _LOOK_AHEAD_PAIRS:
                z, _ = _polar_pairs(self.uniform_array(2 * pairs))
            else:
                candidates = pairs + pairs // 3 + 8      # enough for the missing pairs in all but rare rounds
                z, used = _polar_pairs(_uniform53(self._peek(4 * candidates)), pairs)
                self.words(4 * used)
            first = False
            take = min(z.shape[0], n - filled)
            out[filled:filled + take] = z[:take]
            filled += take
            if take < z.shape[0]:
                self._spare = float(z[-1])
        return out

    def normal(self, mean: float = 0.0, std: float = 1.0) -> float:
        """One normal draw: mean + std * z (the spare z if one is kept, else a new polar pair).

        Plain Python floats, the same operations as `normal_array` (math.sqrt and np.sqrt are
        both the correctly rounded IEEE square root)."""
        if self._spare is not None:
            z, self._spare = self._spare, None
            return mean + std * z
        while True:
            a = 2.0 * self.uniform() - 1.0
            b = 2.0 * self.uniform() - 1.0
            s = a * a + b * b
            if 0.0 < s < 1.0:
                break
        f = math.sqrt(-2.0 * detmath.log(s) / s)
        self._spare = b * f
        return mean + std * (a * f)

    def normal_array(self, n: int, mean: float = 0.0, std: float = 1.0) -> np.ndarray:
        """n normal draws: float64 (n,), bit for bit the same as n calls of `normal(mean, std)`."""
        n = _count(n, "normal_array(n): n")
        z = self._standard_normals(n)
        if mean == 0.0 and std == 1.0:
            return z        # 0.0 + 1.0 * z is z: a polar normal is never -0.0 (u * f with u = 2U - 1 != -0.0)
        return mean + std * z

    def integers(self, n: int, high: int) -> np.ndarray:
        """n integers uniform in [0, high), 1 <= high <= 2**32: int64 (n,)."""
        n = _count(n, "integers(n, high): n")
        if isinstance(high, bool) or not isinstance(high, (int, np.integer)) or not 1 <= high <= 2**32:
            raise ValueError(f"integers(n, high): high must be an int in [1, 2**32], got {high!r}")
        high = int(high)
        limit = np.uint64((2**32 // high) * high)
        out = np.empty(n, dtype=np.int64)
        filled = 0
        while filled < n:
            w = self.words(n - filled).astype(np.uint64)
            accepted = w[w < limit]
            out[filled:filled + accepted.shape[0]] = (accepted % np.uint64(high)).astype(np.int64)
            filled += accepted.shape[0]
        return out

    def state(self) -> dict:
        """Everything needed to continue the exact stream, as plain ints/floats (msgpack-able)."""
        ring = self._buf[self._pos:self._pos + RING].tolist()
        return {"format": STATE_FORMAT, "ring": ring, "spare": self._spare}

    def packed_state(self) -> dict:
        """state() with the ring as one (250,) uint32 array instead of 250 ints (a checkpoint's form)."""
        return {"format": STATE_FORMAT, "ring": self._buf[self._pos:self._pos + RING].copy(), "spare": self._spare}

    def restore(self, state: dict) -> None:
        """Continue from a `state()` value; raises ValueError if it is not one."""
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT or set(state) != {"format", "ring", "spare"}:
            raise ValueError(f"an R250 state is a dict {{format: {STATE_FORMAT!r}, ring, spare}} as made by state()")
        ring, spare = state["ring"], state["spare"]
        if (not isinstance(ring, (list, tuple)) or len(ring) != RING
                or not all(isinstance(w, int) and not isinstance(w, bool) and 0 <= w <= _MASK32 for w in ring)):
            raise ValueError("R250 state field ring must be 250 ints in [0, 2**32)")
        if spare is not None and not isinstance(spare, float):
            raise ValueError("R250 state field spare must be a float or None")
        self._set_ring(np.asarray(ring, dtype=np.uint32), spare)

    @classmethod
    def from_state(cls, state: dict) -> "R250":
        """A new generator continuing from a `state()` value."""
        rng = cls.__new__(cls)
        rng.restore(state)
        return rng


def stream_seed(run_seed: int, role: str) -> int:
    """The 64-bit seed of a role's stream: the first 8 bytes (big-endian) of
    SHA-256(b"simrob.r250\\0" + decimal run seed + b"\\0" + UTF-8 role name)."""
    if isinstance(run_seed, bool) or not isinstance(run_seed, int):
        raise ValueError(f"run seed must be an int, got {run_seed!r}")
    if not isinstance(role, str) or not role:
        raise ValueError(f"role must be a non-empty string, got {role!r}")
    message = b"simrob.r250\0" + str(run_seed).encode("ascii") + b"\0" + role.encode("utf-8")
    return int.from_bytes(hashlib.sha256(message).digest()[:8], "big")


def stream_for(run_seed: int, role: str) -> R250:
    """The R250 stream of one role in one run; the same on every host and process."""
    return R250(stream_seed(run_seed, role))

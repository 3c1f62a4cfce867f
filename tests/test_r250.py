"""R250: the vectorised generator against a plain scalar reference, golden vectors, statistics, checkpoints.

Contract: `bus.r250.R250(seed)` produces exactly the word stream its module docstring defines, and
every derived draw (uniforms, normals, integers) consumes that stream the same way whether it is
drawn one value at a time or in bulk.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from bus import detmath, r250
from bus.codec import decode_value, encode_value
from bus.r250 import R250, seed_ring, stream_for, stream_seed

DATA = Path(__file__).parent / "data"
SEEDS = (0, 1, 42, 123456789, 2**64 - 1)


class ScalarR250:
    """The reference: the seeding of the module docstring and a 250-word ring, one XOR per word."""

    def __init__(self, seed: int) -> None:
        z = (seed + 0x9E3779B97F4A7C15) % 2**64
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) % 2**64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) % 2**64
        z ^= z >> 31
        s = z % (2**31 - 2) + 1
        ring = []
        for _ in range(250):
            s = 16807 * s % (2**31 - 1)
            a = s
            s = 16807 * s % (2**31 - 1)
            ring.append(((a >> 15) << 16) | (s >> 15))
        for i in range(32):
            ring[7 * i + 3] = (ring[7 * i + 3] & (0xFFFFFFFF >> i)) | (0x80000000 >> i)
        self.ring = ring  # ring[j] is the oldest word when j == self.index
        self.index = 0
        for _ in range(1000):
            self.next_word()

    def next_word(self) -> int:
        j = self.index
        word = self.ring[j] ^ self.ring[(j + 147) % 250]  # x[k-250] ^ x[k-103]
        self.ring[j] = word
        self.index = (j + 1) % 250
        return word

    def uniform(self) -> float:
        a = self.next_word() >> 5
        b = self.next_word() >> 6
        return (a * 2.0**26 + b) / 2.0**53

    def normal_pair(self) -> tuple[float, float]:
        while True:
            u = 2.0 * self.uniform() - 1.0
            v = 2.0 * self.uniform() - 1.0
            s = u * u + v * v
            if 0.0 < s < 1.0:
                f = math.sqrt(-2.0 * detmath.log(s) / s)
                return u * f, v * f

    def integer(self, high: int) -> int:
        limit = (2**32 // high) * high
        while True:
            word = self.next_word()
            if word < limit:
                return word % high


def read_golden(seed: int) -> list[int]:
    lines = (DATA / f"r250_golden_{seed}.txt").read_text().splitlines()
    return [int(line, 16) for line in lines if not line.startswith("#")]


@pytest.mark.parametrize("seed", SEEDS)
def test_vectorised_words_equal_the_scalar_reference(seed):
    ref = ScalarR250(seed)
    expected = np.array([ref.next_word() for _ in range(100_000)], dtype=np.uint32)
    rng = R250(seed)
    chunks = [1, 102, 103, 104, 249, 250, 251, 1023, 1024, 1025, 5000]
    got = []
    total = 0
    i = 0
    while total < 100_000:
        n = min(chunks[i % len(chunks)], 100_000 - total)
        got.append(rng.words(n) if i % 3 else np.array([rng.next_word() for _ in range(n)], dtype=np.uint32))
        total += n
        i += 1
    got = np.concatenate(got)
    mismatch = np.flatnonzero(got != expected)
    assert mismatch.size == 0, f"first differing word at index {mismatch[:1]}"


def test_every_output_word_satisfies_the_recurrence():
    w = R250(7).words(300_000)
    assert w.dtype == np.uint32
    assert np.array_equal(w[250:], w[147:-103] ^ w[:-250])


def test_the_initial_ring_has_32_linearly_independent_words():
    ring = seed_ring(5)
    for i in range(32):
        word = ring[7 * i + 3]
        assert word >> (31 - i) == 1, f"word {7 * i + 3}: diagonal bit {31 - i} set, all higher bits clear"
    assert len(ring) == 250 and all(0 <= w < 2**32 for w in ring)
    assert len(set(ring)) > 240


@pytest.mark.parametrize("seed", (1, 42))
def test_golden_vectors(seed):
    golden = read_golden(seed)
    assert len(golden) == 1000
    assert R250(seed).words(1000).tolist() == golden
    ref = ScalarR250(seed)
    assert [ref.next_word() for _ in range(1000)] == golden


@pytest.mark.parametrize("seed", (-1, 2**64, 1.5, True, "1"))
def test_bad_seeds_are_refused(seed):
    with pytest.raises(ValueError, match="seed"):
        R250(seed)


def test_uniforms_are_53_bit_and_in_the_unit_interval():
    ref = ScalarR250(11)
    u = R250(11).uniform_array(50_000)
    assert np.array_equal(u, [ref.uniform() for _ in range(50_000)])
    assert u.min() >= 0.0 and u.max() < 1.0
    scaled = u * 2.0**53
    assert np.array_equal(scaled, np.floor(scaled))
    assert np.any((scaled % 2) == 1), "the lowest of the 53 bits is used"


def test_chi_squared_uniformity():
    u = R250(2024).uniform_array(1_000_000)
    counts = np.bincount((u * 100).astype(np.int64), minlength=100)
    p = stats.chisquare(counts).pvalue
    assert 1e-4 < p < 1 - 1e-4, f"100-bin chi-squared p = {p}"
    low_bytes = np.bincount((R250(2025).words(1_000_000) & 0xFF).astype(np.int64), minlength=256)
    p_low = stats.chisquare(low_bytes).pvalue
    assert 1e-4 < p_low < 1 - 1e-4, f"low byte of the words: chi-squared p = {p_low}"


@pytest.mark.parametrize("lag", (1, 2, 103, 147, 250))
def test_serial_correlation_is_small(lag):
    u = R250(99).uniform_array(1_000_000)
    r = np.corrcoef(u[:-lag], u[lag:])[0, 1]
    assert abs(r) < 5.0 / math.sqrt(u.size), f"lag {lag}: r = {r}"


def test_normal_moments():
    z = R250(31337).normal_array(1_000_000)
    n = z.size
    assert abs(z.mean()) < 5 / math.sqrt(n)
    assert abs(z.std() - 1.0) < 5 * math.sqrt(0.5 / n)
    assert abs(stats.skew(z)) < 5 * math.sqrt(6 / n)
    assert abs(stats.kurtosis(z)) < 5 * math.sqrt(24 / n)
    assert stats.kstest(z[:200_000], "norm").pvalue > 1e-4
    shifted = R250(31337).normal_array(200_000, mean=3.0, std=0.5)
    assert np.array_equal(shifted, 3.0 + 0.5 * z[:200_000])


def test_normals_follow_the_documented_polar_method():
    ref = ScalarR250(8)
    expected = [v for _ in range(5_000) for v in ref.normal_pair()]
    assert np.array_equal(R250(8).normal_array(10_000), expected)


def test_scalar_and_bulk_draws_mix_like_pure_scalar_draws():
    bulk, scalar = R250(77), R250(77)
    plan = R250(123).integers(600, 9).reshape(300, 2)  # the call sequence: (kind mod 4, count)
    for kind, n in plan.tolist():
        kind %= 4
        if kind == 0:
            a = bulk.words(n)
            b = [scalar.next_word() for _ in range(n)]
        elif kind == 1:
            a = bulk.uniform_array(n)
            b = [scalar.uniform() for _ in range(n)]
        elif kind == 2:
            a = bulk.normal_array(n, mean=1.5, std=2.0)
            b = [scalar.normal(1.5, 2.0) for _ in range(n)]
        else:
            a = bulk.normal_array(n)
            b = [scalar.normal() for _ in range(n)]
        assert np.array_equal(a, np.asarray(b, dtype=a.dtype))
        assert bulk.state() == scalar.state()


def test_normal_arrays_of_every_size_consume_the_words_of_scalar_draws():
    """Bulk normals look ahead at candidates and consume only those they used: around the size where the
    first round stops looking ahead (_LOOK_AHEAD_PAIRS pairs), across refills of the scalar buffer, with
    and without a spare, the values and the state are those of one scalar draw after another."""
    edge = 2 * r250._LOOK_AHEAD_PAIRS
    bulk, scalar = R250(5), R250(5)
    for n in (1, 2500, 3, edge - 1, edge, edge + 1, edge + 2, edge + 3, 1, 700, 0, 2 * edge + 5, 2):
        a = bulk.normal_array(n)
        b = [scalar.normal() for _ in range(n)]
        assert np.array_equal(a, np.asarray(b, dtype=np.float64)), n
        assert bulk.state() == scalar.state(), n
    # first draws whose look-ahead holds exactly the pairs needed and ends on a rejected candidate (found
    # by search): the words after the last accepted candidate are not consumed
    for seed, n in ((700, 40), (658, 60), (248, 100), (776, 200), (395, 500)):
        bulk, scalar = R250(seed), R250(seed)
        assert np.array_equal(bulk.normal_array(n), [scalar.normal() for _ in range(n)]), (seed, n)
        assert bulk.state() == scalar.state(), (seed, n)


def test_integers_reject_like_the_reference_and_stay_in_range():
    for high in (1, 2, 7, 1000, 3 * 2**30, 2**32):
        ref = ScalarR250(5)
        got = R250(5).integers(20_000, high)
        assert got.dtype == np.int64
        assert got.tolist() == [ref.integer(high) for _ in range(20_000)]
        assert got.min() >= 0 and got.max() < high
    counts = np.bincount(R250(6).integers(700_000, 7), minlength=7)
    assert stats.chisquare(counts).pvalue > 1e-4


@pytest.mark.parametrize("high", (0, -3, 2**32 + 1, 2.0))
def test_integers_refuse_bad_bounds(high):
    with pytest.raises(ValueError, match="high"):
        R250(1).integers(3, high)


def test_checkpoint_and_restore_continue_the_exact_stream():
    rng = R250(4242)
    rng.words(777)
    rng.normal_array(5)  # odd: a spare normal is kept
    rng.uniform()
    saved = rng.state()
    assert saved["spare"] is not None
    expected = (rng.normal_array(3), rng.words(2000), rng.uniform_array(10), rng.normal(), rng.integers(50, 9))

    def continuation(other):
        return (other.normal_array(3), other.words(2000), other.uniform_array(10), other.normal(), other.integers(50, 9))

    decoded = decode_value(encode_value(saved))
    restored = R250(1)
    restored.restore(decoded)
    for state in (saved, decoded):
        for a, b in zip(expected, continuation(R250.from_state(state)), strict=True):
            assert np.array_equal(a, b)
    for a, b in zip(expected, continuation(restored), strict=True):
        assert np.array_equal(a, b)


def test_state_holds_only_plain_values():
    state = R250(3).state()
    assert json.loads(json.dumps(state)) == state
    assert all(type(w) is int for w in state["ring"]) and len(state["ring"]) == 250


@pytest.mark.parametrize("bad", (
    None, {}, {"format": "r250/1", "ring": [0] * 249, "spare": None},
    {"format": "r250/1", "ring": [2**32] * 250, "spare": None},
    {"format": "r250/1", "ring": [0] * 250, "spare": "x"},
    {"format": "mt19937", "ring": [0] * 250, "spare": None},
))
def test_restore_refuses_what_state_never_made(bad):
    with pytest.raises(ValueError, match="R250 state"):
        R250.from_state(bad)


def test_streams_per_role_are_reproducible_and_distinct():
    roles = ("world", "localizer", "vital", "functional", "deliberative")
    first = {role: stream_for(7, role).words(64).tolist() for role in roles}
    assert first == {role: stream_for(7, role).words(64).tolist() for role in roles}
    assert len({tuple(w) for w in first.values()}) == len(roles)
    assert stream_for(8, "world").words(64).tolist() != first["world"]
    with pytest.raises(ValueError, match="role"):
        stream_for(7, "")


def test_stream_seeds_do_not_depend_on_the_process():
    code = "from bus.r250 import stream_seed, stream_for; print(stream_seed(7, 'world'), stream_for(7, 'vital').words(4).tolist())"
    env = dict(os.environ, PYTHONHASHSEED="12345")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    assert out.strip() == f"{stream_seed(7, 'world')} {stream_for(7, 'vital').words(4).tolist()}"


def test_packed_state_is_state_with_the_ring_as_one_uint32_array():
    """A checkpoint carries packed_state(): the same words, and the same bytes as converting state()'s list."""
    from bus.codec import encode_value
    rng = R250(7)
    rng.normal_array(333)
    rng.normal()
    rng.words(17)
    plain, packed = rng.state(), rng.packed_state()
    assert packed["ring"].dtype == np.uint32 and packed["ring"].tolist() == plain["ring"]
    assert encode_value(packed) == encode_value({**plain, "ring": np.asarray(plain["ring"], dtype=np.uint32)})
    twin = R250(1)
    twin.restore({**packed, "ring": [int(w) for w in packed["ring"]]})
    assert twin.words(300).tolist() == rng.words(300).tolist()


def test_bulk_words_follow_the_recurrence_across_every_doubling_of_the_lags():
    """_extend computes long runs with doubled lags; each word must still be x[k-250] ^ x[k-103]."""
    from bus.r250 import _extend, _uniform53, seed_ring
    ring = np.asarray(seed_ring(11), dtype=np.uint32)
    words = _extend(ring, 30_000).tolist()  # past 500, 1000, ..., 16000: five doublings
    assert all(words[k] == words[k - 250] ^ words[k - 103] for k in range(250, len(words)))
    pairs = np.asarray(words[:2000], dtype=np.uint32)
    floats = [((a >> 5) * 67108864.0 + (b >> 6)) / 9007199254740992.0 for a, b in zip(words[:2000:2], words[1:2000:2])]
    assert _uniform53(pairs).tolist() == floats

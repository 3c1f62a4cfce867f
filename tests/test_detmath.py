"""bus.detmath: accuracy against libm, special values, and the same bits under every CPU dispatch setting."""
from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
import warnings
from fractions import Fraction

import numpy as np
import pytest

from bus import detmath
from bus.r250 import R250
from tests.dispatch import REPO, SETTINGS, assert_took_effect, child_env, showable_results

MAX_ULP = 2
SPECIALS = (0.0, -0.0, 1.0, -1.0, 2.5, -2.5, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-300, -1e-300,
            1e300, -1e300, 1.7976931348623157e308, -1.7976931348623157e308, math.inf, -math.inf, math.nan)
# 2*pi to 60 digits, for the exact reduction wrap_angle is checked against.
TWO_PI_EXACT = Fraction("6.28318530717958647692528676655900576839433879875021164194989")


def ordered(values) -> np.ndarray:
    """float64 -> int64 whose order and differences are those of the floats (ulp distance)."""
    bits = np.asarray(values, dtype=np.float64).view(np.int64)
    return np.where(bits < 0, np.int64(-(2**63)) - bits, bits)


def ulp_error(got, ref) -> np.ndarray:
    return np.abs(ordered(got) - ordered(ref))


def same_float(a: float, b: float) -> bool:
    """Equal including the sign of zero; nan equals nan."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


def libm_exp(x: float) -> float:
    try:
        return math.exp(x)
    except OverflowError:
        return math.inf


def draws(seed: int, n: int, low: float, high: float) -> np.ndarray:
    return low + (high - low) * R250(seed).uniform_array(n)


def test_exp_is_within_2_ulp_of_libm():
    x = np.concatenate([
        draws(1, 200_000, -745.2, 709.8),
        draws(2, 100_000, -1.0, 1.0),
        draws(3, 20_000, -1e-9, 1e-9),
        draws(4, 20_000, -745.2, -708.0),  # subnormal results
        draws(5, 20_000, 709.0, 709.79),  # near overflow
        np.arange(-745, 710, dtype=np.float64),
    ])
    ref = np.array([libm_exp(v) for v in x])
    err = ulp_error(detmath.exp(x), ref)
    assert err.max() <= MAX_ULP, f"exp({x[err.argmax()]!r}): {err.max()} ulp"


def test_log_is_within_2_ulp_of_libm():
    x = np.concatenate([
        detmath.exp(draws(6, 200_000, -744.0, 709.7)),
        draws(7, 100_000, 0.5, 2.0),
        1.0 + draws(8, 20_000, -1e-7, 1e-7),
        draws(9, 20_000, 0.0, 2.2250738585072014e-308),  # subnormal inputs
        np.array([5e-324, 1.7976931348623157e308, 2.0, 0.5, math.e]),
    ])
    x = x[x > 0]
    ref = np.array([math.log(v) for v in x])
    err = ulp_error(detmath.log(x), ref)
    assert err.max() <= MAX_ULP, f"log({x[err.argmax()]!r}): {err.max()} ulp"


def test_atan2_is_within_2_ulp_of_libm_in_every_quadrant():
    n = 200_000
    scale_y = 10.0 ** draws(10, n, -300, 300)
    scale_x = 10.0 ** draws(11, n, -300, 300)
    y = np.concatenate([draws(12, n, -1, 1) * scale_y, draws(13, n, -3, 3), draws(14, n, -1, 1)])
    x = np.concatenate([draws(15, n, -1, 1) * scale_x, draws(16, n, -3, 3), np.ones(n)])
    ref = np.array([math.atan2(a, b) for a, b in zip(y.tolist(), x.tolist())])
    err = ulp_error(detmath.atan2(y, x), ref)
    assert err.max() <= MAX_ULP, f"atan2({y[err.argmax()]!r}, {x[err.argmax()]!r}): {err.max()} ulp"


@pytest.mark.parametrize(("fn", "ref"), [(detmath.sin, math.sin), (detmath.cos, math.cos)])
def test_sin_and_cos_are_within_2_ulp_of_libm(fn, ref):
    x = np.concatenate([
        draws(30, 100_000, -4.0, 4.0),
        draws(31, 100_000, -1e3, 1e3),
        draws(32, 50_000, -1.64e6, 1.64e6),  # the whole fdlibm medium range, 2**20 * pi/2
        draws(33, 10_000, -1e-7, 1e-7),
        np.arange(-100_000, 100_000) * (math.pi / 2),  # next to the multiples of pi/2
        np.arange(-1000, 1000) * math.pi,
    ])
    expected = np.array([ref(v) for v in x.tolist()])
    err = ulp_error(fn(x), expected)
    assert err.max() <= MAX_ULP, f"{fn.__name__}({x[err.argmax()]!r}): {err.max()} ulp"


def test_sin_and_cos_special_values():
    assert same_float(detmath.sin(-0.0), -0.0) and same_float(detmath.sin(0.0), 0.0)
    assert detmath.cos(-0.0) == 1.0 and detmath.sin(5e-324) == 5e-324
    for bad in (math.inf, -math.inf, math.nan):
        assert math.isnan(detmath.sin(bad)) and math.isnan(detmath.cos(bad))
    huge = np.array([1e7, -1e10, 1e300, -1.7976931348623157e308, 2.0**1000])
    s, c = detmath.sin(huge), detmath.cos(huge)
    assert np.all(np.abs(s) <= 1.0) and np.all(np.abs(c) <= 1.0)
    assert np.all(np.abs(s * s + c * c - 1.0) < 1e-15)
    # Beyond 2**20 * pi/2 the argument moves by about |x| * 4e-17 rad, under a quarter of its ulp.
    assert abs(detmath.sin(1e10) - math.sin(1e10)) < 1e10 * 5e-17


def test_atan2_special_values_match_c99():
    """Zeros of both signs, the axes and infinities give libm's exact result; other pairs within 2 ulp."""
    for y, x in itertools.product(SPECIALS, SPECIALS):
        ref, got = math.atan2(y, x), detmath.atan2(y, x)
        exact_case = y == 0.0 or x == 0.0 or math.isinf(y) or math.isinf(x) or math.isnan(y) or math.isnan(x)
        if exact_case:
            assert same_float(got, ref), f"atan2({y!r}, {x!r}) = {got!r}, libm {ref!r}"
        else:
            assert ulp_error(got, ref) <= MAX_ULP, f"atan2({y!r}, {x!r}) = {got!r}, libm {ref!r}"


@pytest.mark.parametrize(("x", "expected"), [
    (0.0, 1.0), (-0.0, 1.0), (math.inf, math.inf), (-math.inf, 0.0), (math.nan, math.nan),
    (709.79, math.inf), (1e308, math.inf), (-745.2, 0.0), (-1e308, 0.0), (-745.13, 5e-324),
    (5e-324, 1.0), (1.0, math.e),
])
def test_exp_special_values(x, expected):
    got = detmath.exp(x)
    assert same_float(got, expected) or ulp_error(got, expected) <= 1


@pytest.mark.parametrize(("x", "expected"), [
    (1.0, 0.0), (0.0, -math.inf), (-0.0, -math.inf), (-1.0, math.nan), (-5e-324, math.nan),
    (-math.inf, math.nan), (math.inf, math.inf), (math.nan, math.nan), (5e-324, -744.4400719213812),
    (1.7976931348623157e308, 709.782712893384),
])
def test_log_special_values(x, expected):
    assert same_float(detmath.log(x), expected)
    assert same_float(float(detmath.log(np.array([x]))[0]), expected)


def test_special_values_raise_no_warnings():
    values = np.array(SPECIALS)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        detmath.exp(values)
        detmath.log(values)
        detmath.atan2(values[:, None], values[None, :])
        detmath.wrap_angle(values)
        detmath.sin(values)
        detmath.cos(values)


def test_wrap_angle_matches_the_exact_reduction():
    """The angular distance to the exactly reduced angle is at most 2 ulp of pi (plus the angle's
    own ulp beyond 2**25 rad)."""
    a = np.concatenate([draws(17, 3_000, -10.0, 10.0), draws(18, 3_000, -3e7, 3e7), draws(19, 1_000, -1e11, 1e11),
                        np.array([2.0**25, -(2.0**25), 1e15, 2.0**60])])
    for value, r in zip(a.tolist(), detmath.wrap_angle(a).tolist()):
        tolerance = 2 * Fraction(math.ulp(math.pi)) + (Fraction(math.ulp(value)) if abs(value) >= 2**25 else 0)
        exact = Fraction(value) % TWO_PI_EXACT
        distance = abs(Fraction(r) % TWO_PI_EXACT - exact)
        assert min(distance, TWO_PI_EXACT - distance) <= tolerance, value


def test_wrap_angle_range_and_boundaries():
    huge = np.array([1e12, -1e12, 2.0**25, -(2.0**25), 1e300, -1e300, 1.7976931348623157e308])
    a = np.concatenate([draws(20, 100_000, -1e4, 1e4), huge, np.arange(-50, 51) * math.pi])
    r = detmath.wrap_angle(a)
    assert np.all((r >= -math.pi) & (r < math.pi))
    assert detmath.wrap_angle(math.pi) == -math.pi
    assert detmath.wrap_angle(-math.pi) == -math.pi
    assert math.isnan(detmath.wrap_angle(math.inf)) and math.isnan(detmath.wrap_angle(math.nan))
    inside = draws(21, 100_000, -3.14, 3.14)
    assert np.array_equal(detmath.wrap_angle(inside), inside)
    assert abs(detmath.wrap_angle(2 * math.pi + 0.5) - 0.5) <= 2 * math.ulp(0.5)
    assert abs(detmath.wrap_angle(-7 * 2 * math.pi - 0.25) + 0.25) < 1e-14


def test_scalars_give_floats_and_arrays_keep_their_shape():
    for fn, args in ((detmath.exp, (0.5,)), (detmath.log, (0.5,)), (detmath.atan2, (0.5, -1.0)),
                     (detmath.sin, (0.5,)), (detmath.cos, (0.5,)),
                     (detmath.wrap_angle, (4.0,)), (detmath.log, (2,)), (detmath.exp, (np.float64(1.0),))):
        assert type(fn(*args)) is float
    grid = np.linspace(0.1, 4.0, 12).reshape(3, 4)
    for out in (detmath.exp(grid), detmath.log(grid), detmath.atan2(grid, grid[0]), detmath.wrap_angle(grid),
                detmath.sin(grid), detmath.cos(grid)):
        assert out.shape == (3, 4) and out.dtype == np.float64
    assert detmath.log([1.0, math.e]).shape == (2,)
    column = detmath.atan2(np.ones((3, 1)), np.ones(4))
    assert column.shape == (3, 4) and np.all(column == math.pi / 4)


def test_scalar_log_path_equals_the_array_path():
    x = np.concatenate([detmath.exp(draws(22, 50_000, -744.0, 709.7)), draws(23, 5_000, 0.0, 1e-308)])
    scalar = np.array([detmath.log(v) for v in x.tolist()])
    assert np.array_equal(ordered(scalar), ordered(detmath.log(x)))


def test_scalar_sin_and_cos_paths_equal_the_array_path():
    """One float goes through plain Python floats (the branch it takes only): the same bits as the array
    path, for ordinary angles, angles past the fmod bound, near multiples of pi/2 (the second and third
    refinements of the reduction), tiny angles and the special values."""
    u = draws(31, 60_000, 0.0, 1.0)
    near_half_pi = np.round(-2000.0 + 4000.0 * u[:20_000]) * (math.pi / 2)
    x = np.concatenate([-10.0 + 20.0 * u[20_000:40_000], -1e7 + 2e7 * u[40_000:50_000], near_half_pi,
                        1e-9 * u[50_000:] - 5e-10, np.array(SPECIALS)])
    for fn in (detmath.sin, detmath.cos):
        scalar = np.array([fn(v) for v in x.tolist()])
        assert np.array_equal(ordered(scalar), ordered(fn(x)), equal_nan=True), fn.__name__
        assert isinstance(fn(1.0), float) and isinstance(fn(2), float)


def test_sincos_gives_the_bits_of_sin_and_cos_apart():
    """One reduction for both: the same bits as sin(x) and cos(x) called apart, through the block path
    (more than one BLOCK), the small-array path, 2-D arrays and scalars, on the angles of the scalar test."""
    u = draws(32, 60_000, 0.0, 1.0)
    near_half_pi = np.round(-2000.0 + 4000.0 * u[:20_000]) * (math.pi / 2)
    x = np.concatenate([-10.0 + 20.0 * u[20_000:40_000], -1e7 + 2e7 * u[40_000:50_000], near_half_pi,
                        1e-9 * u[50_000:] - 5e-10, np.array(SPECIALS)])
    assert x.size > detmath.BLOCK
    s, c = detmath.sincos(x)
    assert np.array_equal(ordered(s), ordered(detmath.sin(x)), equal_nan=True)
    assert np.array_equal(ordered(c), ordered(detmath.cos(x)), equal_nan=True)
    grid = x[:60].reshape(6, 10)
    s2, c2 = detmath.sincos(grid)
    assert s2.shape == (6, 10) and np.array_equal(ordered(s2), ordered(detmath.sin(grid)), equal_nan=True)
    assert np.array_equal(ordered(c2), ordered(detmath.cos(grid)), equal_nan=True)
    few = np.array(SPECIALS[:detmath.FEW])
    s3, c3 = detmath.sincos(few)
    assert np.array_equal(ordered(s3), ordered(detmath.sin(few)), equal_nan=True)
    assert np.array_equal(ordered(c3), ordered(detmath.cos(few)), equal_nan=True)
    for v in (*SPECIALS, *x[::997].tolist()):
        sv, cv = detmath.sincos(v)
        assert isinstance(sv, float) and same_float(sv, detmath.sin(v)) and same_float(cv, detmath.cos(v)), v
    assert detmath.sincos(np.float64(0.5)) == (detmath.sin(0.5), detmath.cos(0.5))


DISPATCH_PROBE = r"""
import hashlib, json
import numpy as np
from numpy._core._multiarray_umath import __cpu_features__
from bus import detmath
from bus.r250 import R250

def h(a):
    return hashlib.sha256(np.ascontiguousarray(a, dtype=np.float64).tobytes()).hexdigest()

u = R250(2026).uniform_array(400_000)
e = -745.0 + 1455.0 * u[:100_000]
p = detmath.exp(-690.0 + 1380.0 * u[100_000:200_000])  # not 10.0 ** u: np.power is dispatched too
y = -5.0 + 10.0 * u[200_000:300_000]
x = -5.0 + 10.0 * u[300_000:]
rng = R250(7)
out = {
    "detmath.exp": h(detmath.exp(e)), "detmath.log": h(detmath.log(p)),
    "detmath.atan2": h(detmath.atan2(y, x)), "detmath.wrap_angle": h(detmath.wrap_angle(1e3 * y)),
    "detmath.sin": h(detmath.sin(1e3 * y)), "detmath.cos": h(detmath.cos(1e3 * y)),
    "detmath.sincos": h(np.concatenate(detmath.sincos(1e3 * y))),
    "R250.normal_array": h(rng.normal_array(200_001)), "R250.uniform_array": h(rng.uniform_array(1000)),
    "R250.normal": h([rng.normal(0.5, 2.0) for _ in range(1001)]),
    "detmath.sin scalar": h([detmath.sin(v) for v in (1e3 * y[:3000]).tolist()]),
    "detmath.cos scalar": h([detmath.cos(v) for v in (1e3 * y[:3000]).tolist()]),
}
with np.errstate(all="ignore"):
    observed = {"np.exp": h(np.exp(e)), "np.log": h(np.log(p)), "np.arctan2": h(np.arctan2(y, x)),
                "np.cos": h(np.cos(1e3 * y)), "np.sin": h(np.sin(1e3 * y))}
features = {k: bool(v) for k, v in __cpu_features__.items() if k in ("AVX2", "FMA3", "X86_V3", "X86_V4", "AVX512_ICL", "AVX512_SPR")}
from tests.dispatch import show_setting
print(json.dumps({"deterministic": out, "observed": observed, "features": features, "setting": show_setting()}))
"""


def probe(extra_env: dict) -> dict:
    done = subprocess.run([sys.executable, "-c", DISPATCH_PROBE], capture_output=True, text=True,
                          env=child_env(extra_env), timeout=120, cwd=REPO)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_bits_do_not_depend_on_cpu_dispatch(capsys):
    """detmath and R250 give the same SHA-256 of their output bytes under each setting, and each setting
    is first shown to change numpy's or libm's own bits (tests/dispatch.py); the table shows which of
    numpy's functions changed.

    Observed on the Xeon (AVX-512) this was written on: without AVX-512, np.exp and np.log change;
    with glibc's FMA/AVX2 variants off, np.cos, np.sin and np.arctan2 change (about 0.06 % of float64
    cos/sin values differ by 1 ulp), so float64 np.sin/np.cos are not CPU-independent either;
    detmath.sin/cos are.
    """
    showable = [name for name in SETTINGS if showable_results(name)]    # AVX-512 off shows nothing without it
    assert len(showable) >= 3, showable
    results = {"default": probe({}), **{name: probe(SETTINGS[name][0]) for name in showable}}
    lines = ["setting                             | numpy dispatch | numpy/libm outputs that differ from default"]
    for name, result in results.items():
        assert result["deterministic"] == results["default"]["deterministic"], name
        if name != "default":
            assert_took_effect(name, result["setting"])     # else the comparison would be with itself
        changed = [k for k, v in result["observed"].items() if v != results["default"]["observed"][k]]
        level = next((k for k in ("AVX512_SPR", "X86_V4", "X86_V3") if result["features"].get(k)), "baseline")
        lines.append(f"{name:35} | {level:14} | {', '.join(changed) or 'none'}")
    with capsys.disabled():
        print("\n" + "\n".join(lines))

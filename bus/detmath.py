"""Float64 log, exp, sin, cos, atan2 and angle wrapping with the same bits on every CPU, for step code.

numpy picks SIMD kernels for `np.exp`, `np.log` and `np.arctan2` at run time, and glibc picks FMA or
non-FMA variants of `sin`, `cos`, `atan2` (called by float64 `np.sin`, `np.cos` and `math.*`), so
their last bits depend on the CPU (DESIGN §6). These functions use only operations whose results
IEEE 754 fixes exactly: `+ - * /`, `sqrt`, `floor`, `rint`, `fmod`, comparisons, selection and
integer bit manipulation of the float64 representation. The algorithms are those of fdlibm (Sun Microsystems, 1993: `e_exp.c`,
`e_log.c`, `e_rem_pio2.c`, `k_sin.c`, `k_cos.c`, `e_atan2.c`, `s_atan.c`), below 1 ulp of the exact
result, vectorised with both sides of every branch computed and selected by `np.where`.

Every function accepts numpy arrays (any shape, returned as float64 arrays of the broadcast shape)
or scalars (returned as Python floats).
"""
from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np

_INF = float("inf")
_NAN = float("nan")

# exp (fdlibm e_exp.c)
_EXP_OVERFLOW = 7.09782712893383973096e02  # above: exp overflows to inf
_EXP_UNDERFLOW = -7.45133219101941108420e02  # below: exp underflows to 0
_LN2_HI = 6.93147180369123816490e-01  # 0x3fe62e42fee00000: k * _LN2_HI is exact for |k| < 2**20
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
_P1 = 1.66666666666666019037e-01
_P2 = -2.77777777770155933842e-03
_P3 = 6.61375632143793436117e-05
_P4 = -1.65339022054652515390e-06
_P5 = 4.13813679705723846039e-08

# log (fdlibm e_log.c)
_TWO54 = 1.80143985094819840000e16
_MIN_NORMAL = 2.2250738585072014e-308
_LG1 = 6.666666666666735130e-01
_LG2 = 3.999999999940941908e-01
_LG3 = 2.857142874366239149e-01
_LG4 = 2.222219843214978396e-01
_LG5 = 1.818357216161805012e-01
_LG6 = 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01

# atan (fdlibm s_atan.c): atan(0.5), atan(1), atan(1.5), atan(inf) as hi + lo
_ATAN_HI = (4.63647609000806093515e-01, 7.85398163397448278999e-01,
            9.82793723247329054082e-01, 1.57079632679489655800e00)
_ATAN_LO = (2.26987774529616870924e-17, 3.06161699786838301793e-17,
            1.39033110312309984516e-17, 6.12323399573676603587e-17)
_AT = (3.33333333333329318027e-01, -1.99999999998764832476e-01, 1.42857142725034663711e-01,
       -1.11111104054623557880e-01, 9.09088713343650656196e-02, -7.69187620504482999495e-02,
       6.66107313738753120669e-02, -5.83357013379057348645e-02, 4.97687799461593236017e-02,
       -3.65315727442169155270e-02, 1.62858201153657823623e-02)

# sin, cos (fdlibm e_rem_pio2.c, k_sin.c, k_cos.c): pi/2 in three 33-bit heads with tails
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00
_PIO2_1T = 6.07710050650619224932e-11
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_2T = 2.02226624879595063154e-21
_PIO2_3 = 2.02226624871116645580e-21
_PIO2_3T = 8.47842766036889956997e-32
_PI_O_4_BOUND = 0x3FE921FB  # high word of pi/4
_MEDIUM_BOUND = 0x413921FB  # high word of 2**20 * pi/2: n * _PIO2_1 stays exact below it
_S = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
      2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_C = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
      -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)

# atan2 (fdlibm e_atan2.c)
_PI = 3.1415926535897931160e00
_PI_LO = 1.2246467991473531772e-16
_PI_O_2 = 1.5707963267948965580e00
_PI_O_4 = 7.8539816339744827900e-01

# wrap_angle: 2*pi as a 30-bit head (k * head exact for |k| < 2**23) plus a tail
_TWO_PI = 2.0 * _PI  # the float64 2*pi, the period of the fmod pre-reduction
_TWO_PI_HI = float.fromhex("0x1.921fb548p+2")
_TWO_PI_LO = -3.4822062782016664e-09
_WRAP_EXACT_LIMIT = 2.0**25  # |a| below: Cody-Waite reduction (k < 2**23); above: fmod by the float 2*pi


def _as_float64(value: Any) -> tuple[np.ndarray, bool]:
    """Any number or array -> (a fresh contiguous float64 array, whether the input was a scalar)."""
    array = np.array(value, dtype=np.float64, copy=True, order="C")
    return array, array.ndim == 0


def _result(array: np.ndarray, scalar: bool) -> np.ndarray | float:
    return float(array) if scalar else array


BLOCK = 4096  # elements per pass: the temporaries of one pass stay in the CPU's cache
FEW = 16  # arrays up to this size go element by element through the plain-float path (same bits, faster)


def _each(scalar_fn, a: np.ndarray, *args) -> np.ndarray:
    """scalar_fn applied to every element of a small array: float64 of a's shape."""
    return np.array([scalar_fn(v, *args) for v in a.reshape(-1).tolist()], dtype=np.float64).reshape(a.shape)


def _blockwise(kernel, *arrays: np.ndarray) -> np.ndarray:
    """kernel(*arrays) computed BLOCK elements at a time (arrays of one shape); elementwise, so the
    same bits as one pass over everything."""
    if arrays[0].size <= BLOCK:
        return kernel(*arrays)
    flats = [a.reshape(-1) for a in arrays]
    out = np.empty(flats[0].shape, dtype=np.float64)
    for start in range(0, out.size, BLOCK):
        out[start:start + BLOCK] = kernel(*(f[start:start + BLOCK] for f in flats))
    return out.reshape(arrays[0].shape)


def _pow2(k: np.ndarray) -> np.ndarray:
    """2.0**k as float64 for integer k in [-1022, 1023], built from the exponent bits (exact)."""
    return ((k + 1023) << 52).view(np.float64)


def exp(x: Any) -> np.ndarray | float:
    """e**x, elementwise, below 1 ulp; exp(-inf) = 0, exp(inf) = inf, exp(nan) = nan."""
    a, scalar = _as_float64(x)
    if a.size <= BLOCK and np.count_nonzero((a >= -700.0) & (a <= 700.0)) == a.size:
        y, ki = _exp_parts(a)      # |k| <= 1010: no flags, and scaling by 2**k at once is exact (see _exp)
        return _result(y * _pow2(ki), scalar)
    with np.errstate(all="ignore"):
        return _result(_blockwise(_exp, a), scalar)


def _exp_parts(xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(y, k) with exp(xs) = y * 2**k (int64 k), before any over- or underflow handling."""
    k = np.floor(xs * _INV_LN2 + 0.5)
    hi = xs - k * _LN2_HI
    lo = k * _LN2_LO
    r = hi - lo
    t = r * r
    c = r - t * (_P1 + t * (_P2 + t * (_P3 + t * (_P4 + t * _P5))))
    y = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi)
    return y, k.astype(np.int64)


def _exp(a: np.ndarray) -> np.ndarray:
    inside = (a >= _EXP_UNDERFLOW) & (a <= _EXP_OVERFLOW)
    every_inside = bool(inside.all())
    xs = a if every_inside else np.where(inside, a, 0.0)
    y, ki = _exp_parts(xs)
    if every_inside and ki.min(initial=0) >= -1020 and ki.max(initial=0) <= 1020:
        # no element under- or overflows: scaling by 2**(k >> 1) and then 2**(k - (k >> 1)) is exact,
        # and so is scaling by 2**k at once
        return y * _pow2(ki)
    k1 = ki >> 1
    out = (y * _pow2(k1)) * _pow2(ki - k1)
    if not every_inside:
        out = np.where(inside, out, np.where(a > _EXP_OVERFLOW, _INF, np.where(a < _EXP_UNDERFLOW, 0.0, _NAN)))
    return out


def _log_float(x: float) -> float:
    """`log` of one float in plain Python floats: the same operations in the same order, so the
    same bits, without numpy's per-call overhead (R250's scalar normals use it)."""
    if not 0.0 < x < _INF:
        return -_INF if x == 0.0 else (_INF if x == _INF else _NAN)
    k = 0
    if x < _MIN_NORMAL:
        x *= _TWO54
        k = -54
    bits = struct.unpack("<q", struct.pack("<d", x))[0]
    hx = bits >> 32
    lx = bits & 0xFFFFFFFF
    k += (hx >> 20) - 1023
    hx &= 0x000FFFFF
    i = (hx + 0x95F64) & 0x100000
    k += i >> 20
    f = struct.unpack("<d", struct.pack("<q", ((hx | (i ^ 0x3FF00000)) << 32) | lx))[0] - 1.0
    dk = float(k)
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    big_r = t2 + t1
    if ((hx - 0x6147A) | (0x6B851 - hx)) > 0:
        hfsq = 0.5 * f * f
        return dk * _LN2_HI - ((hfsq - (s * (hfsq + big_r) + dk * _LN2_LO)) - f)
    return dk * _LN2_HI - ((s * (f - big_r) - dk * _LN2_LO) - f)


def log(x: Any) -> np.ndarray | float:
    """Natural logarithm, elementwise, below 1 ulp; log(0) = -inf, log(x < 0) = nan, log(inf) = inf."""
    if isinstance(x, (float, int)) and not isinstance(x, bool):
        return _log_float(float(x))
    a, scalar = _as_float64(x)
    if a.size <= FEW:
        return _result(_each(_log_float, a), scalar)
    if a.size <= BLOCK and np.count_nonzero((a >= _MIN_NORMAL) & (a < _INF)) == a.size:
        return _result(_log_scaled(a, None), scalar)   # positive, normal and finite: no flags, no selections
    with np.errstate(all="ignore"):
        return _result(_blockwise(_log, a), scalar)


def _log(a: np.ndarray) -> np.ndarray:
    ok = (a > 0.0) & (a < _INF)
    every_ok = bool(ok.all())  # the selections below are skipped where they would change nothing
    xs = a if every_ok else np.where(ok, a, 1.0)
    subnormal = xs < _MIN_NORMAL
    any_subnormal = bool(subnormal.any())
    if any_subnormal:
        xs = np.where(subnormal, xs * _TWO54, xs)
    out = _log_scaled(xs, np.where(subnormal, 54, 0) if any_subnormal else None)
    if not every_ok:
        out = np.where(ok, out, np.where(a == 0.0, -_INF, np.where(a == _INF, _INF, _NAN)))
    return out


def _log_scaled(xs: np.ndarray, scaled: np.ndarray | None) -> np.ndarray:
    """log of positive normal finite xs, less `scaled` (the powers of two a subnormal was scaled by, or None)."""
    bits = xs.view(np.int64)
    hx = bits >> 32
    lx = bits & 0xFFFFFFFF
    k = (hx >> 20) - 1023
    if scaled is not None:
        k = k - scaled
    hx = hx & 0x000FFFFF
    i = (hx + 0x95F64) & 0x100000
    k = k + (i >> 20)
    f = (((hx | (i ^ 0x3FF00000)) << 32) | lx).view(np.float64) - 1.0  # x / 2**k - 1, in [-0.29, 0.42)
    dk = k.astype(np.float64)
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    big_r = t2 + t1
    use_hfsq = ((hx - 0x6147A) | (0x6B851 - hx)) > 0
    n_hfsq = int(np.count_nonzero(use_hfsq))  # each formula is computed only when some element takes it
    k_hi, k_lo = dk * _LN2_HI, dk * _LN2_LO
    if n_hfsq:
        hfsq = 0.5 * f * f
        with_hfsq = k_hi - ((hfsq - (s * (hfsq + big_r) + k_lo)) - f)
    if n_hfsq < use_hfsq.size:
        without = k_hi - ((s * (f - big_r) - k_lo) - f)
    if n_hfsq == use_hfsq.size:
        out = with_hfsq
    elif n_hfsq == 0:
        out = without
    else:
        out = np.where(use_hfsq, with_hfsq, without)
    return out


def _atan_nonneg(t: np.ndarray) -> np.ndarray:
    """atan(t) for t >= 0 (inf allowed), fdlibm's reduction to five intervals."""
    reduced = [
        t,                              # t < 7/16
        (2.0 * t - 1.0) / (2.0 + t),    # 7/16 <= t < 11/16
        (t - 1.0) / (t + 1.0),          # 11/16 <= t < 19/16
        (t - 1.5) / (1.0 + 1.5 * t),    # 19/16 <= t < 39/16
        -1.0 / t,                       # 39/16 <= t
    ]
    interval = ((t >= 0.4375).astype(np.int64) + (t >= 0.6875) + (t >= 1.1875) + (t >= 2.4375))
    xr = np.choose(interval, reduced)
    z = xr * xr
    w = z * z
    s1 = z * (_AT[0] + w * (_AT[2] + w * (_AT[4] + w * (_AT[6] + w * (_AT[8] + w * _AT[10])))))
    s2 = w * (_AT[1] + w * (_AT[3] + w * (_AT[5] + w * (_AT[7] + w * _AT[9]))))
    small = xr - xr * (s1 + s2)
    ids = np.maximum(interval - 1, 0)
    atan_hi = np.asarray(_ATAN_HI)[ids]
    atan_lo = np.asarray(_ATAN_LO)[ids]
    other = atan_hi - ((xr * (s1 + s2) - atan_lo) - xr)
    out = np.where(interval == 0, small, other)
    out = np.where(t < 2.0**-29, t, out)
    return np.where(t >= 2.0**66, _ATAN_HI[3] + _ATAN_LO[3], out)


def _atan_nonneg_float(t: float) -> float:
    """`_atan_nonneg` of one float in plain Python floats (only the interval it falls in)."""
    if t < 2.0**-29:
        return t
    if t >= 2.0**66:
        return _ATAN_HI[3] + _ATAN_LO[3]
    interval = (t >= 0.4375) + (t >= 0.6875) + (t >= 1.1875) + (t >= 2.4375)
    if interval == 0:
        xr = t
    elif interval == 1:
        xr = (2.0 * t - 1.0) / (2.0 + t)
    elif interval == 2:
        xr = (t - 1.0) / (t + 1.0)
    elif interval == 3:
        xr = (t - 1.5) / (1.0 + 1.5 * t)
    else:
        xr = -1.0 / t
    z = xr * xr
    w = z * z
    s1 = z * (_AT[0] + w * (_AT[2] + w * (_AT[4] + w * (_AT[6] + w * (_AT[8] + w * _AT[10])))))
    s2 = w * (_AT[1] + w * (_AT[3] + w * (_AT[5] + w * (_AT[7] + w * _AT[9]))))
    if interval == 0:
        return xr - xr * (s1 + s2)
    return _ATAN_HI[interval - 1] - ((xr * (s1 + s2) - _ATAN_LO[interval - 1]) - xr)


def _atan2_float(y: float, x: float) -> float:
    """`atan2` of two floats in plain Python floats: the operations of the array path in the same order
    (only the case the pair falls in), so the same bits without numpy's per-call overhead."""
    if y != y or x != x:
        return _NAN
    y_neg, x_neg = math.copysign(1.0, y) < 0.0, math.copysign(1.0, x) < 0.0
    if y == 0.0:
        return (-_PI if y_neg else _PI) if x_neg else y
    half_pi = -_PI_O_2 if y_neg else _PI_O_2
    if x == 0.0:
        return half_pi
    y_inf, x_inf = abs(y) == _INF, abs(x) == _INF
    if x_inf:
        return (-1.0 if y_neg else 1.0) * ((3.0 * _PI_O_4 if x_neg else _PI_O_4) if y_inf else (_PI if x_neg else 0.0))
    if y_inf:
        return half_pi
    k = (_high_word_float(y) - _high_word_float(x)) >> 20
    if k > 60:
        return half_pi
    z = 0.0 if x_neg and k < -60 else _atan_nonneg_float(abs(y / x))
    if x_neg:
        return (z - _PI_LO) - _PI if y_neg else _PI - (z - _PI_LO)
    return -z if y_neg else z


def atan2(y: Any, x: Any) -> np.ndarray | float:
    """The angle of the point (x, y) in [-pi, pi], elementwise, as C99 atan2 (signed zeros, infinities)."""
    if (isinstance(y, (float, int, np.floating)) and isinstance(x, (float, int, np.floating))
            and not isinstance(y, bool) and not isinstance(x, bool)):
        return _atan2_float(float(y), float(x))
    ya, y_scalar = _as_float64(y)
    xa, x_scalar = _as_float64(x)
    ya, xa = (np.array(v, order="C") for v in np.broadcast_arrays(ya, xa))
    with np.errstate(all="ignore"):
        return _result(_blockwise(_atan2, ya, xa), y_scalar and x_scalar)


def _atan2(ya: np.ndarray, xa: np.ndarray) -> np.ndarray:
    y_neg = np.signbit(ya)
    x_neg = np.signbit(xa)
    y_zero = ya == 0.0
    x_zero = xa == 0.0
    y_inf = np.isinf(ya)
    x_inf = np.isinf(xa)
    nan = np.isnan(ya) | np.isnan(xa)

    regular = ~(y_zero | x_zero | y_inf | x_inf | nan)
    yr = np.where(regular, ya, 1.0)
    xr = np.where(regular, xa, 1.0)
    iy = (yr.view(np.int64) >> 32) & 0x7FFFFFFF
    ix = (xr.view(np.int64) >> 32) & 0x7FFFFFFF
    k = (iy - ix) >> 20
    z = _atan_nonneg(np.abs(yr / xr))
    z = np.where(x_neg & (k < -60), 0.0, z)
    general = np.where(
        x_neg,
        np.where(y_neg, (z - _PI_LO) - _PI, _PI - (z - _PI_LO)),
        np.where(y_neg, -z, z),
    )
    half_pi = np.where(y_neg, -_PI_O_2, _PI_O_2)
    general = np.where(k > 60, half_pi, general)  # |y/x| > 2**60: pi/2 rounded, on either side of x

    out = np.where(y_inf, half_pi, general)
    both_inf = np.where(x_neg, 3.0 * _PI_O_4, _PI_O_4)
    x_inf_finite_y = np.where(x_neg, _PI, 0.0)
    out = np.where(x_inf, np.where(y_neg, -1.0, 1.0) * np.where(y_inf, both_inf, x_inf_finite_y), out)
    out = np.where(x_zero, half_pi, out)
    out = np.where(y_zero, np.where(x_neg, np.where(y_neg, -_PI, _PI), ya), out)
    out = np.where(nan, _NAN, out)
    return out


def _high_word(x: np.ndarray) -> np.ndarray:
    """Bits 63..32 of each float64 without the sign: int64."""
    return (x.view(np.int64) >> 32) & 0x7FFFFFFF


def _rem_pio2(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x -> (n, y0, y1) with x = n * pi/2 + y0 + y1, |y0 + y1| <= pi/4 (fdlibm's medium path,
    valid while the high word of |x| is below _MEDIUM_BOUND; all three refinements are computed
    and the one fdlibm would stop at is selected)."""
    fn = np.rint(x * _INV_PIO2)
    j = _high_word(x) >> 20
    r1 = x - fn * _PIO2_1
    w1 = fn * _PIO2_1T
    y1_0 = r1 - w1
    second = (j - (_high_word(y1_0) >> 20)) > 16
    if not second.any():  # no element needs the second refinement: the selection below would pick r1
        return fn.astype(np.int64), y1_0, (r1 - y1_0) - w1
    w2 = fn * _PIO2_2
    r2 = r1 - w2
    w2 = fn * _PIO2_2T - ((r1 - r2) - w2)
    y2_0 = r2 - w2
    w3 = fn * _PIO2_3
    r3 = r2 - w3
    w3 = fn * _PIO2_3T - ((r2 - r3) - w3)
    y3_0 = r3 - w3
    third = second & ((j - (_high_word(y2_0) >> 20)) > 49)
    r = np.where(third, r3, np.where(second, r2, r1))
    w = np.where(third, w3, np.where(second, w2, w1))
    y0 = np.where(third, y3_0, np.where(second, y2_0, y1_0))
    return fn.astype(np.int64), y0, (r - y0) - w


def _kernel_sin(x: np.ndarray, y: np.ndarray, tail: np.ndarray) -> np.ndarray:
    """sin(x + y) for |x + y| <= pi/4; where `tail` is False, y is taken as 0 (fdlibm's iy == 0)."""
    z = x * x
    w = z * z
    r = _S[1] + z * (_S[2] + z * _S[3]) + z * w * (_S[4] + z * _S[5])
    v = z * x
    return np.where(tail, x - ((z * (0.5 * y - v * r) - y) - v * _S[0]), x + v * (_S[0] + z * r))


def _kernel_cos(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """cos(x + y) for |x + y| <= pi/4."""
    z = x * x
    w = z * z
    r = z * (_C[0] + z * (_C[1] + z * _C[2])) + w * w * (_C[3] + z * (_C[4] + z * _C[5]))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - x * y))


def _high_word_float(x: float) -> int:
    """Bits 62..32 of one float64 (its high word without the sign)."""
    return (struct.unpack("<q", struct.pack("<d", x))[0] >> 32) & 0x7FFFFFFF


def _reduce_float(x: float) -> tuple[float, int, float, float, bool]:
    """One finite float -> (x after the fmod pre-reduction, n mod 4, y0, y1, tail): the reduction of
    the array path in plain Python floats (only the branch the element takes)."""
    if _high_word_float(x) >= _MEDIUM_BOUND:
        x = math.fmod(x, _TWO_PI)
    high = _high_word_float(x)
    if high <= _PI_O_4_BOUND:
        return x, 0, x, 0.0, False
    fn = float(round(x * _INV_PIO2))  # round half to even, as np.rint
    j = high >> 20
    r = x - fn * _PIO2_1
    w = fn * _PIO2_1T
    y0 = r - w
    if (j - (_high_word_float(y0) >> 20)) > 16:
        r1 = r
        w = fn * _PIO2_2
        r = r1 - w
        w = fn * _PIO2_2T - ((r1 - r) - w)
        y0 = r - w
        if (j - (_high_word_float(y0) >> 20)) > 49:
            r2 = r
            w = fn * _PIO2_3
            r = r2 - w
            w = fn * _PIO2_3T - ((r2 - r) - w)
            y0 = r - w
    return x, int(fn) & 3, y0, (r - y0) - w, True


def _kernel_sin_float(y0: float, y1: float, tail: bool) -> float:
    z = y0 * y0
    w = z * z
    r = _S[1] + z * (_S[2] + z * _S[3]) + z * w * (_S[4] + z * _S[5])
    v = z * y0
    return y0 - ((z * (0.5 * y1 - v * r) - y1) - v * _S[0]) if tail else y0 + v * (_S[0] + z * r)


def _kernel_cos_float(y0: float, y1: float) -> float:
    z = y0 * y0
    w = z * z
    r = z * (_C[0] + z * (_C[1] + z * _C[2])) + w * w * (_C[3] + z * (_C[4] + z * _C[5]))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - y0 * y1))


def _sin_cos_float(x: float, want_sin: bool) -> float:
    """sin or cos of one float in plain Python floats: the operations of the array path in the same
    order (only the branch each element takes), so the same bits without numpy's per-call overhead."""
    if not -_INF < x < _INF:
        return _NAN
    x, n, y0, y1, tail = _reduce_float(x)
    if n in ((0, 2) if want_sin else (1, 3)):
        part = _kernel_sin_float(y0, y1, tail)
    else:
        part = _kernel_cos_float(y0, y1)
    if want_sin:
        if abs(x) < 2.0**-26:
            return x
        return part if n < 2 else -part
    return part if n in (0, 3) else -part


def _sincos_float(x: float) -> tuple[float, float]:
    """(sin x, cos x) of one float from one reduction: the bits of _sin_cos_float for each."""
    if not -_INF < x < _INF:
        return _NAN, _NAN
    x, n, y0, y1, tail = _reduce_float(x)
    sin_part, cos_part = _kernel_sin_float(y0, y1, tail), _kernel_cos_float(y0, y1)
    sin_x = (sin_part, cos_part, -sin_part, -cos_part)[n]
    cos_x = (cos_part, -sin_part, -cos_part, sin_part)[n]
    return (x if abs(x) < 2.0**-26 else sin_x), cos_x


def _sin_cos(x: Any, want_sin: bool) -> np.ndarray | float:
    if isinstance(x, (float, int)) and not isinstance(x, bool):
        return _sin_cos_float(float(x), want_sin)
    a, scalar = _as_float64(x)
    if a.size <= FEW:
        return _result(_each(_sin_cos_float, a, want_sin), scalar)
    with np.errstate(all="ignore"):
        return _result(_blockwise(_sin_block if want_sin else _cos_block, a), scalar)


def _sin_block(a: np.ndarray) -> np.ndarray:
    return _sin_cos_block(a, True)


def _cos_block(a: np.ndarray) -> np.ndarray:
    return _sin_cos_block(a, False)


def _reduced_parts(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """a -> (finite, x after the fmod pre-reduction, n mod 4, the sine and the cosine kernel of the
    reduced argument): one reduction serves sin, cos and sincos."""
    finite = np.isfinite(a)
    xs = np.where(finite, a, 0.0)
    medium = _high_word(xs) < _MEDIUM_BOUND
    if not medium.all():  # fmod only where needed: the other elements are kept as they are
        xs = np.where(medium, xs, np.fmod(xs, _TWO_PI))
    small = _high_word(xs) <= _PI_O_4_BOUND
    n, y0, y1 = _rem_pio2(xs)
    n = np.where(small, 0, n) & 3
    y0 = np.where(small, xs, y0)
    y1 = np.where(small, 0.0, y1)
    return finite, xs, n, _kernel_sin(y0, y1, ~small), _kernel_cos(y0, y1)


def _sin_of_parts(finite, xs, n, sin_part, cos_part) -> np.ndarray:
    out = np.choose(n, [sin_part, cos_part, -sin_part, -cos_part])
    out = np.where(np.abs(xs) < 2.0**-26, xs, out)  # sin(x) = x, keeps the sign of zero
    return np.where(finite, out, _NAN)


def _cos_of_parts(finite, xs, n, sin_part, cos_part) -> np.ndarray:
    out = np.choose(n, [cos_part, -sin_part, -cos_part, sin_part])
    return np.where(finite, out, _NAN)


_TINY_HIGH = 0x3E500000  # high word of 2**-26: |x| < 2**-26 exactly when the high word without the sign is below it


def _sin_cos_block(a: np.ndarray, want_sin: bool) -> np.ndarray:
    both = _sincos_medium(a)
    if both is not None:
        return both[0] if want_sin else both[1]
    parts = _reduced_parts(a)
    return _sin_of_parts(*parts) if want_sin else _cos_of_parts(*parts)


def _sincos_block(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    both = _sincos_medium(a)
    if both is not None:
        return both
    parts = _reduced_parts(a)
    return _sin_of_parts(*parts), _cos_of_parts(*parts)


def _sincos_medium(x: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(sin, cos) of a block whose elements are all finite, below the fmod bound and need at most the
    first refinement of rem_pio2 (angles of a few turns, the common case); None for any other block.

    The operations of _reduced_parts, _kernel_sin, _kernel_cos and the selections, in the same order
    on the same values: a branch is computed only where some element takes it, the shared z = y0 * y0
    and w = z * z once, and the quadrant's table lookup as a swap and a negation (exact)."""
    hw = (x.view(np.int64) >> 32) & 0x7FFFFFFF
    if not x.size or np.maximum.reduce(hw, axis=None) >= _MEDIUM_BOUND:   # inf, nan or a large angle: the general path
        return None
    small = hw <= _PI_O_4_BOUND
    n_small = int(np.count_nonzero(small))
    if n_small == x.size:                                 # every element is its own reduced argument
        y0, y1, n = x, np.zeros_like(x), None
    else:
        fn = np.rint(x * _INV_PIO2)
        r1 = x - fn * _PIO2_1
        w1 = fn * _PIO2_1T
        y0 = r1 - w1
        if np.count_nonzero((hw >> 20) - (_high_word(y0) >> 20) > 16):
            return None                                   # an angle near a multiple of pi/2: more refinement
        y1 = (r1 - y0) - w1
        n = fn.astype(np.int64)
        if n_small:
            y0 = np.where(small, x, y0)
            y1 = np.where(small, 0.0, y1)
            n = np.where(small, 0, n)
        n &= 3
    z = y0 * y0
    w = z * z
    r = _S[1] + z * (_S[2] + z * _S[3]) + z * w * (_S[4] + z * _S[5])
    v = z * y0
    if n is None:
        sin_part = y0 + v * (_S[0] + z * r)
    else:
        sin_part = y0 - ((z * (0.5 * y1 - v * r) - y1) - v * _S[0])
        if n_small:
            sin_part = np.where(small, y0 + v * (_S[0] + z * r), sin_part)
    rc = z * (_C[0] + z * (_C[1] + z * _C[2])) + w * w * (_C[3] + z * (_C[4] + z * _C[5]))
    hz = 0.5 * z
    wc = 1.0 - hz
    cos_part = wc + (((1.0 - wc) - hz) + (z * rc - y0 * y1))
    if n is None:
        sin_x, cos_x = sin_part, cos_part
    else:
        odd = (n & 1).astype(np.bool_)
        sin_x = np.where(odd, cos_part, sin_part)         # [s, c, -s, -c][n]
        cos_x = np.where(odd, sin_part, cos_part)         # [c, -s, -c, s][n]
        np.negative(sin_x, out=sin_x, where=(n & 2).astype(np.bool_))
        np.negative(cos_x, out=cos_x, where=((n + 1) & 2).astype(np.bool_))
    tiny = hw < _TINY_HIGH
    if np.count_nonzero(tiny):                            # sin(x) = x, keeps the sign of zero
        sin_x = np.where(tiny, x, sin_x)
    return sin_x, cos_x


def sincos(x: Any) -> tuple[np.ndarray, np.ndarray] | tuple[float, float]:
    """(sin(x), cos(x)) from one range reduction: the same bits as `sin(x)` and `cos(x)` called apart,
    for about the cost of one of them. Arrays give two float64 arrays of x's shape, scalars two floats."""
    if isinstance(x, (float, int)) and not isinstance(x, bool):
        return _sincos_float(float(x))
    a, scalar = _as_float64(x)
    if scalar:
        return _sincos_float(float(a))
    if a.size <= FEW:
        pairs = [_sincos_float(v) for v in a.reshape(-1).tolist()]
        return (np.array([p[0] for p in pairs], dtype=np.float64).reshape(a.shape),
                np.array([p[1] for p in pairs], dtype=np.float64).reshape(a.shape))
    if a.size <= BLOCK:
        both = _sincos_medium(a)              # finite angles of a few turns raise no floating-point flags
        if both is not None:
            return both
    with np.errstate(all="ignore"):
        if a.size <= BLOCK:
            return _sincos_block(a)
        flat = a.reshape(-1)
        sin_out, cos_out = np.empty(flat.shape), np.empty(flat.shape)
        for start in range(0, flat.size, BLOCK):
            sin_out[start:start + BLOCK], cos_out[start:start + BLOCK] = _sincos_block(flat[start:start + BLOCK])
        return sin_out.reshape(a.shape), cos_out.reshape(a.shape)


def sin(x: Any) -> np.ndarray | float:
    """sin(x), elementwise, below 1 ulp for |x| < 2**20 * pi/2 (1.6e6 rad); inf, nan -> nan.

    Larger arguments are first reduced exactly by the float64 2*pi with `fmod`, which moves the
    angle by about |x| * 4e-17 rad (below a quarter of the argument's own ulp).
    """
    return _sin_cos(x, True)


def cos(x: Any) -> np.ndarray | float:
    """cos(x), elementwise, with the accuracy of `sin`; inf, nan -> nan."""
    return _sin_cos(x, False)


def wrap_angle(angle_rad: Any) -> np.ndarray | float:
    """An angle in rad -> the same direction in [-pi, pi) (pi = the float64 math.pi); inf, nan -> nan.

    For |angle| < 2**25 rad the reduction subtracts k times the exact 2*pi (a two-part constant,
    k * head exact), so the result is within 1 ulp of pi of the exactly reduced angle; a direction
    within rounding of the +-pi boundary gives -pi (wrap_angle(math.pi) == -math.pi). Larger
    angles are reduced exactly by the float64 2*pi with `fmod`, off by (angle / 2pi) * 2.4e-16,
    below a quarter of the angle's own ulp.
    """
    a, scalar = _as_float64(angle_rad)
    with np.errstate(all="ignore"):
        finite = np.isfinite(a)
        near = np.abs(a) < _WRAP_EXACT_LIMIT
        xs = np.where(finite & near, a, 0.0)
        k = np.floor((xs + _PI) / _TWO_PI)
        r = (xs - k * _TWO_PI_HI) - k * _TWO_PI_LO
        r = np.where(near, r, np.fmod(np.where(finite, a, 0.0), _TWO_PI))
        r = np.where(r >= _PI, (r - _TWO_PI_HI) - _TWO_PI_LO, r)
        r = np.where(r < -_PI, (r + _TWO_PI_HI) + _TWO_PI_LO, r)
        r = np.where((r >= _PI) | (r < -_PI), -_PI, r)
        out = np.where(finite, r, _NAN)
    return _result(out, scalar)

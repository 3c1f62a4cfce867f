//! Float64 exp, log, sin, cos, atan2 and angle wrapping with the bits of bus/detmath.py on every CPU
//! (fdlibm, docs/wire-protocol.md §10). Only `+ - * /`, `sqrt`, `floor`, round-half-even, `%` (fmod),
//! comparisons and bit operations, in the Python's order; Rust never fuses `a * b + c` into an FMA.

const INF: f64 = f64::INFINITY;

const EXP_OVERFLOW: f64 = 7.09782712893383973096e02;
const EXP_UNDERFLOW: f64 = -7.45133219101941108420e02;
const LN2_HI: f64 = 6.93147180369123816490e-01;
const LN2_LO: f64 = 1.90821492927058770002e-10;
const INV_LN2: f64 = 1.44269504088896338700e00;
const P1: f64 = 1.66666666666666019037e-01;
const P2: f64 = -2.77777777770155933842e-03;
const P3: f64 = 6.61375632143793436117e-05;
const P4: f64 = -1.65339022054652515390e-06;
const P5: f64 = 4.13813679705723846039e-08;

const TWO54: f64 = 1.80143985094819840000e16;
const MIN_NORMAL: f64 = 2.2250738585072014e-308;
const LG1: f64 = 6.666666666666735130e-01;
const LG2: f64 = 3.999999999940941908e-01;
const LG3: f64 = 2.857142874366239149e-01;
const LG4: f64 = 2.222219843214978396e-01;
const LG5: f64 = 1.818357216161805012e-01;
const LG6: f64 = 1.531383769920937332e-01;
const LG7: f64 = 1.479819860511658591e-01;

const ATAN_HI: [f64; 4] = [4.63647609000806093515e-01, 7.85398163397448278999e-01,
                           9.82793723247329054082e-01, 1.57079632679489655800e00];
const ATAN_LO: [f64; 4] = [2.26987774529616870924e-17, 3.06161699786838301793e-17,
                           1.39033110312309984516e-17, 6.12323399573676603587e-17];
const AT: [f64; 11] = [3.33333333333329318027e-01, -1.99999999998764832476e-01, 1.42857142725034663711e-01,
                       -1.11111104054623557880e-01, 9.09088713343650656196e-02, -7.69187620504482999495e-02,
                       6.66107313738753120669e-02, -5.83357013379057348645e-02, 4.97687799461593236017e-02,
                       -3.65315727442169155270e-02, 1.62858201153657823623e-02];

const INV_PIO2: f64 = 6.36619772367581382433e-01;
const PIO2_1: f64 = 1.57079632673412561417e00;
const PIO2_1T: f64 = 6.07710050650619224932e-11;
const PIO2_2: f64 = 6.07710050630396597660e-11;
const PIO2_2T: f64 = 2.02226624879595063154e-21;
const PIO2_3: f64 = 2.02226624871116645580e-21;
const PIO2_3T: f64 = 8.47842766036889956997e-32;
const PI_O_4_BOUND: i64 = 0x3FE921FB;
const MEDIUM_BOUND: i64 = 0x413921FB;
const S: [f64; 6] = [-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
                     2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10];
const C: [f64; 6] = [4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
                     -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11];

const PI: f64 = 3.1415926535897931160e00;
const PI_LO: f64 = 1.2246467991473531772e-16;
const PI_O_2: f64 = 1.5707963267948965580e00;
const PI_O_4: f64 = 7.8539816339744827900e-01;

const TWO_PI: f64 = 2.0 * PI;
const TWO_PI_HI: f64 = 6.283185310661793; // 0x1.921fb548p+2
const TWO_PI_LO: f64 = -3.4822062782016664e-09;
const WRAP_EXACT_LIMIT: f64 = 33554432.0; // 2**25
const TWO_M26: f64 = 1.4901161193847656e-08; // 2**-26
const TWO_M29: f64 = 1.862645149230957e-09; // 2**-29
const TWO_66: f64 = 7.378697629483821e19; // 2**66

/// 2.0**k for integer k in [-1022, 1023], from the exponent bits.
fn pow2(k: i64) -> f64 {
    f64::from_bits(((k + 1023) << 52) as u64)
}

/// Bits 63..32 of x without the sign.
fn high_word(x: f64) -> i64 {
    ((x.to_bits() as i64) >> 32) & 0x7FFF_FFFF
}

/// e**x, below 1 ulp; exp(-inf) = 0, exp(inf) = inf, exp(nan) = nan.
pub fn exp(x: f64) -> f64 {
    if !(x >= EXP_UNDERFLOW && x <= EXP_OVERFLOW) {
        return if x > EXP_OVERFLOW { INF } else if x < EXP_UNDERFLOW { 0.0 } else { f64::NAN };
    }
    let k = (x * INV_LN2 + 0.5).floor();
    let hi = x - k * LN2_HI;
    let lo = k * LN2_LO;
    let r = hi - lo;
    let t = r * r;
    let c = r - t * (P1 + t * (P2 + t * (P3 + t * (P4 + t * P5))));
    let y = 1.0 - ((lo - (r * c) / (2.0 - c)) - hi);
    let ki = k as i64;
    let k1 = ki >> 1;
    (y * pow2(k1)) * pow2(ki - k1)
}

/// Natural logarithm, below 1 ulp; log(0) = -inf, log(x < 0) = nan, log(inf) = inf.
pub fn log(x: f64) -> f64 {
    if !(0.0 < x && x < INF) {
        return if x == 0.0 { -INF } else if x == INF { INF } else { f64::NAN };
    }
    let mut x = x;
    let mut k: i64 = 0;
    if x < MIN_NORMAL {
        x *= TWO54;
        k = -54;
    }
    let bits = x.to_bits() as i64;
    let mut hx = bits >> 32;
    let lx = bits & 0xFFFF_FFFF;
    k += (hx >> 20) - 1023;
    hx &= 0x000F_FFFF;
    let i = (hx + 0x95F64) & 0x10_0000;
    k += i >> 20;
    let f = f64::from_bits((((hx | (i ^ 0x3FF0_0000)) << 32) | lx) as u64) - 1.0;
    let dk = k as f64;
    let s = f / (2.0 + f);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG2 + w * (LG4 + w * LG6));
    let t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)));
    let big_r = t2 + t1;
    if ((hx - 0x6147A) | (0x6B851 - hx)) > 0 {
        let hfsq = 0.5 * f * f;
        dk * LN2_HI - ((hfsq - (s * (hfsq + big_r) + dk * LN2_LO)) - f)
    } else {
        dk * LN2_HI - ((s * (f - big_r) - dk * LN2_LO) - f)
    }
}

/// atan(t) for t >= 0 (inf allowed).
fn atan_nonneg(t: f64) -> f64 {
    if t < TWO_M29 {
        return t;
    }
    if t >= TWO_66 {
        return ATAN_HI[3] + ATAN_LO[3];
    }
    let interval = (t >= 0.4375) as usize + (t >= 0.6875) as usize + (t >= 1.1875) as usize + (t >= 2.4375) as usize;
    let xr = match interval {
        0 => t,
        1 => (2.0 * t - 1.0) / (2.0 + t),
        2 => (t - 1.0) / (t + 1.0),
        3 => (t - 1.5) / (1.0 + 1.5 * t),
        _ => -1.0 / t,
    };
    let z = xr * xr;
    let w = z * z;
    let s1 = z * (AT[0] + w * (AT[2] + w * (AT[4] + w * (AT[6] + w * (AT[8] + w * AT[10])))));
    let s2 = w * (AT[1] + w * (AT[3] + w * (AT[5] + w * (AT[7] + w * AT[9]))));
    if interval == 0 {
        xr - xr * (s1 + s2)
    } else {
        ATAN_HI[interval - 1] - ((xr * (s1 + s2) - ATAN_LO[interval - 1]) - xr)
    }
}

/// The angle of the point (x, y) in [-pi, pi], as C99 atan2 (signed zeros, infinities).
pub fn atan2(y: f64, x: f64) -> f64 {
    let y_neg = y.is_sign_negative();
    let x_neg = x.is_sign_negative();
    let half_pi = if y_neg { -PI_O_2 } else { PI_O_2 };
    if y.is_nan() || x.is_nan() {
        return f64::NAN;
    }
    if y == 0.0 {
        return if x_neg { if y_neg { -PI } else { PI } } else { y };
    }
    if x == 0.0 {
        return half_pi;
    }
    if x.is_infinite() {
        let sign = if y_neg { -1.0 } else { 1.0 };
        let magnitude = if y.is_infinite() {
            if x_neg { 3.0 * PI_O_4 } else { PI_O_4 }
        } else if x_neg {
            PI
        } else {
            0.0
        };
        return sign * magnitude;
    }
    if y.is_infinite() {
        return half_pi;
    }
    let k = (high_word(y) - high_word(x)) >> 20;
    if k > 60 {
        return half_pi;
    }
    let mut z = atan_nonneg((y / x).abs());
    if x_neg && k < -60 {
        z = 0.0;
    }
    match (x_neg, y_neg) {
        (true, true) => (z - PI_LO) - PI,
        (true, false) => PI - (z - PI_LO),
        (false, true) => -z,
        (false, false) => z,
    }
}

/// x -> (n, y0, y1) with x = n * pi/2 + y0 + y1 (fdlibm's medium path).
fn rem_pio2(x: f64) -> (i64, f64, f64) {
    let fn_ = (x * INV_PIO2).round_ties_even();
    let j = high_word(x) >> 20;
    let r1 = x - fn_ * PIO2_1;
    let w1 = fn_ * PIO2_1T;
    let y1_0 = r1 - w1;
    if j - (high_word(y1_0) >> 20) <= 16 {
        return (fn_ as i64, y1_0, (r1 - y1_0) - w1);
    }
    let w2 = fn_ * PIO2_2;
    let r2 = r1 - w2;
    let w2 = fn_ * PIO2_2T - ((r1 - r2) - w2);
    let y2_0 = r2 - w2;
    if j - (high_word(y2_0) >> 20) <= 49 {
        return (fn_ as i64, y2_0, (r2 - y2_0) - w2);
    }
    let w3 = fn_ * PIO2_3;
    let r3 = r2 - w3;
    let w3 = fn_ * PIO2_3T - ((r2 - r3) - w3);
    let y3_0 = r3 - w3;
    (fn_ as i64, y3_0, (r3 - y3_0) - w3)
}

fn kernel_sin(x: f64, y: f64, tail: bool) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S[1] + z * (S[2] + z * S[3]) + z * w * (S[4] + z * S[5]);
    let v = z * x;
    if tail {
        x - ((z * (0.5 * y - v * r) - y) - v * S[0])
    } else {
        x + v * (S[0] + z * r)
    }
}

fn kernel_cos(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C[0] + z * (C[1] + z * C[2])) + w * w * (C[3] + z * (C[4] + z * C[5]));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * y))
}

fn sin_cos(x: f64, want_sin: bool) -> f64 {
    if !x.is_finite() {
        return f64::NAN;
    }
    let xs = if high_word(x) < MEDIUM_BOUND { x } else { x % TWO_PI };
    let small = high_word(xs) <= PI_O_4_BOUND;
    let (n, y0, y1) = if small { (0, xs, 0.0) } else { rem_pio2(xs) };
    let n = n & 3;
    if want_sin {
        if xs.abs() < TWO_M26 {
            return xs;
        }
        match n {
            0 => kernel_sin(y0, y1, !small),
            1 => kernel_cos(y0, y1),
            2 => -kernel_sin(y0, y1, !small),
            _ => -kernel_cos(y0, y1),
        }
    } else {
        match n {
            0 => kernel_cos(y0, y1),
            1 => -kernel_sin(y0, y1, !small),
            2 => -kernel_cos(y0, y1),
            _ => kernel_sin(y0, y1, !small),
        }
    }
}

/// sin(x), below 1 ulp for |x| < 2**20 * pi/2; larger arguments first reduced by fmod(x, 2*pi).
pub fn sin(x: f64) -> f64 {
    sin_cos(x, true)
}

/// cos(x), with the accuracy of `sin`.
pub fn cos(x: f64) -> f64 {
    sin_cos(x, false)
}

/// An angle in rad -> the same direction in [-pi, pi); inf, nan -> nan.
pub fn wrap_angle(angle_rad: f64) -> f64 {
    if !angle_rad.is_finite() {
        return f64::NAN;
    }
    let mut r = if angle_rad.abs() < WRAP_EXACT_LIMIT {
        let k = ((angle_rad + PI) / TWO_PI).floor();
        (angle_rad - k * TWO_PI_HI) - k * TWO_PI_LO
    } else {
        angle_rad % TWO_PI
    };
    if r >= PI {
        r = (r - TWO_PI_HI) - TWO_PI_LO;
    }
    if r < -PI {
        r = (r + TWO_PI_HI) + TWO_PI_LO;
    }
    if r >= PI || r < -PI {
        r = -PI;
    }
    r
}

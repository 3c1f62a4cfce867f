//! R250 random streams with the same words, uniforms, normals and integers as bus/r250.py
//! (docs/wire-protocol.md §9).

use crate::codec::{NdArray, Value};
use crate::detmath;

pub const RING: usize = 250;
pub const LAG: usize = 103;
pub const WARMUP_WORDS: usize = 1000;
pub const STATE_FORMAT: &str = "r250/1";

const LCG_A: u64 = 16807;
const LCG_M: u64 = (1 << 31) - 1;

fn splitmix64(seed: u64) -> u64 {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The 250 initial words (oldest first) of a seed.
pub fn seed_ring(seed: u64) -> [u32; RING] {
    let mut s = splitmix64(seed) % (LCG_M - 1) + 1;
    let mut ring = [0u32; RING];
    for word in ring.iter_mut() {
        s = LCG_A * s % LCG_M;
        let high = s >> 15;
        s = LCG_A * s % LCG_M;
        *word = ((high << 16) | (s >> 15)) as u32;
    }
    for i in 0..32 {
        let k = 7 * i + 3;
        ring[k] = (ring[k] & (0xFFFF_FFFFu32 >> i)) | (0x8000_0000u32 >> i);
    }
    ring
}

/// The 64-bit seed of a role's stream: the first 8 bytes (big-endian) of
/// SHA-256("simrob.r250\0" + decimal run seed + "\0" + role).
pub fn stream_seed(run_seed: i128, role: &str) -> u64 {
    use sha2::{Digest, Sha256};
    let mut hasher = Sha256::new();
    hasher.update(b"simrob.r250\0");
    hasher.update(run_seed.to_string().as_bytes());
    hasher.update(b"\0");
    hasher.update(role.as_bytes());
    let out = hasher.finalize();
    u64::from_be_bytes(out[..8].try_into().unwrap())
}

/// One R250 stream: a ring of the last 250 words (`pos` is the oldest) and the spare normal.
#[derive(Clone, Debug)]
pub struct R250 {
    ring: [u32; RING],
    pos: usize,
    spare: Option<f64>,
}

impl R250 {
    pub fn new(seed: u64) -> R250 {
        let mut rng = R250 { ring: seed_ring(seed), pos: 0, spare: None };
        for _ in 0..WARMUP_WORDS {
            rng.next_word();
        }
        rng
    }

    /// The stream of one role in one run.
    pub fn stream_for(run_seed: i128, role: &str) -> R250 {
        R250::new(stream_seed(run_seed, role))
    }

    /// x[n] = x[n-103] XOR x[n-250].
    pub fn next_word(&mut self) -> u32 {
        let word = self.ring[self.pos] ^ self.ring[(self.pos + RING - LAG) % RING];
        self.ring[self.pos] = word;
        self.pos = (self.pos + 1) % RING;
        word
    }

    /// A float in [0, 1) with 53 random bits (two words).
    pub fn uniform(&mut self) -> f64 {
        let a = (self.next_word() >> 5) as f64;
        let b = (self.next_word() >> 6) as f64;
        (a * 67108864.0 + b) / 9007199254740992.0
    }

    /// mean + std * z, z standard normal by Marsaglia's polar method (z0 now, z1 kept as the spare).
    pub fn normal(&mut self, mean: f64, std: f64) -> f64 {
        if let Some(z) = self.spare.take() {
            return mean + std * z;
        }
        let (a, b, s) = loop {
            let a = 2.0 * self.uniform() - 1.0;
            let b = 2.0 * self.uniform() - 1.0;
            let s = a * a + b * b;
            if 0.0 < s && s < 1.0 {
                break (a, b, s);
            }
        };
        let f = (-2.0 * detmath::log(s) / s).sqrt();
        self.spare = Some(b * f);
        mean + std * (a * f)
    }

    /// One integer uniform in [0, high), 1 <= high <= 2**32, by rejection of words at or above the
    /// largest multiple of `high` not above 2**32.
    pub fn integer(&mut self, high: u64) -> u64 {
        assert!((1..=1u64 << 32).contains(&high), "integer(high): high must be in [1, 2**32]");
        let limit = ((1u64 << 32) / high) * high;
        loop {
            let w = self.next_word() as u64;
            if w < limit {
                return w % high;
            }
        }
    }

    /// The last 250 words, oldest first.
    pub fn ring(&self) -> Vec<u32> {
        (0..RING).map(|i| self.ring[(self.pos + i) % RING]).collect()
    }

    pub fn spare(&self) -> Option<f64> {
        self.spare
    }

    /// A continuation from the ring (oldest first) and the spare.
    pub fn from_parts(ring: &[u32], spare: Option<f64>) -> Option<R250> {
        let ring: [u32; RING] = ring.try_into().ok()?;
        Some(R250 { ring, pos: 0, spare })
    }

    /// The state as it travels in a checkpoint: `{format, ring: <u4 ndarray (250,), spare}`.
    pub fn state(&self) -> Value {
        Value::map([("format", Value::str(STATE_FORMAT)), ("ring", Value::NdArray(NdArray::from_u32(&self.ring()))),
                    ("spare", self.spare.map_or(Value::Nil, Value::Float))])
    }

    /// Continue from a `state()` value (the ring as an ndarray or as a list of ints).
    pub fn restore(&mut self, state: &Value) -> Result<(), String> {
        let bad = || format!("an R250 state is a map {{format: {STATE_FORMAT:?}, ring, spare}}");
        let map = state.as_map().ok_or_else(bad)?;
        if map.len() != 3 || map.get("format").and_then(Value::as_str) != Some(STATE_FORMAT) {
            return Err(bad());
        }
        let ring: Vec<u32> = match map.get("ring") {
            Some(Value::NdArray(a)) => a.to_u32().ok_or("R250 state ring must be uint32")?,
            Some(Value::Array(items)) => items.iter().map(|v| v.as_int().filter(|n| (0..=u32::MAX as i128).contains(n))
                .map(|n| n as u32)).collect::<Option<_>>().ok_or("R250 state ring must be ints in [0, 2**32)")?,
            _ => return Err(bad()),
        };
        let spare = match map.get("spare") {
            Some(Value::Nil) => None,
            Some(Value::Float(f)) => Some(*f),
            _ => return Err("R250 state field spare must be a float or nil".into()),
        };
        *self = R250::from_parts(&ring, spare).ok_or("R250 state ring must hold 250 words")?;
        Ok(())
    }
}

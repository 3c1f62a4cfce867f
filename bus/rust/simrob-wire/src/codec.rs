//! Canonical msgpack of blackboard values and envelopes `{owner, seq, tick, v}` (docs/wire-protocol.md §2).

use std::collections::BTreeMap;
use std::fmt;

/// Extension type of numpy arrays.
pub const NDARRAY_EXT: i8 = 1;

/// A blackboard value. Maps are `BTreeMap`s: their byte order of UTF-8 keys is the canonical order.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Nil,
    Bool(bool),
    /// Any integer in [-2**63, 2**64).
    Int(i128),
    Float(f64),
    Str(String),
    Bin(Vec<u8>),
    Array(Vec<Value>),
    Map(BTreeMap<String, Value>),
    NdArray(NdArray),
}

/// A numpy array: dtype string (`<f8`, `<u4`, `|u1`, ...), shape, little-endian C-order element bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct NdArray {
    pub dtype: String,
    pub shape: Vec<u64>,
    pub data: Vec<u8>,
}

/// Bytes that are not a valid value or envelope, or a value with no canonical encoding.
#[derive(Clone, Debug, PartialEq)]
pub struct CodecError(pub String);

impl fmt::Display for CodecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CodecError {}

fn err<T>(msg: impl Into<String>) -> Result<T, CodecError> {
    Err(CodecError(msg.into()))
}

impl NdArray {
    /// A float64 array of shape (n,).
    pub fn from_f64(values: &[f64]) -> NdArray {
        NdArray { dtype: "<f8".into(), shape: vec![values.len() as u64],
                  data: values.iter().flat_map(|v| v.to_le_bytes()).collect() }
    }

    /// A uint32 array of shape (n,).
    pub fn from_u32(values: &[u32]) -> NdArray {
        NdArray { dtype: "<u4".into(), shape: vec![values.len() as u64],
                  data: values.iter().flat_map(|v| v.to_le_bytes()).collect() }
    }

    /// The elements of a `<u4` array.
    pub fn to_u32(&self) -> Option<Vec<u32>> {
        (self.dtype == "<u4").then(|| self.data.chunks_exact(4).map(|c| u32::from_le_bytes(c.try_into().unwrap())).collect())
    }

    /// The elements of a `<f8` array.
    pub fn to_f64(&self) -> Option<Vec<f64>> {
        (self.dtype == "<f8").then(|| self.data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect())
    }
}

/// Item size of an allowed dtype string (`<` or `|` byte order, kind b/i/u/f/c), else None.
fn itemsize(dtype: &str) -> Option<u64> {
    let bytes = dtype.as_bytes();
    if bytes.len() < 3 || !matches!(bytes[0], b'<' | b'|') || !matches!(bytes[1], b'b' | b'i' | b'u' | b'f' | b'c') {
        return None;
    }
    let size: u64 = dtype[2..].parse().ok()?;
    let ok = match bytes[1] {
        b'b' => size == 1,
        b'i' | b'u' => matches!(size, 1 | 2 | 4 | 8),
        b'f' => matches!(size, 2 | 4 | 8),
        _ => matches!(size, 8 | 16),
    };
    // one-byte types carry '|', wider ones '<' (numpy's dtype.str)
    (ok && (bytes[0] == b'|') == (size == 1)).then_some(size)
}

// -- encoding ------------------------------------------------------------------------------------------------

fn put_len(out: &mut Vec<u8>, len: usize, fix: Option<(u8, usize)>, w8: Option<u8>, w16: u8, w32: u8) {
    if let Some((base, limit)) = fix {
        if len < limit {
            out.push(base | len as u8);
            return;
        }
    }
    if let Some(code) = w8 {
        if len <= 0xFF {
            out.push(code);
            out.push(len as u8);
            return;
        }
    }
    if len <= 0xFFFF {
        out.push(w16);
        out.extend_from_slice(&(len as u16).to_be_bytes());
    } else {
        out.push(w32);
        out.extend_from_slice(&(len as u32).to_be_bytes());
    }
}

fn put_int(out: &mut Vec<u8>, n: i128) -> Result<(), CodecError> {
    if n >= 0 {
        if n < 128 {
            out.push(n as u8);
        } else if n <= 0xFF {
            out.extend_from_slice(&[0xcc, n as u8]);
        } else if n <= 0xFFFF {
            out.push(0xcd);
            out.extend_from_slice(&(n as u16).to_be_bytes());
        } else if n <= 0xFFFF_FFFF {
            out.push(0xce);
            out.extend_from_slice(&(n as u32).to_be_bytes());
        } else if n <= u64::MAX as i128 {
            out.push(0xcf);
            out.extend_from_slice(&(n as u64).to_be_bytes());
        } else {
            return err(format!("integer {n} does not fit msgpack's 64 bits"));
        }
    } else if n >= -32 {
        out.push(n as i8 as u8);
    } else if n >= i8::MIN as i128 {
        out.extend_from_slice(&[0xd0, n as i8 as u8]);
    } else if n >= i16::MIN as i128 {
        out.push(0xd1);
        out.extend_from_slice(&(n as i16).to_be_bytes());
    } else if n >= i32::MIN as i128 {
        out.push(0xd2);
        out.extend_from_slice(&(n as i32).to_be_bytes());
    } else if n >= i64::MIN as i128 {
        out.push(0xd3);
        out.extend_from_slice(&(n as i64).to_be_bytes());
    } else {
        return err(format!("integer {n} does not fit msgpack's 64 bits"));
    }
    Ok(())
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    put_len(out, s.len(), Some((0xa0, 32)), Some(0xd9), 0xda, 0xdb);
    out.extend_from_slice(s.as_bytes());
}

fn put_ext(out: &mut Vec<u8>, code: i8, data: &[u8]) {
    let fixed = match data.len() {
        1 => Some(0xd4),
        2 => Some(0xd5),
        4 => Some(0xd6),
        8 => Some(0xd7),
        16 => Some(0xd8),
        _ => None,
    };
    match fixed {
        Some(c) => out.push(c),
        None => put_len(out, data.len(), None, Some(0xc7), 0xc8, 0xc9),
    }
    out.push(code as u8);
    out.extend_from_slice(data);
}

fn put(out: &mut Vec<u8>, value: &Value) -> Result<(), CodecError> {
    match value {
        Value::Nil => out.push(0xc0),
        Value::Bool(b) => out.push(if *b { 0xc3 } else { 0xc2 }),
        Value::Int(n) => put_int(out, *n)?,
        Value::Float(f) => {
            out.push(0xcb);
            out.extend_from_slice(&f.to_be_bytes());
        }
        Value::Str(s) => put_str(out, s),
        Value::Bin(b) => {
            put_len(out, b.len(), None, Some(0xc4), 0xc5, 0xc6);
            out.extend_from_slice(b);
        }
        Value::Array(items) => {
            put_len(out, items.len(), Some((0x90, 16)), None, 0xdc, 0xdd);
            for item in items {
                put(out, item)?;
            }
        }
        Value::Map(map) => {
            put_len(out, map.len(), Some((0x80, 16)), None, 0xde, 0xdf);
            for (k, v) in map {
                put_str(out, k);
                put(out, v)?;
            }
        }
        Value::NdArray(a) => {
            let size = itemsize(&a.dtype).ok_or_else(|| CodecError(format!("ndarray dtype {:?} is not allowed", a.dtype)))?;
            if a.shape.iter().product::<u64>() * size != a.data.len() as u64 {
                return err("ndarray data size does not match its shape");
            }
            let mut data = Vec::with_capacity(a.data.len() + 16);
            let header = Value::Array(vec![Value::Str(a.dtype.clone()),
                                           Value::Array(a.shape.iter().map(|&d| Value::Int(d as i128)).collect())]);
            put(&mut data, &header)?;
            data.extend_from_slice(&a.data);
            put_ext(out, NDARRAY_EXT, &data);
        }
    }
    Ok(())
}

/// A value -> its canonical bytes.
pub fn encode_value(value: &Value) -> Result<Vec<u8>, CodecError> {
    let mut out = Vec::new();
    put(&mut out, value)?;
    Ok(out)
}

// -- decoding ------------------------------------------------------------------------------------------------

struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], CodecError> {
        if self.data.len() - self.pos < n {
            return err("not valid msgpack: truncated");
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn uint(&mut self, n: usize) -> Result<u64, CodecError> {
        Ok(self.take(n)?.iter().fold(0u64, |acc, &b| (acc << 8) | b as u64))
    }

    fn len_of(&mut self, n: usize) -> Result<usize, CodecError> {
        let len = self.uint(n)? as usize;
        if len > self.data.len() - self.pos && n > 0 {
            // every element takes at least one byte: a length beyond the input is garbage
            return err("not valid msgpack: length beyond the data");
        }
        Ok(len)
    }

    fn string(&mut self, len: usize) -> Result<String, CodecError> {
        String::from_utf8(self.take(len)?.to_vec()).map_err(|_| CodecError("not valid msgpack: string is not UTF-8".into()))
    }

    fn array(&mut self, len: usize, depth: usize) -> Result<Value, CodecError> {
        let mut items = Vec::with_capacity(len.min(4096));
        for _ in 0..len {
            items.push(self.value(depth + 1)?);
        }
        Ok(Value::Array(items))
    }

    fn map(&mut self, len: usize, depth: usize) -> Result<Value, CodecError> {
        let mut map = BTreeMap::new();
        for _ in 0..len {
            let key = match self.value(depth + 1)? {
                Value::Str(s) => s,
                _ => return err("map key is not a string"),
            };
            let value = self.value(depth + 1)?;
            map.insert(key, value);
        }
        Ok(Value::Map(map))
    }

    fn ext(&mut self, len: usize) -> Result<Value, CodecError> {
        let code = self.take(1)?[0] as i8;
        let data = self.take(len)?;
        if code != NDARRAY_EXT {
            return err(format!("unknown msgpack extension type {code}"));
        }
        let mut inner = Reader { data, pos: 0 };
        let header = inner.value(0)?;
        let (dtype, shape) = match header {
            Value::Array(items) if items.len() == 2 => match (&items[0], &items[1]) {
                (Value::Str(d), Value::Array(s)) => {
                    let dims: Option<Vec<u64>> = s.iter().map(|v| match v {
                        Value::Int(n) if *n >= 0 && *n <= u32::MAX as i128 => Some(*n as u64),
                        _ => None,
                    }).collect();
                    match dims {
                        Some(dims) => (d.clone(), dims),
                        None => return err("malformed ndarray header: shape"),
                    }
                }
                _ => return err("malformed ndarray header"),
            },
            _ => return err("malformed ndarray header"),
        };
        let size = itemsize(&dtype).ok_or_else(|| CodecError(format!("ndarray of dtype {dtype} is not allowed")))?;
        let payload = &data[inner.pos..];
        if shape.iter().try_fold(size, |acc, &d| acc.checked_mul(d)) != Some(payload.len() as u64) {
            return err("ndarray payload size does not match its shape");
        }
        Ok(Value::NdArray(NdArray { dtype, shape, data: payload.to_vec() }))
    }

    fn value(&mut self, depth: usize) -> Result<Value, CodecError> {
        if depth > 512 {
            return err("not valid msgpack: nested too deeply");
        }
        let b = self.take(1)?[0];
        Ok(match b {
            0x00..=0x7f => Value::Int(b as i128),
            0x80..=0x8f => return self.map((b & 0x0f) as usize, depth),
            0x90..=0x9f => return self.array((b & 0x0f) as usize, depth),
            0xa0..=0xbf => Value::Str(self.string((b & 0x1f) as usize)?),
            0xc0 => Value::Nil,
            0xc2 => Value::Bool(false),
            0xc3 => Value::Bool(true),
            0xc4 | 0xc5 | 0xc6 => {
                let len = self.len_of(1 << (b - 0xc4))?;
                Value::Bin(self.take(len)?.to_vec())
            }
            0xc7 | 0xc8 | 0xc9 => {
                let len = self.len_of(1 << (b - 0xc7))?;
                return self.ext(len);
            }
            0xca => Value::Float(f32::from_bits(self.uint(4)? as u32) as f64),
            0xcb => Value::Float(f64::from_bits(self.uint(8)?)),
            0xcc | 0xcd | 0xce | 0xcf => Value::Int(self.uint(1 << (b - 0xcc))? as i128),
            0xd0 => Value::Int(self.uint(1)? as u8 as i8 as i128),
            0xd1 => Value::Int(self.uint(2)? as u16 as i16 as i128),
            0xd2 => Value::Int(self.uint(4)? as u32 as i32 as i128),
            0xd3 => Value::Int(self.uint(8)? as i64 as i128),
            0xd4..=0xd8 => return self.ext(1 << (b - 0xd4)),
            0xd9 | 0xda | 0xdb => {
                let len = self.len_of(1 << (b - 0xd9))?;
                Value::Str(self.string(len)?)
            }
            0xdc | 0xdd => {
                let len = self.len_of(2 << (b - 0xdc))?;
                return self.array(len, depth);
            }
            0xde | 0xdf => {
                let len = self.len_of(2 << (b - 0xde))?;
                return self.map(len, depth);
            }
            0xe0..=0xff => Value::Int(b as i8 as i128),
            _ => return err(format!("not valid msgpack: byte 0x{b:02x}")),
        })
    }
}

/// Bytes -> the value (one msgpack object, no trailing bytes).
pub fn decode_value(data: &[u8]) -> Result<Value, CodecError> {
    let mut reader = Reader { data, pos: 0 };
    let value = reader.value(0)?;
    if reader.pos != data.len() {
        return err("not valid msgpack: trailing bytes");
    }
    Ok(value)
}

// -- values in Rust ------------------------------------------------------------------------------------------

impl Value {
    /// A map from (key, value) pairs.
    pub fn map<K: Into<String>>(pairs: impl IntoIterator<Item = (K, Value)>) -> Value {
        Value::Map(pairs.into_iter().map(|(k, v)| (k.into(), v)).collect())
    }

    pub fn str(s: impl Into<String>) -> Value {
        Value::Str(s.into())
    }

    pub fn int(n: impl Into<i128>) -> Value {
        Value::Int(n.into())
    }

    pub fn get(&self, key: &str) -> Option<&Value> {
        match self {
            Value::Map(m) => m.get(key),
            _ => None,
        }
    }

    pub fn as_int(&self) -> Option<i128> {
        match self {
            Value::Int(n) => Some(*n),
            _ => None,
        }
    }

    /// An integer that is not a bool (bools are their own type here) within i64.
    pub fn as_i64(&self) -> Option<i64> {
        self.as_int().and_then(|n| i64::try_from(n).ok())
    }

    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    pub fn as_bin(&self) -> Option<&[u8]> {
        match self {
            Value::Bin(b) => Some(b),
            _ => None,
        }
    }

    pub fn as_array(&self) -> Option<&[Value]> {
        match self {
            Value::Array(a) => Some(a),
            _ => None,
        }
    }

    pub fn as_map(&self) -> Option<&BTreeMap<String, Value>> {
        match self {
            Value::Map(m) => Some(m),
            _ => None,
        }
    }

    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Float(f) => Some(*f),
            _ => None,
        }
    }
}

// -- the envelope --------------------------------------------------------------------------------------------

/// One blackboard write: the tick it was made in, the writing role, its per-key sequence number, the value.
#[derive(Clone, Debug, PartialEq)]
pub struct Envelope {
    pub tick: u64,
    pub owner: String,
    pub seq: u64,
    pub v: Value,
}

impl Envelope {
    pub fn encode(&self) -> Result<Vec<u8>, CodecError> {
        encode_value(&Value::map([("tick", Value::Int(self.tick as i128)), ("owner", Value::str(self.owner.clone())),
                                  ("seq", Value::Int(self.seq as i128)), ("v", self.v.clone())]))
    }

    /// Bytes -> Envelope; a CodecError for anything that is not a well-formed envelope.
    pub fn decode(data: &[u8]) -> Result<Envelope, CodecError> {
        let shape = "an envelope is a map with exactly the fields tick, owner, seq, v";
        let mut map = match decode_value(data)? {
            Value::Map(m) if m.len() == 4 => m,
            _ => return err(shape),
        };
        let (tick, owner, seq, v) = match (map.remove("tick"), map.remove("owner"), map.remove("seq"), map.remove("v")) {
            (Some(t), Some(o), Some(s), Some(v)) => (t, o, s, v),
            _ => return err(shape),
        };
        let tick = match tick {
            Value::Int(n) if n >= 0 && n <= u64::MAX as i128 => n as u64,
            _ => return err("envelope field tick must be a non-negative integer"),
        };
        let seq = match seq {
            Value::Int(n) if n >= 1 && n <= u64::MAX as i128 => n as u64,
            _ => return err("envelope field seq must be a positive integer"),
        };
        let owner = match owner {
            Value::Str(s) => s,
            _ => return err("envelope field owner must be a string"),
        };
        Ok(Envelope { tick, owner, seq, v })
    }
}

/// SHA-256 of encoded bytes.
pub fn digest(data: &[u8]) -> [u8; 32] {
    use sha2::{Digest, Sha256};
    Sha256::digest(data).into()
}

//! The clock protocol's messages (grant, done/hello) and the fingerprint chain (docs/wire-protocol.md §3, §4).

use std::collections::BTreeMap;

use crate::codec::{decode_value, encode_value, CodecError, Value};

fn field<'a>(map: &'a BTreeMap<String, Value>, name: &str) -> Result<&'a Value, CodecError> {
    map.get(name).ok_or_else(|| CodecError(format!("field {name:?} is required")))
}

fn int_at_least(map: &BTreeMap<String, Value>, name: &str, minimum: i64) -> Result<i64, CodecError> {
    field(map, name)?.as_i64().filter(|n| *n >= minimum)
        .ok_or_else(|| CodecError(format!("field {name:?} must be an integer >= {minimum}")))
}

fn str_list(map: &BTreeMap<String, Value>, name: &str) -> Result<Vec<String>, CodecError> {
    field(map, name)?.as_array().and_then(|items| items.iter().map(|v| v.as_str().map(String::from)).collect())
        .ok_or_else(|| CodecError(format!("field {name:?} must be a list of strings")))
}

fn seq_map(map: &BTreeMap<String, Value>, name: &str) -> Result<BTreeMap<String, u64>, CodecError> {
    field(map, name)?.as_map().and_then(|m| m.iter().map(|(k, v)| v.as_i64().map(|n| (k.clone(), n as u64))).collect())
        .ok_or_else(|| CodecError(format!("field {name:?} must map keys to sequence numbers")))
}

/// Tick `tick` is granted to `due`; `manifest` = writes of tick `prev`; `latest` = newest seq of every key.
#[derive(Clone, Debug, PartialEq)]
pub struct Grant {
    pub tick: u64,
    pub sim_ns: u64,
    pub due: Vec<String>,
    pub prev: i64,
    pub manifest: BTreeMap<String, u64>,
    pub latest: BTreeMap<String, u64>,
    pub fingerprint: Vec<u8>,
    pub is_final: bool,
    pub inject: BTreeMap<String, Vec<Value>>,
}

fn seqs_value(seqs: &BTreeMap<String, u64>) -> Value {
    Value::map(seqs.iter().map(|(k, v)| (k.clone(), Value::Int(*v as i128))))
}

impl Grant {
    pub fn encode(&self) -> Vec<u8> {
        encode_value(&Value::map([
            ("tick", Value::Int(self.tick as i128)), ("sim_ns", Value::Int(self.sim_ns as i128)),
            ("due", Value::Array(self.due.iter().map(|r| Value::str(r.clone())).collect())),
            ("prev", Value::Int(self.prev as i128)), ("manifest", seqs_value(&self.manifest)),
            ("latest", seqs_value(&self.latest)), ("fingerprint", Value::Bin(self.fingerprint.clone())),
            ("final", Value::Bool(self.is_final)),
            ("inject", Value::map(self.inject.iter().map(|(k, v)| (k.clone(), Value::Array(v.clone()))))),
        ])).expect("a grant always encodes")
    }

    pub fn decode(data: &[u8]) -> Result<Grant, CodecError> {
        let value = decode_value(data)?;
        let map = value.as_map().ok_or_else(|| CodecError("a grant is a map".into()))?;
        let fingerprint = map.get("fingerprint").and_then(Value::as_bin);
        let is_final = match map.get("final") {
            Some(Value::Bool(b)) => Some(*b),
            _ => None,
        };
        let (Some(fingerprint), Some(is_final)) = (fingerprint, is_final) else {
            return Err(CodecError("grant fields fingerprint (bytes) and final (bool) are required".into()));
        };
        let inject = match map.get("inject") {
            None => BTreeMap::new(),
            Some(v) => v.as_map().and_then(|m| m.iter().map(|(k, v)| v.as_array().map(|a| (k.clone(), a.to_vec()))).collect())
                .ok_or_else(|| CodecError("field 'inject' must map roles to lists".into()))?,
        };
        Ok(Grant {
            tick: int_at_least(map, "tick", 0)? as u64, sim_ns: int_at_least(map, "sim_ns", 0)? as u64,
            due: str_list(map, "due")?, prev: int_at_least(map, "prev", -1)?, manifest: seq_map(map, "manifest")?,
            latest: seq_map(map, "latest")?, fingerprint: fingerprint.to_vec(), is_final, inject,
        })
    }
}

/// A role finished `tick` (-1: a hello): its writes `{key: (seq, digest)}`, the tick it wants next, counters.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Done {
    pub role: String,
    pub tick: i64,
    pub writes: BTreeMap<String, (u64, Vec<u8>)>,
    pub next: Option<u64>,
    pub wakes_on: Vec<String>,
    pub dropped: u64,
    pub forged: u64,
    pub implementation: String,
    pub extra: BTreeMap<String, Value>,
    pub checkpoint: Vec<u8>,
    /// With an empty `checkpoint`: it equals, but for its tick and done, the full one sent at this tick.
    pub checkpoint_since: Option<u64>,
}

impl Done {
    pub fn is_hello(&self) -> bool {
        self.tick == -1
    }

    pub fn encode(&self) -> Vec<u8> {
        encode_value(&Value::map([
            ("role", Value::str(self.role.clone())), ("tick", Value::Int(self.tick as i128)),
            ("writes", Value::map(self.writes.iter().map(|(k, (s, d))| {
                (k.clone(), Value::Array(vec![Value::Int(*s as i128), Value::Bin(d.clone())]))
            }))),
            ("next", self.next.map_or(Value::Nil, |n| Value::Int(n as i128))),
            ("wakes_on", Value::Array(self.wakes_on.iter().map(|k| Value::str(k.clone())).collect())),
            ("dropped", Value::Int(self.dropped as i128)), ("forged", Value::Int(self.forged as i128)),
            ("impl", Value::str(self.implementation.clone())), ("extra", Value::Map(self.extra.clone())),
            ("checkpoint", Value::Bin(self.checkpoint.clone())),
            ("checkpoint_since", self.checkpoint_since.map_or(Value::Nil, |t| Value::Int(t as i128))),
        ])).expect("a done always encodes")
    }

    pub fn decode(data: &[u8]) -> Result<Done, CodecError> {
        let value = decode_value(data)?;
        let bad = || CodecError("a done message is a map with role and impl strings".into());
        let map = value.as_map().ok_or_else(bad)?;
        let role = map.get("role").and_then(Value::as_str).ok_or_else(bad)?.to_string();
        let implementation = map.get("impl").and_then(Value::as_str).ok_or_else(bad)?.to_string();
        let writes_raw = map.get("writes").and_then(Value::as_map)
            .ok_or_else(|| CodecError("field 'writes' must be a map".into()))?;
        let mut writes = BTreeMap::new();
        for (key, pair) in writes_raw {
            match pair.as_array() {
                Some([Value::Int(seq), Value::Bin(d)]) => writes.insert(key.clone(), (*seq as u64, d.clone())),
                _ => return Err(CodecError(format!("write {key:?} must be [seq, digest]"))),
            };
        }
        let extra = map.get("extra").and_then(Value::as_map);
        let checkpoint = map.get("checkpoint").and_then(Value::as_bin);
        let (Some(extra), Some(checkpoint)) = (extra, checkpoint) else {
            return Err(CodecError("fields 'extra' (a map) and 'checkpoint' (bytes) are required".into()));
        };
        let checkpoint_since = match map.get("checkpoint_since") {
            Some(Value::Nil) => None,
            Some(v) => Some(v.as_i64().filter(|t| *t >= 0 && checkpoint.is_empty()).ok_or_else(|| CodecError(
                "field 'checkpoint_since' must be an integer >= 0, and nil when 'checkpoint' is given".into()))? as u64),
            None => return Err(CodecError("field 'checkpoint_since' is required".into())),
        };
        let next = match map.get("next") {
            None | Some(Value::Nil) => None,
            Some(v) => Some(v.as_i64().filter(|n| *n >= 0).ok_or_else(|| CodecError("field 'next' must be an integer >= 0".into()))? as u64),
        };
        Ok(Done {
            role, tick: int_at_least(map, "tick", -1)?, writes, next, wakes_on: str_list(map, "wakes_on")?,
            dropped: int_at_least(map, "dropped", 0)? as u64, forged: int_at_least(map, "forged", 0)? as u64,
            implementation, extra: extra.clone(), checkpoint: checkpoint.to_vec(), checkpoint_since,
        })
    }
}

/// The fingerprint chain's first value: SHA-256("simrob fingerprint v1").
pub fn genesis() -> [u8; 32] {
    crate::codec::digest(b"simrob fingerprint v1")
}

/// The chain value after `tick`, given the value before it and the tick's `{key: digest}`.
pub fn fold(previous: &[u8], tick: u64, digests: &BTreeMap<String, Vec<u8>>) -> [u8; 32] {
    let pairs = digests.iter().map(|(k, d)| Value::Array(vec![Value::str(k.clone()), Value::Bin(d.clone())])).collect();
    let body = encode_value(&Value::Array(vec![Value::Int(tick as i128), Value::Array(pairs)])).expect("encodes");
    let mut data = previous.to_vec();
    data.extend_from_slice(&body);
    crate::codec::digest(&data)
}

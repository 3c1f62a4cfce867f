//! The `counters` scenario's roles in Rust, the same bytes as scenarios/counters/roles.py.

use std::collections::BTreeMap;

use simrob_wire::codec::Value;
use simrob_wire::r250::R250;

use crate::participant::{Context, Participant, Snapshot};

pub const MODULUS: i128 = 1_000_003;

fn keys(ctx: &Context, name: &str) -> Result<Vec<String>, String> {
    match ctx.params.get(name) {
        None => Ok(Vec::new()),
        Some(Value::Array(items)) => items.iter().map(|v| match v.as_str() {
            Some(k) if k.matches('/').count() == 1 => Ok(k.to_string()),
            _ => Err(format!("roles.{}.{name} must be a list of 'role/entry' keys", ctx.role)),
        }).collect(),
        Some(_) => Err(format!("roles.{}.{name} must be a list of 'role/entry' keys", ctx.role)),
    }
}

/// An integer summary of an entry these roles write: a count, a wake count, a list length.
fn magnitude(value: Option<&Value>) -> i128 {
    match value {
        Some(Value::Map(m)) => m.get("count").or(m.get("woken")).and_then(Value::as_int).unwrap_or(0),
        Some(Value::Array(a)) => a.len() as i128,
        _ => 0,
    }
}

/// Each step: count <- (count + sum of the counts it reads + a random integer in [0, 100)) mod 1,000,003.
pub struct Counter {
    pub period: Option<u64>,
    reads: Vec<String>,
    count: i128,
}

impl Counter {
    pub fn new(period: Option<u64>) -> Counter {
        Counter { period, reads: Vec::new(), count: 0 }
    }
}

impl Participant for Counter {
    fn period(&self) -> Option<u64> {
        self.period
    }

    fn reads(&self) -> Vec<String> {
        self.reads.clone()
    }

    fn setup(&mut self, ctx: &Context) -> Result<(), String> {
        self.reads = keys(ctx, "reads")?;
        Ok(())
    }

    fn step(&mut self, _tick: u64, bb: &Snapshot, rng: &mut R250) -> Result<BTreeMap<String, Value>, String> {
        let mut seen = 0;
        for key in &self.reads {
            seen += magnitude(bb.get(key)?);
        }
        let draw = rng.integer(100) as i128;
        self.count = (self.count + seen + draw) % MODULUS;
        let count = Value::map([("count", Value::Int(self.count)), ("draw", Value::Int(draw)),
                                ("u", Value::Float(rng.uniform()))]);
        Ok(BTreeMap::from([("count".to_string(), count)]))
    }

    fn state_format(&self) -> Option<&str> {
        Some("counters.counter/1")
    }

    fn state(&self) -> Value {
        Value::map([("count", Value::Int(self.count))])
    }

    fn restore(&mut self, state: &Value) -> Result<(), String> {
        self.count = state.get("count").and_then(Value::as_int).ok_or("a counter's state is {count: int}")?;
        Ok(())
    }
}

/// Runs only when one of `wakes_on` changed; writes `seen` = how often it woke and what it saw.
pub struct Watcher {
    period: Option<u64>,
    wakes_on: Vec<String>,
    woken: i128,
}

impl Watcher {
    pub fn new(period: Option<u64>) -> Watcher {
        Watcher { period, wakes_on: Vec::new(), woken: 0 }
    }
}

impl Participant for Watcher {
    fn period(&self) -> Option<u64> {
        self.period
    }

    fn reads(&self) -> Vec<String> {
        self.wakes_on.clone()
    }

    fn wakes_on(&self) -> Vec<String> {
        self.wakes_on.clone()
    }

    fn setup(&mut self, ctx: &Context) -> Result<(), String> {
        self.wakes_on = keys(ctx, "wakes_on")?;
        if self.wakes_on.is_empty() {
            return Err(format!("roles.{}.wakes_on is empty; name at least one key whose change wakes the watcher", ctx.role));
        }
        Ok(())
    }

    fn step(&mut self, _tick: u64, bb: &Snapshot, rng: &mut R250) -> Result<BTreeMap<String, Value>, String> {
        self.woken += 1;
        let mut changed = Vec::new();
        for key in &self.wakes_on {
            if bb.changed(key)? {
                changed.push(Value::str(key.clone()));
            }
        }
        let seen = Value::map([("woken", Value::Int(self.woken)), ("changed", Value::Array(changed)),
                               ("noise", Value::Float(rng.normal(0.0, 1.0)))]);
        Ok(BTreeMap::from([("seen".to_string(), seen)]))
    }

    fn state_format(&self) -> Option<&str> {
        Some("counters.watcher/1")
    }

    fn state(&self) -> Value {
        Value::map([("woken", Value::Int(self.woken))])
    }

    fn restore(&mut self, state: &Value) -> Result<(), String> {
        self.woken = state.get("woken").and_then(Value::as_int).ok_or("a watcher's state is {woken: int}")?;
        Ok(())
    }
}

/// The Rust implementations a scenario may name as `impl = "rust:<name>"`.
pub const NAMES: [&str; 2] = ["counter", "watcher"];

/// A new participant for `rust:<name>`; `period` is the scenario's (None: the implementation's default).
pub fn make(name: &str, period: Option<Option<u64>>) -> Option<Box<dyn Participant>> {
    match name {
        "counter" => Some(Box::new(Counter::new(period.unwrap_or(Some(1))))),
        "watcher" => Some(Box::new(Watcher::new(period.unwrap_or(None)))),
        _ => None,
    }
}

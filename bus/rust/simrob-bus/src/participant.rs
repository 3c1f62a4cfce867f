//! The participant API a Rust role is written against, mirroring bus/participant.py.

use std::collections::{BTreeMap, BTreeSet};

use simrob_wire::codec::Value;
use simrob_wire::r250::R250;

/// A replica's copy of one blackboard entry: the decoded value, the tick and seq it was written at.
#[derive(Clone, Debug)]
pub struct Entry {
    pub value: Value,
    pub tick: u64,
    pub seq: u64,
}

/// What a role gets at setup: its name, its `[roles.<role>]` table (without impl/period), seconds per tick,
/// the run's seed, the scenario file and its other top-level tables (`robot`, `sensors`, ...).
pub struct Context {
    pub role: String,
    pub params: BTreeMap<String, Value>,
    pub dt_s: f64,
    pub run_seed: i128,
    pub file: String,
    pub sections: BTreeMap<String, Value>,
}

/// A read-only view of the blackboard as of the end of the previous tick (Jacobi semantics).
pub struct Snapshot<'a> {
    pub role: &'a str,
    pub tick: u64,
    pub declared: &'a BTreeSet<String>,
    pub entries: BTreeMap<String, &'a Entry>,
    pub injected: &'a [Value],
}

impl Snapshot<'_> {
    fn check(&self, key: &str) -> Result<(), String> {
        if self.declared.contains(key) {
            Ok(())
        } else {
            Err(format!("read of {key:?}, a key not declared in `reads`; add it to the role's reads"))
        }
    }

    /// The entry's value, None when it has not been written yet.
    pub fn get(&self, key: &str) -> Result<Option<&Value>, String> {
        self.check(key)?;
        Ok(self.entries.get(key).map(|e| &e.value))
    }

    /// True when the entry was written in the tick just before this one.
    pub fn changed(&self, key: &str) -> Result<bool, String> {
        self.check(key)?;
        Ok(self.entries.get(key).is_some_and(|e| e.tick + 1 == self.tick))
    }
}

/// One role. `step` returns `{entry: value}`; the runtime writes those under the role's own prefix.
pub trait Participant {
    /// Ticks between steps; None = only when woken.
    fn period(&self) -> Option<u64>;
    /// The 'role/entry' keys it may read (known after `setup`).
    fn reads(&self) -> Vec<String>;
    /// Keys among `reads` whose change makes it due at the next tick.
    fn wakes_on(&self) -> Vec<String> {
        Vec::new()
    }
    /// Called once before the first step (and before `restore` when a run resumes).
    fn setup(&mut self, ctx: &Context) -> Result<(), String>;
    /// One tick: read `bb`, draw from `rng`, return `{entry: value}` to publish.
    fn step(&mut self, tick: u64, bb: &Snapshot, rng: &mut R250) -> Result<BTreeMap<String, Value>, String>;
    /// What `state` returns, e.g. "counters.counter/1": a checkpoint of another implementation (in any
    /// language) is restored when both name the same format. None: only this implementation's own.
    fn state_format(&self) -> Option<&str> {
        None
    }
    /// A checkpoint of everything `step` depends on besides the R250 stream (a map).
    fn state(&self) -> Value {
        Value::Map(BTreeMap::new())
    }
    /// Resume from a checkpoint made by `state` (called after `setup`).
    fn restore(&mut self, _state: &Value) -> Result<(), String> {
        Ok(())
    }
    /// The first tick it is due at; None = only when woken.
    fn first_tick(&self) -> Option<u64> {
        self.period().map(|_| 0)
    }
    /// After stepping at `tick`, the next tick it wants.
    fn next_tick(&self, tick: u64) -> Option<u64> {
        self.period().map(|p| tick + p)
    }
}

//! `simrob-node-rs ROLE --stdio`: one Rust role stepped by a Python process over stdin/stdout, without
//! Zenoh (bus/foreign.py: an in-process replay runs a Rust role this way). Frames are a 4-byte
//! little-endian length and a canonical msgpack value; the R250 stream travels with every step, so the
//! Python runtime keeps checkpointing it as its own.
//!
//!   -> {"reads", "wakes_on", "period", "first", "state_format"}        once, after setup
//!   <- {"op": "step", "tick", "entries": {key: [value, tick, seq]}, "injected", "rng"}
//!   -> {"outputs": {entry: value}, "next": int or nil, "rng"}
//!   <- {"op": "state"}                -> {"state"}
//!   <- {"op": "restore", "state"}     -> {}
//!   any failure                        -> {"error": str}; end of input: exit 0

use std::collections::{BTreeMap, BTreeSet};
use std::io::{Read, Write};

use simrob_wire::codec::{decode_value, encode_value, Value};
use simrob_wire::r250::R250;

use crate::participant::{Entry, Participant, Snapshot};

fn read_frame(input: &mut impl Read) -> Result<Option<Value>, String> {
    let mut length = [0u8; 4];
    match input.read_exact(&mut length) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(None),
        Err(e) => return Err(format!("stdin: {e}")),
    }
    let mut body = vec![0u8; u32::from_le_bytes(length) as usize];
    input.read_exact(&mut body).map_err(|e| format!("stdin: {e}"))?;
    decode_value(&body).map(Some).map_err(|e| format!("stdin: a frame that is not canonical msgpack ({e})"))
}

fn write_frame(output: &mut impl Write, value: &Value) -> Result<(), String> {
    let body = encode_value(value).map_err(|e| format!("an output with no canonical encoding: {e}"))?;
    output.write_all(&(body.len() as u32).to_le_bytes()).and_then(|_| output.write_all(&body))
        .and_then(|_| output.flush()).map_err(|e| format!("stdout: {e}"))
}

fn tick_of(value: Option<u64>) -> Value {
    value.map_or(Value::Nil, |t| Value::Int(t as i128))
}

fn strings(items: Vec<String>) -> Value {
    Value::Array(items.into_iter().map(Value::str).collect())
}

fn entries_of(request: &Value) -> Result<BTreeMap<String, Entry>, String> {
    let bad = || "step: entries must map 'role/entry' to [value, tick, seq]".to_string();
    let mut entries = BTreeMap::new();
    for (key, item) in request.get("entries").and_then(Value::as_map).ok_or_else(bad)? {
        match item.as_array() {
            Some([value, tick, seq]) => {
                let (Some(tick), Some(seq)) = (tick.as_i64(), seq.as_i64()) else { return Err(bad()) };
                entries.insert(key.clone(), Entry { value: value.clone(), tick: tick as u64, seq: seq as u64 });
            }
            _ => return Err(bad()),
        }
    }
    Ok(entries)
}

fn step(participant: &mut dyn Participant, role: &str, declared: &BTreeSet<String>, request: &Value)
        -> Result<Value, String> {
    let tick = request.get("tick").and_then(Value::as_i64).filter(|t| *t >= 0).ok_or("step: tick must be an int >= 0")? as u64;
    let entries = entries_of(request)?;
    let injected = request.get("injected").and_then(Value::as_array).unwrap_or(&[]);
    let mut rng = R250::new(0);
    rng.restore(request.get("rng").ok_or("step: rng is required")?)?;
    let snapshot = Snapshot { role, tick, declared, entries: entries.iter().map(|(k, e)| (k.clone(), e)).collect(),
                              injected };
    let outputs = participant.step(tick, &snapshot, &mut rng)?;
    Ok(Value::map([("outputs", Value::Map(outputs)), ("next", tick_of(participant.next_tick(tick))),
                   ("rng", rng.state())]))
}

/// Answer requests until the end of `input`; Err only when the pipe itself fails.
pub fn serve(mut participant: Box<dyn Participant>, role: &str, input: &mut impl Read, output: &mut impl Write)
             -> Result<(), String> {
    let reads = participant.reads();
    let declared: BTreeSet<String> = reads.iter().cloned().collect();
    write_frame(output, &Value::map([
        ("reads", strings(reads)), ("wakes_on", strings(participant.wakes_on())),
        ("period", tick_of(participant.period())), ("first", tick_of(participant.first_tick())),
        ("state_format", participant.state_format().map_or(Value::Nil, Value::str)),
    ]))?;
    while let Some(request) = read_frame(input)? {
        let reply = match request.get("op").and_then(Value::as_str) {
            Some("step") => step(participant.as_mut(), role, &declared, &request),
            Some("state") => Ok(Value::map([("state", participant.state())])),
            Some("restore") => match request.get("state") {
                Some(state) => participant.restore(state).map(|_| Value::map::<&str>([])),
                None => Err("restore: state is required".into()),
            },
            other => Err(format!("unknown op {other:?}; one of step, state, restore")),
        };
        write_frame(output, &reply.unwrap_or_else(|e| Value::map([("error", Value::str(e))])))?;
    }
    Ok(())
}

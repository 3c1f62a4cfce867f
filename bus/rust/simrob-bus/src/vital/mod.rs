//! The `vital` role in Rust (`impl = "rust:vital"`): layers/vital.py with the behaviours and the arbiter,
//! the same bytes on the blackboard and the same state (`state_format` "layers.vital/1") as the Python one.

pub mod arbiter;
pub mod behaviours;
pub mod robot;

use std::collections::BTreeMap;

use simrob_wire::codec::Value;
use simrob_wire::r250::R250;

use crate::participant::{Context, Participant, Snapshot};
use arbiter::{Arbiter, ArbiterParams, Decision, Target};
use behaviours::{Pose, Reverse, ReverseParams, SensorRing, Wander, WanderParams};
use robot::{robot_config, Fields};

pub const STATE_FORMAT: &str = "layers.vital/1";
const BEHAVIOURS: [&str; 5] = ["stop", "wander", "avoid", "goto", "reverse"];
const KEY_DEFAULTS: [(&str, &str); 4] = [("ranges_key", "world/ranges"), ("estimate_key", "localizer/estimate"),
                                         ("state_key", "functional/state"), ("target_key", "functional/target")];

/// The arbiter's, Wander's and Reverse's parameters from `[roles.vital]` with layers/vital.py's defaults
/// (scaled with the robot's length L); the table was validated by simrob at load time.
fn parse_params(ctx: &Context) -> Result<(ArbiterParams, WanderParams, ReverseParams, BTreeMap<String, String>), String> {
    let robot = robot_config(&ctx.file, &ctx.sections)?;
    let t = Fields { file: &ctx.file, prefix: format!("roles.{}", ctx.role), table: &ctx.params };
    let length = robot.length_m;
    let cruise = t.number("cruise_speed_mps", Some(behaviours::py_min(robot.max_speed_mps, length * 1.0)))?;
    let stop_m = t.number("stop_m", Some(length / 4.0))?;
    let slow_m = t.number("slow_down_m", Some(2.0 * length))?;
    let frac = t.number("min_speed_frac", Some(0.25))?;
    let wander_min = t.number("wander_min_s", Some(2.0))?;
    let wander_max = t.number("wander_max_s", Some(6.0))?;
    let reverse_speed = t.number("reverse_speed_mps", Some(cruise / 2.0))?;
    let rear_clearance = t.number("reverse_clearance_m", Some(length / 2.0))?;
    let width = if robot.kind == "differential" { robot.axle_m } else { robot.width_m };
    let arbiter = ArbiterParams {
        ackermann: robot.kind == "ackermann", wheelbase_m: robot.wheelbase_m, max_steer_rad: robot.max_steer_rad,
        axle_m: robot.axle_m, cruise_speed_mps: cruise, min_speed_frac: frac, slow_down_m: slow_m, stop_m,
        front_rad: t.angle("front_sector", 30.0f64.to_radians())?,
        influence_m: t.number("influence_m", Some(2.5 * length))?,
        repulsion_gain: t.number("repulsion_gain", Some(1.0))?,
        avoid_sector_rad: t.angle("avoid_sector", 90.0f64.to_radians())?,
        avoid_weight: t.number("avoid_weight", Some(2.0))?,
        steer_gain: t.number("steer_gain", Some(1.0))?,
        turn_gain_per_s: t.number("turn_gain_per_s", Some(2.0))?,
        max_turn_rate_rad_s: t.number("max_turn_rate_rad_s", Some(2.0 * cruise / width))?,
        arrive_m: t.number("arrive_m", Some(length / 2.0))?,
        backoff_m: t.number("backoff_m", Some(length))?,
        rear_clearance_m: rear_clearance, backoff_speed_mps: reverse_speed,
    };
    let wander = WanderParams { turn_rad: t.angle("wander_turn", 90.0f64.to_radians())?, min_s: wander_min, max_s: wander_max };
    let reverse = ReverseParams { ahead_rad: t.angle("reverse_ahead", 20.0f64.to_radians())?, speed_mps: reverse_speed,
                                  clearance_m: rear_clearance };
    let mut keys = BTreeMap::new();
    for (name, default) in KEY_DEFAULTS {
        keys.insert(name.to_string(), t.string(name, default)?);
    }
    if robot.sensors.is_empty() {
        return Err(format!("{}: sensors: the vital layer needs range sensors", ctx.file));
    }
    Ok((arbiter, wander, reverse, keys))
}

/// A number as Python's `_finite` takes it: an int or a finite float (never a bool).
fn finite(value: Option<&Value>) -> Option<f64> {
    match value? {
        Value::Float(f) if f.is_finite() => Some(*f),
        Value::Int(n) => Some(*n as f64),
        _ => None,
    }
}

fn behaviours_of(value: &Value) -> Option<Vec<String>> {
    let names = value.as_map()?.get("behaviours")?.as_array()?;
    let names: Vec<String> = names.iter().map(|n| n.as_str().filter(|n| BEHAVIOURS.contains(n)).map(String::from))
        .collect::<Option<_>>()?;
    let mut set: Vec<String> = names;
    set.sort();
    set.dedup();
    Some(set)
}

/// Some(None): the functional layer says there is no target.
fn target_of(value: &Value) -> Option<Option<Target>> {
    let map = value.as_map()?;
    let is_final = match map.get("final") {
        None => false,
        Some(Value::Bool(b)) => *b,
        Some(_) => return None,
    };
    let place = map.get("target_m")?;
    let xy: Vec<f64> = match place {
        Value::Nil => return Some(None),
        Value::NdArray(a) => a.to_f64()?,
        Value::Array(items) => items.iter().map(|v| finite(Some(v))).collect::<Option<_>>()?,
        _ => return None,
    };
    if xy.len() != 2 || !xy.iter().all(|v| v.is_finite()) {
        return None;
    }
    Some(Some(Target { x_m: xy[0], y_m: xy[1], is_final }))
}

fn pose_of(value: &Value) -> Option<Pose> {
    let map = value.as_map()?;
    Some(Pose::of(finite(map.get("x_m"))?, finite(map.get("y_m"))?, finite(map.get("theta_rad"))?))
}

fn ranges_of(value: &Value, n_sensors: usize) -> Option<Vec<f64>> {
    let ranges: Vec<f64> = match value.as_map()?.get("ranges_m")? {
        Value::Array(items) => items.iter().map(|v| finite(Some(v))).collect::<Option<_>>()?,
        Value::NdArray(a) if a.shape.len() == 1 => match a.dtype.as_str() {
            "<f8" => a.to_f64()?,
            "<f4" => a.data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64).collect(),
            _ => return None,
        },
        _ => return None,
    };
    (ranges.len() == n_sensors && ranges.iter().all(|r| r.is_finite() && *r >= 0.0)).then_some(ranges)
}

pub struct Vital {
    period: Option<u64>,
    keys: BTreeMap<String, String>,
    arbiter: Option<Arbiter>,
    dropped: i128,
    seen: BTreeMap<String, i128>,
    rng_state: Value,
}

impl Vital {
    pub fn new(period: Option<u64>) -> Vital {
        Vital { period, keys: BTreeMap::new(), arbiter: None, dropped: 0, seen: BTreeMap::new(), rng_state: Value::Nil }
    }

    /// The parsed entry, None when absent or malformed (a new malformed version is counted once).
    fn read<T>(&mut self, bb: &Snapshot, param: &str, parse: impl Fn(&Value) -> Option<T>) -> Result<Option<T>, String> {
        let key = &self.keys[param];
        let Some(entry) = bb.entries.get(key.as_str()) else {
            bb.get(key)?; // a key not declared is the step's error, as in Python
            return Ok(None);
        };
        match parse(&entry.value) {
            Some(parsed) => Ok(Some(parsed)),
            None => {
                let written = entry.tick as i128;
                if self.seen.get(key) != Some(&written) {
                    self.seen.insert(key.clone(), written);
                    self.dropped += 1;
                }
                Ok(None)
            }
        }
    }

    fn view(decision: &Decision, pose: Option<Pose>) -> Value {
        let to_map = |v: (f64, f64)| {
            let (x, y) = pose.map_or(v, |p| p.to_map(v));
            Value::Array(vec![Value::Float(x), Value::Float(y)])
        };
        Value::map([
            ("active", Value::Array(decision.active.iter().map(|a| Value::str(*a)).collect())),
            ("vectors", Value::map(decision.vectors.iter().map(|(name, v)| (name.to_string(), to_map(*v))))),
            ("fused", to_map(decision.fused)), ("speed_mps", Value::Float(decision.speed_mps)),
        ])
    }
}

/// R250's state as `R250.state()` gives it in Python: the ring as a list of ints.
fn rng_list_state(rng: &R250) -> Value {
    Value::map([("format", Value::str("r250/1")),
                ("ring", Value::Array(rng.ring().iter().map(|w| Value::Int(*w as i128)).collect())),
                ("spare", rng.spare().map_or(Value::Nil, Value::Float))])
}

impl Participant for Vital {
    fn period(&self) -> Option<u64> {
        self.period
    }

    fn reads(&self) -> Vec<String> {
        self.keys.values().cloned().collect()
    }

    fn state_format(&self) -> Option<&str> {
        Some(STATE_FORMAT)
    }

    fn setup(&mut self, ctx: &Context) -> Result<(), String> {
        let (arbiter, wander, reverse, keys) = parse_params(ctx)?;
        let robot = robot_config(&ctx.file, &ctx.sections)?;
        self.keys = keys;
        self.arbiter = Some(Arbiter::new(arbiter, SensorRing::of_robot(&robot), Wander::new(wander, ctx.dt_s),
                                         Reverse::new(reverse), ctx.dt_s));
        Ok(())
    }

    fn step(&mut self, _tick: u64, bb: &Snapshot, rng: &mut R250) -> Result<BTreeMap<String, Value>, String> {
        let n_sensors = self.arbiter.as_ref().ok_or("vital stepped before setup")?.ring.n_sensors();
        let enabled = self.read(bb, "state_key", behaviours_of)?;
        let ranges = self.read(bb, "ranges_key", |v| ranges_of(v, n_sensors))?;
        let pose = self.read(bb, "estimate_key", pose_of)?;
        let target = self.read(bb, "target_key", target_of)?.flatten();
        let arbiter = self.arbiter.as_mut().unwrap();
        let clearances = ranges.map(|r| arbiter.ring.clearances_m(&r));
        let decision = arbiter.step(&enabled.unwrap_or_default(), clearances.as_deref(), pose, target, rng);
        self.rng_state = rng_list_state(rng);
        Ok(BTreeMap::from([
            ("command".to_string(), decision.command.value()),
            ("behaviours".to_string(), Vital::view(&decision, pose)),
            ("dropped".to_string(), Value::Int(self.dropped)),
        ]))
    }

    fn state(&self) -> Value {
        let arbiter = self.arbiter.as_ref().map_or(Value::Nil, Arbiter::state);
        Value::map([("arbiter", arbiter), ("dropped", Value::Int(self.dropped)),
                    ("seen", Value::map(self.seen.iter().map(|(k, v)| (k.clone(), Value::Int(*v))))),
                    ("rng", self.rng_state.clone())])
    }

    fn restore(&mut self, state: &Value) -> Result<(), String> {
        self.arbiter.as_mut().ok_or("restore before setup")?.restore(state.get("arbiter").ok_or("vital state: arbiter")?)?;
        self.dropped = state.get("dropped").and_then(Value::as_int).ok_or("vital state: dropped")?;
        self.seen = state.get("seen").and_then(Value::as_map).ok_or("vital state: seen")?.iter()
            .map(|(k, v)| v.as_int().map(|n| (k.clone(), n))).collect::<Option<_>>().ok_or("vital state: seen")?;
        self.rng_state = state.get("rng").cloned().ok_or("vital state: rng")?;
        Ok(())
    }
}

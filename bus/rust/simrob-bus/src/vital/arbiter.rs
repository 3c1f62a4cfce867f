//! The vital layer's arbiter (layers/arbiter.py): enables and inhibits behaviours, fuses their vectors
//! and turns the direction into the world's command, the same operations in the same order.

use std::collections::BTreeMap;

use simrob_wire::codec::Value;
use simrob_wire::detmath;
use simrob_wire::fsum::fsum;
use simrob_wire::r250::R250;

use super::behaviours::{angle_of, avoid_obstacles, go_to_target, py_max, py_min, py_min_np, unit, Pose, Reverse,
                        SensorRing, Vector, Wander, ZERO};

/// The robot's actuators and the arbiter's tuning (lengths m, speeds m/s, angles rad): as ArbiterParams.
#[derive(Clone, Debug)]
pub struct ArbiterParams {
    pub ackermann: bool,
    pub wheelbase_m: f64,
    pub max_steer_rad: f64,
    pub axle_m: f64,
    pub cruise_speed_mps: f64,
    pub min_speed_frac: f64,
    pub slow_down_m: f64,
    pub stop_m: f64,
    pub front_rad: f64,
    pub influence_m: f64,
    pub repulsion_gain: f64,
    pub avoid_sector_rad: f64,
    pub avoid_weight: f64,
    pub steer_gain: f64,
    pub turn_gain_per_s: f64,
    pub max_turn_rate_rad_s: f64,
    pub arrive_m: f64,
    pub backoff_m: f64,
    pub rear_clearance_m: f64,
    pub backoff_speed_mps: f64,
}

/// The functional layer's current target (m) and whether it is the plan's last.
#[derive(Clone, Copy, Debug)]
pub struct Target {
    pub x_m: f64,
    pub y_m: f64,
    pub is_final: bool,
}

/// A world command: `drive`, `wheels` or `stop`.
#[derive(Clone, Copy, Debug)]
pub enum Command {
    Drive { speed_mps: f64, steer_rad: f64 },
    Wheels { left_mps: f64, right_mps: f64 },
    Stop,
}

impl Command {
    pub fn value(&self) -> Value {
        match *self {
            Command::Drive { speed_mps, steer_rad } => Value::map([("op", Value::str("drive")),
                ("speed_mps", Value::Float(speed_mps)), ("steer_rad", Value::Float(steer_rad))]),
            Command::Wheels { left_mps, right_mps } => Value::map([("op", Value::str("wheels")),
                ("left_mps", Value::Float(left_mps)), ("right_mps", Value::Float(right_mps))]),
            Command::Stop => Value::map([("op", Value::str("stop"))]),
        }
    }
}

/// One tick of the arbiter: the behaviours that acted (sorted), their vectors and the fused one (robot
/// frame), the traction speed, the command, and whether an obstacle stopped it.
pub struct Decision {
    pub active: Vec<&'static str>,
    pub vectors: BTreeMap<&'static str, Vector>,
    pub fused: Vector,
    pub speed_mps: f64,
    pub command: Command,
    pub blocked: bool,
}

/// The fusion rules: avoid alone DR; wander + avoid W + avoid_weight * DR; avoid + goto A + DR; normalized.
pub fn fuse(vectors: &BTreeMap<&'static str, Vector>, avoid_weight: f64) -> Vector {
    let weight = |name: &str| if name == "avoid" && vectors.contains_key("wander") { avoid_weight } else { 1.0 };
    let x = fsum(vectors.iter().map(|(name, v)| weight(name) * v.0));
    let y = fsum(vectors.iter().map(|(name, v)| weight(name) * v.1));
    unit(x, y)
}

pub fn speed_for(p: &ArbiterParams, front_m: f64, fused: Vector, goal_m: Option<f64>) -> f64 {
    if front_m < p.stop_m {
        return 0.0;
    }
    let span = p.slow_down_m - p.stop_m;
    let near = if front_m >= p.slow_down_m { 1.0 } else { (front_m - p.stop_m) / span };
    let mut factor = py_min(near, py_max(fused.0, 0.0));
    if let Some(goal) = goal_m {
        factor = py_min(factor, goal / p.slow_down_m);
    }
    p.cruise_speed_mps * py_max(p.min_speed_frac, py_min(1.0, factor))
}

pub fn command_for(p: &ArbiterParams, speed_mps: f64, fused: Vector) -> Command {
    let heading_error_rad = angle_of(fused);
    if p.ackermann {
        let steer = py_max(-p.max_steer_rad, py_min(p.max_steer_rad, p.steer_gain * heading_error_rad));
        return Command::Drive { speed_mps, steer_rad: steer };
    }
    let turn = py_max(-p.max_turn_rate_rad_s, py_min(p.max_turn_rate_rad_s, p.turn_gain_per_s * heading_error_rad));
    let forward = speed_mps * py_max(0.0, fused.0);
    let half = turn * p.axle_m / 2.0;
    Command::Wheels { left_mps: forward - half, right_mps: forward + half }
}

/// The yaw rate (rad/s) a command asks for.
pub fn yaw_rate_of(p: &ArbiterParams, command: &Command) -> f64 {
    match *command {
        Command::Drive { speed_mps, steer_rad } => {
            speed_mps * detmath::sin(steer_rad) / (detmath::cos(steer_rad) * p.wheelbase_m)
        }
        Command::Wheels { left_mps, right_mps } => (right_mps - left_mps) / p.axle_m,
        Command::Stop => 0.0,
    }
}

/// Python's `x ** 2`: the C library's pow, never folded into x * x.
fn squared(x: f64) -> f64 {
    x.powf(std::hint::black_box(2.0))
}

pub struct Arbiter {
    pub params: ArbiterParams,
    pub ring: SensorRing,
    pub wander: Wander,
    pub reverse: Reverse,
    pub dt_s: f64,
    pub heading_rad: f64,
    pub backoff_side: f64,
    front_mask: Vec<bool>,
    rear_mask: Vec<bool>,
    left_mask: Vec<bool>,
    right_mask: Vec<bool>,
}

fn and(a: &[bool], b: impl Iterator<Item = bool>) -> Vec<bool> {
    a.iter().zip(b).map(|(x, y)| *x && y).collect()
}

impl Arbiter {
    pub fn new(params: ArbiterParams, ring: SensorRing, wander: Wander, reverse: Reverse, dt_s: f64) -> Arbiter {
        let front_mask = ring.sector(params.front_rad, false);
        let rear_mask = ring.sector(params.front_rad, true);
        let sector = ring.sector(params.avoid_sector_rad, false);
        let left_mask = and(&sector, ring.sin_yaw.iter().map(|s| *s > 1e-9));
        let right_mask = and(&sector, ring.sin_yaw.iter().map(|s| *s < -1e-9));
        Arbiter { params, ring, wander, reverse, dt_s, heading_rad: 0.0, backoff_side: 0.0, front_mask, rear_mask,
                  left_mask, right_mask }
    }

    /// The least clearance among the masked sensors (numpy's min); inf when none is masked.
    fn least(clearances_m: &[f64], mask: &[bool]) -> f64 {
        clearances_m.iter().zip(mask).filter(|(_, m)| **m).map(|(c, _)| *c).reduce(py_min_np).unwrap_or(f64::INFINITY)
    }

    fn stopped(vectors: BTreeMap<&'static str, Vector>) -> Decision {
        let mut all = vectors;
        all.insert("stop", ZERO);
        Decision { active: vec!["stop"], vectors: all, fused: ZERO, speed_mps: 0.0, command: Command::Stop, blocked: false }
    }

    pub fn step(&mut self, enabled: &[String], clearances_m: Option<&[f64]>, pose: Option<Pose>, target: Option<Target>,
                rng: &mut R250) -> Decision {
        let decision = self.decide(enabled, clearances_m, pose, target, rng);
        if !decision.active.contains(&"reverse") {
            self.reverse.reset();
        }
        if !decision.blocked {
            self.backoff_side = 0.0;
        }
        if decision.active.contains(&"wander") {
            self.heading_rad += yaw_rate_of(&self.params, &decision.command) * self.dt_s;
        } else {
            self.wander.reset();
        }
        decision
    }

    fn decide(&mut self, enabled: &[String], clearances_m: Option<&[f64]>, pose: Option<Pose>, target: Option<Target>,
              rng: &mut R250) -> Decision {
        let p = self.params.clone();
        let on = |name: &str| enabled.iter().any(|e| e == name);
        let Some(clearances) = clearances_m else { return Arbiter::stopped(BTreeMap::new()) };
        if enabled.is_empty() || (on("stop") && !on("reverse")) {
            return Arbiter::stopped(BTreeMap::new());
        }
        let front = Arbiter::least(clearances, &self.front_mask);
        if on("reverse") {
            return self.reverse_decision(clearances, front, pose, target);
        }
        let needs_target = on("goto");
        if needs_target && (pose.is_none() || target.is_none()) {
            return Arbiter::stopped(BTreeMap::new());
        }
        let mut vectors = BTreeMap::new();
        let mut goal_m = None;
        if needs_target {
            let (pose, target) = (pose.unwrap(), target.unwrap());
            let goal = (squared(target.x_m - pose.x_m) + squared(target.y_m - pose.y_m)).sqrt();
            if target.is_final && goal <= p.arrive_m {
                return Arbiter::stopped(BTreeMap::new());
            }
            vectors.insert("goto", go_to_target(&pose, (target.x_m, target.y_m)));
            goal_m = target.is_final.then_some(goal);
        }
        if on("wander") {
            vectors.insert("wander", self.wander.step(rng, self.heading_rad));
        }
        if on("avoid") {
            vectors.insert("avoid", avoid_obstacles(&self.ring, clearances, p.influence_m, p.repulsion_gain, p.avoid_sector_rad));
        }
        let fused = fuse(&vectors, p.avoid_weight);
        if fused.0 == 0.0 && fused.1 == 0.0 {
            return Arbiter::stopped(vectors);
        }
        let speed = speed_for(&p, front, fused, goal_m);
        let rear = Arbiter::least(clearances, &self.rear_mask);
        if self.backoff_side != 0.0 && (front >= p.backoff_m || rear < p.rear_clearance_m) {
            self.backoff_side = 0.0;
        }
        if speed == 0.0 && self.backoff_side == 0.0 && rear >= p.rear_clearance_m {
            self.backoff_side = self.free_side(clearances, fused);
        }
        let active: Vec<&'static str> = vectors.keys().copied().collect();
        if self.backoff_side != 0.0 {
            let command = self.curve(-p.backoff_speed_mps, self.backoff_side);
            return Decision { active, vectors, fused, speed_mps: -p.backoff_speed_mps, command, blocked: true };
        }
        if speed == 0.0 {
            return Decision { active, vectors, fused, speed_mps: 0.0, command: Command::Stop, blocked: true };
        }
        let command = command_for(&p, speed, fused);
        Decision { active, vectors, fused, speed_mps: speed, command, blocked: false }
    }

    fn free_side(&self, clearances_m: &[f64], fused: Vector) -> f64 {
        if fused.1.abs() > 0.1 {
            return if fused.1 > 0.0 { 1.0 } else { -1.0 };
        }
        let capped: Vec<f64> = clearances_m.iter().map(|c| py_min_np(*c, self.params.influence_m)).collect();
        let left = fsum(capped.iter().zip(&self.left_mask).filter(|(_, m)| **m).map(|(c, _)| *c));
        let right = fsum(capped.iter().zip(&self.right_mask).filter(|(_, m)| **m).map(|(c, _)| *c));
        if left >= right { 1.0 } else { -1.0 }
    }

    fn curve(&self, speed_mps: f64, yaw_sign: f64) -> Command {
        let p = &self.params;
        if p.ackermann {
            let steer = yaw_sign * p.max_steer_rad * (if speed_mps > 0.0 { 1.0 } else { -1.0 });
            return Command::Drive { speed_mps, steer_rad: steer };
        }
        let half = yaw_sign * p.max_turn_rate_rad_s * p.axle_m / 2.0;
        Command::Wheels { left_mps: speed_mps - half, right_mps: speed_mps + half }
    }

    fn reverse_decision(&mut self, clearances_m: &[f64], front: f64, pose: Option<Pose>, target: Option<Target>) -> Decision {
        let (Some(pose), Some(target)) = (pose, target) else { return Arbiter::stopped(BTreeMap::new()) };
        let bearing = angle_of(go_to_target(&pose, (target.x_m, target.y_m)));
        let rear = Arbiter::least(clearances_m, &self.rear_mask);
        let step = self.reverse.step(bearing, front, rear);
        if step.done || step.speed_mps == 0.0 {
            return Decision { active: vec!["reverse"], vectors: BTreeMap::from([("reverse", ZERO)]), fused: ZERO,
                              speed_mps: 0.0, command: Command::Stop, blocked: !step.done };
        }
        let direction = if step.speed_mps > 0.0 { (1.0, 0.0) } else { (-1.0, 0.0) };
        Decision { active: vec!["reverse"], vectors: BTreeMap::from([("reverse", direction)]), fused: direction,
                   speed_mps: step.speed_mps, command: self.curve(step.speed_mps, step.yaw_sign), blocked: false }
    }

    pub fn state(&self) -> Value {
        Value::map([("heading_rad", Value::Float(self.heading_rad)), ("backoff_side", Value::Float(self.backoff_side)),
                    ("wander", self.wander.state()), ("reverse", self.reverse.state())])
    }

    pub fn restore(&mut self, state: &Value) -> Result<(), String> {
        self.heading_rad = state.get("heading_rad").and_then(Value::as_f64).ok_or("arbiter.heading_rad")?;
        self.backoff_side = state.get("backoff_side").and_then(Value::as_f64).ok_or("arbiter.backoff_side")?;
        self.wander.restore(state.get("wander").ok_or("arbiter.wander")?)?;
        self.reverse.restore(state.get("reverse").ok_or("arbiter.reverse")?)
    }
}

//! The vital layer's five behaviours (layers/behaviours.py), the same operations in the same order:
//! Stop, Wander, AvoidObstacles, GoToTarget, Reverse. Vectors are in the robot frame, unit or zero.

use simrob_wire::codec::Value;
use simrob_wire::detmath;
use simrob_wire::fsum::fsum;
use simrob_wire::r250::R250;

use super::robot::RobotConfig;

pub type Vector = (f64, f64);
pub const ZERO: Vector = (0.0, 0.0);

/// Python's `max(a, b)`: `b` only when it is greater (so max(-0.0, 0.0) is -0.0).
pub fn py_max(a: f64, b: f64) -> f64 {
    if b > a { b } else { a }
}

/// Python's `min(a, b)`: `b` only when it is smaller.
pub fn py_min(a: f64, b: f64) -> f64 {
    if b < a { b } else { a }
}

/// (x, y) scaled to length 1; the zero vector stays zero.
pub fn unit(x: f64, y: f64) -> Vector {
    let norm = (x * x + y * y).sqrt();
    if norm == 0.0 { ZERO } else { (x / norm, y / norm) }
}

/// The direction of v in radians; 0 for the zero vector.
pub fn angle_of(v: Vector) -> f64 {
    if v.0 == 0.0 && v.1 == 0.0 { 0.0 } else { detmath::atan2(v.1, v.0) }
}

/// Where the range sensors look (per sensor): axis, its unit direction, the distance from the sensor to
/// the footprint's edge along it (m), and the range at or beyond which a reading saw nothing (m).
pub struct SensorRing {
    pub yaw_rad: Vec<f64>,
    pub cos_yaw: Vec<f64>,
    pub sin_yaw: Vec<f64>,
    pub body_m: Vec<f64>,
    pub max_range_m: Vec<f64>,
}

impl SensorRing {
    pub fn of_robot(robot: &RobotConfig) -> SensorRing {
        let yaw: Vec<f64> = robot.sensors.iter().map(|s| detmath::wrap_angle(s.yaw_rad)).collect();
        let cos_yaw: Vec<f64> = yaw.iter().map(|y| detmath::cos(*y)).collect();
        let sin_yaw: Vec<f64> = yaw.iter().map(|y| detmath::sin(*y)).collect();
        let (hl, hw, cx) = (robot.length_m / 2.0, robot.width_m / 2.0, robot.center_x_m);
        let body_m = robot.sensors.iter().zip(cos_yaw.iter().zip(&sin_yaw)).map(|(s, (&c, &si))| {
            let mut exits = Vec::new();
            if c > 1e-12 {
                exits.push((cx + hl - s.x_m) / c);
            }
            if c < -1e-12 {
                exits.push((cx - hl - s.x_m) / c);
            }
            if si > 1e-12 {
                exits.push((hw - s.y_m) / si);
            }
            if si < -1e-12 {
                exits.push((-hw - s.y_m) / si);
            }
            let least = exits.iter().copied().reduce(py_min).unwrap_or(f64::INFINITY);
            py_max(0.0, least)
        }).collect();
        SensorRing { yaw_rad: yaw, cos_yaw, sin_yaw, body_m, max_range_m: robot.sensors.iter().map(|s| s.max_range_m).collect() }
    }

    pub fn n_sensors(&self) -> usize {
        self.yaw_rad.len()
    }

    /// Readings -> clearance from the body; +inf where nothing was seen.
    pub fn clearances_m(&self, ranges_m: &[f64]) -> Vec<f64> {
        ranges_m.iter().enumerate().map(|(i, &r)| {
            if r < self.max_range_m[i] {
                let c = r - self.body_m[i];
                if c > 0.0 { c } else { 0.0 }
            } else {
                f64::INFINITY
            }
        }).collect()
    }

    /// The sensors within half_angle of straight ahead (or straight behind).
    pub fn sector(&self, half_angle_rad: f64, rear: bool) -> Vec<bool> {
        self.yaw_rad.iter().map(|y| {
            let off = if rear { std::f64::consts::PI - y.abs() } else { y.abs() };
            off <= half_angle_rad + 1e-9
        }).collect()
    }
}

/// AvoidObstacles: the vector potential field DR, normalized (see the Python docstring).
pub fn avoid_obstacles(ring: &SensorRing, clearances_m: &[f64], influence_m: f64, gain: f64, sector_rad: f64) -> Vector {
    let front = ring.sector(sector_rad, false);
    let strength: Vec<f64> = clearances_m.iter().enumerate().map(|(i, &c)| {
        if front[i] && c < influence_m { gain * (1.0 - py_min_np(c, influence_m) / influence_m) } else { 0.0 }
    }).collect();
    let x = 1.0 - fsum(strength.iter().zip(&ring.cos_yaw).map(|(s, c)| s * c));
    let y = -fsum(strength.iter().zip(&ring.sin_yaw).map(|(s, c)| s * c));
    unit(x, y)
}

/// numpy's `minimum(a, b)` of two non-NaN floats.
pub fn py_min_np(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

/// An estimated pose (m, m, rad) with its heading's cosine and sine.
#[derive(Clone, Copy, Debug)]
pub struct Pose {
    pub x_m: f64,
    pub y_m: f64,
    pub theta_rad: f64,
    pub cos: f64,
    pub sin: f64,
}

impl Pose {
    pub fn of(x_m: f64, y_m: f64, theta_rad: f64) -> Pose {
        Pose { x_m, y_m, theta_rad, cos: detmath::cos(theta_rad), sin: detmath::sin(theta_rad) }
    }

    /// A robot-frame vector in the map frame.
    pub fn to_map(&self, v: Vector) -> Vector {
        (self.cos * v.0 - self.sin * v.1, self.sin * v.0 + self.cos * v.1)
    }
}

/// GoToTarget: the unit vector from the estimated pose to the target (robot frame).
pub fn go_to_target(pose: &Pose, target_m: (f64, f64)) -> Vector {
    let (dx, dy) = (target_m.0 - pose.x_m, target_m.1 - pose.y_m);
    unit(pose.cos * dx + pose.sin * dy, -pose.sin * dx + pose.cos * dy)
}

#[derive(Clone, Copy, Debug)]
pub struct WanderParams {
    pub turn_rad: f64,
    pub min_s: f64,
    pub max_s: f64,
}

/// Wander: a heading and a duration drawn from R250 (heading first), followed until the time is up.
pub struct Wander {
    pub params: WanderParams,
    pub dt_s: f64,
    pub goal_rad: f64,
    pub ticks_left: i64,
    pub draws: i64,
}

impl Wander {
    pub fn new(params: WanderParams, dt_s: f64) -> Wander {
        Wander { params, dt_s, goal_rad: 0.0, ticks_left: 0, draws: 0 }
    }

    pub fn reset(&mut self) {
        self.ticks_left = 0;
    }

    pub fn step(&mut self, rng: &mut R250, heading_rad: f64) -> Vector {
        if self.ticks_left <= 0 {
            let p = self.params;
            self.goal_rad = heading_rad + (2.0 * rng.uniform() - 1.0) * p.turn_rad;
            let seconds = p.min_s + rng.uniform() * (p.max_s - p.min_s);
            self.ticks_left = ((seconds / self.dt_s).round_ties_even() as i64).max(1);
            self.draws += 1;
        }
        self.ticks_left -= 1;
        let off = self.goal_rad - heading_rad;
        unit(detmath::cos(off), detmath::sin(off))
    }

    pub fn state(&self) -> Value {
        Value::map([("goal_rad", Value::Float(self.goal_rad)), ("ticks_left", Value::Int(self.ticks_left as i128)),
                    ("draws", Value::Int(self.draws as i128))])
    }

    pub fn restore(&mut self, state: &Value) -> Result<(), String> {
        self.goal_rad = state.get("goal_rad").and_then(Value::as_f64).ok_or("wander.goal_rad")?;
        self.ticks_left = state.get("ticks_left").and_then(Value::as_i64).ok_or("wander.ticks_left")?;
        self.draws = state.get("draws").and_then(Value::as_i64).ok_or("wander.draws")?;
        Ok(())
    }
}

#[derive(Clone, Copy, Debug)]
pub struct ReverseParams {
    pub ahead_rad: f64,
    pub speed_mps: f64,
    pub clearance_m: f64,
}

/// Reverse's output: traction speed (negative backwards), turn side (+1 left, -1 right), target ahead.
pub struct ReverseMove {
    pub speed_mps: f64,
    pub yaw_sign: f64,
    pub done: bool,
}

/// Reverse: backs up in a curve until the target is ahead (a K-turn when the rear is blocked).
pub struct Reverse {
    pub params: ReverseParams,
    pub yaw_sign: f64,
    pub forward: bool,
}

impl Reverse {
    pub fn new(params: ReverseParams) -> Reverse {
        Reverse { params, yaw_sign: 0.0, forward: false }
    }

    pub fn reset(&mut self) {
        self.yaw_sign = 0.0;
        self.forward = false;
    }

    pub fn step(&mut self, bearing: f64, front_m: f64, rear_m: f64) -> ReverseMove {
        let p = self.params;
        if bearing.abs() <= p.ahead_rad {
            self.reset();
            return ReverseMove { speed_mps: 0.0, yaw_sign: 0.0, done: true };
        }
        if self.yaw_sign == 0.0 {
            self.yaw_sign = if bearing >= 0.0 { 1.0 } else { -1.0 };
        }
        if self.forward && front_m < p.clearance_m {
            self.forward = false;
        } else if !self.forward && rear_m < p.clearance_m {
            self.forward = true;
        }
        if front_m < p.clearance_m && rear_m < p.clearance_m {
            return ReverseMove { speed_mps: 0.0, yaw_sign: self.yaw_sign, done: false };
        }
        let speed = if self.forward { p.speed_mps } else { -p.speed_mps };
        ReverseMove { speed_mps: speed, yaw_sign: self.yaw_sign, done: false }
    }

    pub fn state(&self) -> Value {
        Value::map([("yaw_sign", Value::Float(self.yaw_sign)), ("forward", Value::Bool(self.forward))])
    }

    pub fn restore(&mut self, state: &Value) -> Result<(), String> {
        self.yaw_sign = state.get("yaw_sign").and_then(Value::as_f64).ok_or("reverse.yaw_sign")?;
        self.forward = match state.get("forward") {
            Some(Value::Bool(b)) => *b,
            _ => return Err("reverse.forward".into()),
        };
        Ok(())
    }
}

//! The part of a scenario's `[robot]` and `[sensors]` tables the vital layer needs (scenarios/robot.py):
//! kinematics kind and dimensions, each range sensor's pose and range limit, with robot.py's defaults.
//! The scenario was validated by `simrob` (Python) at load time; what is missing or mistyped here is an
//! error naming the field.

use std::collections::BTreeMap;

use simrob_wire::codec::Value;
use simrob_wire::detmath;

pub struct RangeSensor {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    pub max_range_m: f64,
}

pub struct RobotConfig {
    pub kind: String,
    pub length_m: f64,
    pub width_m: f64,
    pub wheelbase_m: f64,
    pub axle_m: f64,
    pub max_steer_rad: f64,
    pub max_speed_mps: f64,
    pub center_x_m: f64,
    pub sensors: Vec<RangeSensor>,
}

static EMPTY: BTreeMap<String, Value> = BTreeMap::new();

/// A table's typed fields, errors named `<file>: <prefix>.<key>: ...`.
pub struct Fields<'a> {
    pub file: &'a str,
    pub prefix: String,
    pub table: &'a BTreeMap<String, Value>,
}

impl Fields<'_> {
    pub fn error(&self, key: &str, problem: &str) -> String {
        format!("{}: {}.{key}: {problem}", self.file, self.prefix)
    }

    pub fn has(&self, key: &str) -> bool {
        self.table.contains_key(key)
    }

    /// A finite number (an integer is taken as a float), or `default` when absent.
    pub fn number(&self, key: &str, default: Option<f64>) -> Result<f64, String> {
        match self.table.get(key) {
            None => default.ok_or_else(|| self.error(key, "missing")),
            Some(Value::Float(f)) if f.is_finite() => Ok(*f),
            Some(Value::Int(n)) => Ok(*n as f64),
            Some(_) => Err(self.error(key, "expected a finite number")),
        }
    }

    /// `<base>_rad` or `<base>_deg` -> radians (math.radians: x * (pi / 180)).
    pub fn angle(&self, base: &str, default_rad: f64) -> Result<f64, String> {
        let deg = format!("{base}_deg");
        if self.has(&deg) {
            return Ok(self.number(&deg, None)?.to_radians());
        }
        self.number(&format!("{base}_rad"), Some(default_rad))
    }

    pub fn string(&self, key: &str, default: &str) -> Result<String, String> {
        match self.table.get(key) {
            None => Ok(default.to_string()),
            Some(v) => v.as_str().map(String::from).ok_or_else(|| self.error(key, "expected a string")),
        }
    }
}

fn preset_max_range_m(preset: &str) -> f64 {
    match preset {
        "laser" => 30.0,
        "infrared" => 0.80,
        _ => 10.0,
    }
}

fn table<'a>(sections: &'a BTreeMap<String, Value>, name: &str) -> &'a BTreeMap<String, Value> {
    sections.get(name).and_then(Value::as_map).unwrap_or(&EMPTY)
}

pub fn robot_config(file: &str, sections: &BTreeMap<String, Value>) -> Result<RobotConfig, String> {
    let t = Fields { file, prefix: "robot".into(), table: table(sections, "robot") };
    let kind = t.string("kind", "")?;
    if kind != "ackermann" && kind != "differential" {
        return Err(t.error("kind", "must be \"ackermann\" or \"differential\""));
    }
    let length_m = t.number("length_m", None)?;
    let width_m = t.number("width_m", None)?;
    let (mut wheelbase_m, mut axle_m, mut max_steer_rad) = (0.0, 0.0, 0.0);
    let center_default = if kind == "ackermann" {
        wheelbase_m = t.number("wheelbase_m", None)?;
        max_steer_rad = t.angle("max_steer", 30.0f64.to_radians())?;
        wheelbase_m / 2.0
    } else {
        axle_m = t.number("axle_m", None)?;
        0.0
    };
    let mut robot = RobotConfig {
        kind, length_m, width_m, wheelbase_m, axle_m, max_steer_rad,
        max_speed_mps: t.number("max_speed_mps", Some(1.0))?, center_x_m: t.number("center_x_m", Some(center_default))?,
        sensors: Vec::new(),
    };
    robot.sensors = sensors(file, table(sections, "sensors"), &robot)?;
    Ok(robot)
}

fn sensors(file: &str, sensors: &BTreeMap<String, Value>, robot: &RobotConfig) -> Result<Vec<RangeSensor>, String> {
    let t = Fields { file, prefix: "sensors".into(), table: sensors };
    let mut result = Vec::new();
    if t.has("ring") {
        let n = sensors.get("ring").and_then(Value::as_i64).filter(|n| *n >= 1)
            .ok_or_else(|| t.error("ring", "expected an integer >= 1"))?;
        let radius = t.number("ring_radius_m", Some(super::behaviours::py_min(robot.length_m, robot.width_m) / 2.0))?;
        let max_range = t.number("max_range_m", Some(preset_max_range_m(&t.string("preset", "sonar")?)))?;
        for i in 0..n {
            let yaw = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
            result.push(RangeSensor { x_m: robot.center_x_m + radius * detmath::cos(yaw), y_m: radius * detmath::sin(yaw),
                                      yaw_rad: yaw, max_range_m: max_range });
        }
    }
    if let Some(items) = sensors.get("range") {
        let items = items.as_array().ok_or_else(|| t.error("range", "must be an array of tables"))?;
        for (i, item) in items.iter().enumerate() {
            let st = Fields { file, prefix: format!("sensors.range[{i}]"),
                              table: item.as_map().ok_or_else(|| t.error("range", "must be an array of tables"))? };
            let max_range = st.number("max_range_m", Some(preset_max_range_m(&st.string("preset", "sonar")?)))?;
            result.push(RangeSensor { x_m: st.number("x_m", Some(0.0))?, y_m: st.number("y_m", Some(0.0))?,
                                      yaw_rad: st.angle("yaw", 0.0)?, max_range_m: max_range });
        }
    }
    Ok(result)
}

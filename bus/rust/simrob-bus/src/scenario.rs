//! The part of a scenario TOML a Rust node needs: the run's seed, dt and length, and one role's table
//! (docs/scenario-format.md).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use simrob_wire::codec::Value;

/// A bad scenario, named by file and field, with how to fix it (as bus.errors.ScenarioError).
#[derive(Debug)]
pub struct ScenarioError {
    pub file: String,
    pub field: String,
    pub problem: String,
    pub fix: String,
}

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}: {}", self.file, self.field, self.problem)?;
        if !self.fix.is_empty() {
            write!(f, " (fix: {})", self.fix)?;
        }
        Ok(())
    }
}

fn error(file: &Path, field: &str, problem: &str, fix: &str) -> ScenarioError {
    ScenarioError { file: file.display().to_string(), field: field.into(), problem: problem.into(), fix: fix.into() }
}

/// One role's spec: its implementation, its period if the scenario gives one (Some(None) for 0), its params.
#[derive(Debug)]
pub struct RoleSpec {
    pub name: String,
    pub implementation: String,
    pub period: Option<Option<u64>>,
    pub params: BTreeMap<String, Value>,
}

#[derive(Debug)]
pub struct Scenario {
    pub path: PathBuf,
    pub name: String,
    pub seed: i128,
    pub dt_s: f64,
    pub ticks: u64,
    pub roles: BTreeMap<String, RoleSpec>,
    /// The other top-level tables (`robot`, `sensors`, ...), by name.
    pub sections: BTreeMap<String, Value>,
}

/// A scenario name (scenarios/<name>/scenario.toml under `root`) or a path to a TOML file.
pub fn scenario_path(name_or_path: &str, root: &Path) -> PathBuf {
    let candidate = PathBuf::from(name_or_path);
    if name_or_path.ends_with(".toml") || candidate.exists() {
        candidate
    } else {
        root.join("scenarios").join(name_or_path).join("scenario.toml")
    }
}

fn to_value(v: &toml::Value) -> Value {
    match v {
        toml::Value::String(s) => Value::str(s.clone()),
        toml::Value::Integer(n) => Value::Int(*n as i128),
        toml::Value::Float(f) => Value::Float(*f),
        toml::Value::Boolean(b) => Value::Bool(*b),
        toml::Value::Datetime(d) => Value::str(d.to_string()),
        toml::Value::Array(a) => Value::Array(a.iter().map(to_value).collect()),
        toml::Value::Table(t) => Value::map(t.iter().map(|(k, v)| (k.clone(), to_value(v)))),
    }
}

pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| error(path, "file", &format!("cannot be read ({e})"), "give a scenario name or a TOML path"))?;
    let doc: toml::Table = text.parse().map_err(|e| error(path, "file", &format!("is not valid TOML ({e})"), ""))?;
    let run = doc.get("run").and_then(toml::Value::as_table)
        .ok_or_else(|| error(path, "run", "missing", "add a [run] table"))?;
    let seed = run.get("seed").and_then(toml::Value::as_integer)
        .ok_or_else(|| error(path, "run.seed", "must be an integer", "write seed = 1"))?;
    let dt_s = run.get("dt_s").and_then(|v| v.as_float().or(v.as_integer().map(|n| n as f64)))
        .ok_or_else(|| error(path, "run.dt_s", "must be a number", "write dt_s = 0.05"))?;
    let ticks = run.get("ticks").and_then(toml::Value::as_integer).filter(|t| *t >= 1)
        .ok_or_else(|| error(path, "run.ticks", "must be an integer >= 1", "give the run length in ticks"))?;
    let table = doc.get("roles").and_then(toml::Value::as_table)
        .ok_or_else(|| error(path, "roles", "no roles", "add at least one [roles.<name>] table with impl"))?;
    let mut roles = BTreeMap::new();
    for (name, body) in table {
        let body = body.as_table().ok_or_else(|| error(path, &format!("roles.{name}"), "must be a table", ""))?;
        let implementation = body.get("impl").and_then(toml::Value::as_str)
            .ok_or_else(|| error(path, &format!("roles.{name}.impl"), "missing", "add impl = \"module:Class\""))?;
        let period = match body.get("period") {
            None => None,
            Some(v) => match v.as_integer() {
                Some(p) if p >= 0 => Some((p > 0).then_some(p as u64)),
                _ => return Err(error(path, &format!("roles.{name}.period"), "must be an integer >= 0",
                                      "use 0 for 'only when woken'")),
            },
        };
        let params = body.iter().filter(|(k, _)| k.as_str() != "impl" && k.as_str() != "period")
            .map(|(k, v)| (k.clone(), to_value(v))).collect();
        roles.insert(name.clone(), RoleSpec { name: name.clone(), implementation: implementation.into(), period, params });
    }
    let name = run.get("name").and_then(toml::Value::as_str).map(String::from)
        .unwrap_or_else(|| path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default());
    let sections = doc.iter().filter(|(k, v)| k.as_str() != "run" && k.as_str() != "roles" && v.is_table())
        .map(|(k, v)| (k.clone(), to_value(v))).collect();
    Ok(Scenario { path: path.to_path_buf(), name, seed: seed as i128, dt_s, ticks: ticks as u64, roles, sections })
}

//! `simrob-node-rs ROLE --scenario S --connect ENDPOINT [...]`: runs one Rust role of a run, as `simrob node`.
//! Exit codes as simrob's: 0 done, 1 the run failed (connection, duplicate instance, a step's error),
//! 2 bad input (scenario, credentials, unknown role or implementation).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use simrob_bus::node::{Node, NodeError, RunKeys, Takeover, TAKEOVER_TIMEOUT};
use simrob_bus::participant::Context;
use simrob_bus::scenario::{self, ScenarioError};
use zenoh::Wait;

const EXIT_FAILED: u8 = 1;
const EXIT_BAD_INPUT: u8 = 2;
const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);
const USAGE: &str = "usage: simrob-node-rs ROLE --scenario NAME_OR_TOML --connect ENDPOINT [--seed N] [--ticks N] \
                     [--run-id ID] [--credentials FILE] [--tls DIR] [--impl rust:NAME] [--takeover NONCE [--at-tick N]]\n       \
                     simrob-node-rs ROLE --scenario NAME_OR_TOML --stdio [--seed N] [--impl rust:NAME]";

enum Failure {
    BadInput(String),
    Run(String),
}

impl From<ScenarioError> for Failure {
    fn from(e: ScenarioError) -> Failure {
        Failure::BadInput(e.to_string())
    }
}

#[derive(Default)]
struct Args {
    role: String,
    scenario: String,
    connect: String,
    seed: Option<i128>,
    ticks: Option<u64>,
    run_id: Option<String>,
    credentials: Option<PathBuf>,
    tls: Option<PathBuf>,
    implementation: Option<String>,
    takeover: Option<String>,
    at_tick: Option<u64>,
    stdio: bool,
}

fn parse_args() -> Result<Args, Failure> {
    let mut args = Args::default();
    let mut it = std::env::args().skip(1);
    let bad = |m: String| Failure::BadInput(format!("{m}\n{USAGE}"));
    while let Some(arg) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| bad(format!("{name} needs a value")));
        match arg.as_str() {
            "--scenario" => args.scenario = value("--scenario")?,
            "--connect" => args.connect = value("--connect")?,
            "--seed" => args.seed = Some(value("--seed")?.parse().map_err(|_| bad("--seed must be an integer".into()))?),
            "--ticks" => args.ticks = Some(value("--ticks")?.parse().map_err(|_| bad("--ticks must be an integer".into()))?),
            "--run-id" => args.run_id = Some(value("--run-id")?),
            "--credentials" => args.credentials = Some(PathBuf::from(value("--credentials")?)),
            "--tls" => args.tls = Some(PathBuf::from(value("--tls")?)),
            "--impl" => args.implementation = Some(value("--impl")?),
            "--takeover" => args.takeover = Some(value("--takeover")?),
            "--at-tick" => args.at_tick = Some(value("--at-tick")?.parse().map_err(|_| bad("--at-tick must be a tick >= 0".into()))?),
            "--stdio" => args.stdio = true,
            "-h" | "--help" => return Err(Failure::BadInput(USAGE.into())),
            other if other.starts_with('-') => return Err(bad(format!("unknown option {other}"))),
            other if args.role.is_empty() => args.role = other.into(),
            other => return Err(bad(format!("unexpected argument {other}"))),
        }
    }
    if args.role.is_empty() || args.scenario.is_empty() || (args.connect.is_empty() && !args.stdio) {
        return Err(bad("ROLE, --scenario and --connect (or --stdio) are required".into()));
    }
    if args.at_tick.is_some() && args.takeover.is_none() {
        return Err(bad("--at-tick goes with --takeover NONCE".into()));
    }
    Ok(args)
}

/// The repository root: $SIMROB_ROOT, else the folder four levels above the binary (bus/rust/target/<profile>).
fn repo_root() -> PathBuf {
    if let Ok(root) = std::env::var("SIMROB_ROOT") {
        return PathBuf::from(root);
    }
    std::env::current_exe().ok().and_then(|exe| exe.ancestors().nth(5).map(Path::to_path_buf)).unwrap_or_default()
}

/// The password of `user` from a credentials file: a `user:password` dictionary or a bare password.
fn own_password(path: &Path, user: &str) -> Result<String, Failure> {
    let file = path.display();
    let text = std::fs::read_to_string(path).map_err(|e| Failure::BadInput(format!(
        "{file}: credentials: cannot be read ({e}) (fix: pass the run's credentials file with --credentials)")))?;
    let text = text.trim();
    if !text.contains(':') {
        return Ok(text.to_string());
    }
    for (number, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match line.split_once(':') {
            Some((u, p)) if !u.is_empty() && !p.is_empty() => {
                if u == user {
                    return Ok(p.to_string());
                }
            }
            _ => return Err(Failure::BadInput(format!("{file}:{}: expected 'user:password'", number + 1))),
        }
    }
    Err(Failure::BadInput(format!("{file}: {user}: no password for this user (fix: regenerate the run's credentials)")))
}

/// The client's JSON5 config, as bus/acl.py `client_config`; `tls_link`: its `transport/link/tls` object.
fn client_config(endpoint: &str, user: &str, password: Option<&str>, tls_link: Option<&str>) -> String {
    let q = |s: &str| format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""));
    let mut transport = Vec::new();
    if let Some(p) = password {
        transport.push(format!(r#""auth": {{"usrpwd": {{"user": {}, "password": {}}}}}"#, q(user), q(p)));
    }
    if let Some(link) = tls_link {
        transport.push(format!(r#""link": {{"tls": {link}}}"#));
    }
    let auth = if transport.is_empty() { String::new() } else { format!(r#", "transport": {{{}}}"#, transport.join(", ")) };
    format!(r#"{{"mode": "client", "connect": {{"endpoints": [{}]}}, "scouting": {{"multicast": {{"enabled": false}}, "gossip": {{"enabled": false}}}}{auth}}}"#,
            q(endpoint))
}

fn connect(endpoint: &str, role: &str, password: Option<&str>, tls_link: Option<&str>) -> Result<zenoh::Session, Failure> {
    let config = zenoh::Config::from_json5(&client_config(endpoint, role, password, tls_link))
        .map_err(|e| Failure::BadInput(format!("{role}: the endpoint {endpoint:?} is not valid ({e})")))?;
    let deadline = Instant::now() + CONNECT_TIMEOUT;
    loop {
        match zenoh::open(config.clone()).wait() {
            Ok(session) => return Ok(session),
            Err(e) if Instant::now() > deadline => {
                return Err(Failure::Run(format!("{role}: cannot connect to the router at {endpoint} ({e}); check the \
                                                 endpoint, that the router runs, and the credentials")));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(200)),
        }
    }
}

fn run(args: Args) -> Result<u64, Failure> {
    let path = scenario::scenario_path(&args.scenario, &repo_root());
    let scenario = scenario::load(&path)?;
    let file = path.display().to_string();
    let seed = args.seed.unwrap_or(scenario.seed);
    let spec = scenario.roles.get(&args.role).ok_or_else(|| Failure::BadInput(format!(
        "{file}: roles.{}: no such role in the scenario (fix: use one of: {})", args.role,
        scenario.roles.keys().cloned().collect::<Vec<_>>().join(", "))))?;
    let implementation = args.implementation.clone().unwrap_or_else(|| spec.implementation.clone());
    let name = implementation.strip_prefix("rust:").ok_or_else(|| Failure::BadInput(format!(
        "{file}: roles.{}.impl: {implementation:?} is not a Rust implementation (fix: write impl = \"rust:<name>\" with \
         one of: {}, or run the role with `simrob node`)", args.role, simrob_bus::NAMES.join(", "))))?;
    let participant = simrob_bus::make(name, spec.period).ok_or_else(|| Failure::BadInput(format!(
        "{file}: roles.{}.impl: no Rust implementation {name:?} (fix: use one of: {})", args.role,
        simrob_bus::NAMES.iter().map(|n| format!("rust:{n}")).collect::<Vec<_>>().join(", "))))?;
    let ctx = Context { role: args.role.clone(), params: spec.params.clone(), dt_s: scenario.dt_s, run_seed: seed,
                        file: file.clone(), sections: scenario.sections.clone() };
    if args.stdio {
        let mut participant = participant;
        participant.setup(&ctx).map_err(|e| Failure::BadInput(format!("{file}: roles.{}: {e}", args.role)))?;
        simrob_bus::bridge::serve(participant, &args.role, &mut std::io::stdin().lock(), &mut std::io::stdout().lock())
            .map_err(|e| Failure::Run(format!("role {:?} over stdio: {e}", args.role)))?;
        return Ok(0);
    }
    let password = args.credentials.as_deref().map(|c| own_password(c, &args.role)).transpose()?;
    let run_id = args.run_id.clone().unwrap_or_else(|| format!("{}-s{seed}", scenario.name));
    let tls_link = match &args.tls {
        Some(folder) => {
            simrob_bus::tls::require_tls_endpoint(&args.connect).map_err(Failure::BadInput)?;
            Some(simrob_bus::tls::client_link_json(folder, &args.role).map_err(Failure::BadInput)?)
        }
        None => None,
    };
    let session = connect(&args.connect, &args.role, password.as_deref(), tls_link.as_deref())?;
    let keys = RunKeys::new(&run_id);
    let role = &args.role;
    let keys_prefix_swap = keys.ctl(&format!("swap/{role}"));
    let takeover = args.takeover.clone().map(|nonce| Takeover { nonce, at_tick: args.at_tick });
    let failed = |e: NodeError, alive: &str| match e {
        NodeError::Refused(holder) => Failure::Run(format!(
            "role {role:?} on key {alive:?}: another instance ({}) already serves this role in the run at {}; this \
             one did not start. To replace a role, use `simrob swap {role}`", &holder[..holder.len().min(8)], args.connect)),
        NodeError::Step { tick, problem } => Failure::Run(format!("role {role:?} at tick {tick}: {problem}")),
        NodeError::Zenoh(problem) => Failure::Run(format!("role {role:?}: Zenoh at {}: {problem}", args.connect)),
        NodeError::NoTakeover => Failure::Run(format!(
            "role {role:?} on key {:?}: no conductor handed the role over within {} s; is the run still going at {}?",
            keys_prefix_swap, TAKEOVER_TIMEOUT.as_secs(), args.connect)),
    };
    let alive = keys.alive_of_role(role);
    let swapping = takeover.is_some();
    let mut node = Node::new(participant, &ctx, &implementation, keys, session, takeover).map_err(|e| failed(e, &alive))?;
    node.start().map_err(|e| failed(e, &alive))?;
    if swapping {
        let at = args.at_tick.map_or("the next tick boundary".to_string(), |t| format!("tick {t}"));
        eprintln!("{role}: asked to take over at {at}; waiting for the conductor");
    }
    let outcome = node.run();
    let steps = node.steps;
    node.close();
    outcome.map_err(|e| failed(e, &alive))?;
    eprintln!("{role}: {implementation} stepped {steps} ticks");
    if swapping {
        println!("{{\"role\": \"{role}\", \"impl\": \"{implementation}\", \"steps\": {steps}}}");
    }
    Ok(steps)
}

fn main() -> ExitCode {
    let outcome = parse_args().and_then(run);
    match outcome {
        Ok(_) => ExitCode::SUCCESS,
        Err(Failure::BadInput(message)) => {
            eprintln!("simrob: error: {message}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
        Err(Failure::Run(message)) => {
            eprintln!("simrob: run failed: {message}");
            ExitCode::from(EXIT_FAILED)
        }
    }
}

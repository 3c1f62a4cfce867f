//! simrob's participant runtime in Rust: the participant trait, the Zenoh node with the protocol of
//! bus/node.py, the scenario fields a node needs, and the `counters` roles (docs/wire-protocol.md).

pub mod bridge;
pub mod counters;
pub mod node;
pub mod participant;
pub mod scenario;
pub mod tls;
pub mod vital;

/// The Rust implementations a scenario may name as `impl = "rust:<name>"`.
pub const NAMES: [&str; 3] = ["counter", "watcher", "vital"];

/// A new participant for `rust:<name>`; `period` is the scenario's (None: the implementation's default).
pub fn make(name: &str, period: Option<Option<u64>>) -> Option<Box<dyn participant::Participant>> {
    match name {
        "vital" => Some(Box::new(vital::Vital::new(period.unwrap_or(Some(1))))),
        _ => counters::make(name, period),
    }
}

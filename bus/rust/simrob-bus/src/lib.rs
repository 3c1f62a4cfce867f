//! simrob's participant runtime in Rust: the participant trait, the Zenoh node with the protocol of
//! bus/node.py, the scenario fields a node needs, and the `counters` roles (docs/wire-protocol.md).

pub mod bridge;
pub mod counters;
pub mod node;
pub mod participant;
pub mod scenario;

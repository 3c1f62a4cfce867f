//! simrob's wire format in Rust: the canonical codec, the clock messages, R250 and detmath, with the bits
//! of the Python `bus` package (docs/wire-protocol.md).

pub mod codec;
pub mod detmath;
pub mod fsum;
pub mod messages;
pub mod r250;

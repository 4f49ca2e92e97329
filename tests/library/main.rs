//! The in-process tier: the library and the core called directly, and the repository's own
//! documents and sources read as files. No daemon, no outside program.
//!
//! One test binary for the tier (as `tests/daemon` and `tests/peers` are): each file of its own
//! would be compiled and linked apart, and the whole suite would pay for that in every build.

#[path = "../common/mod.rs"]
mod common;

mod contract;
mod disturbed_base;
mod frames_chunked;
mod house;
mod positions;
mod real_record;
mod sim_vehicle;

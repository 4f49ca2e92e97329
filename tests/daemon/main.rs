//! The process tier: the real `gyrolatd` and `gyrolat` run as processes on temporary sockets,
//! real ptys and real signals, as a user and systemd run them.
//!
//! One test binary for the tier: see `tests/library/main.rs`.

#[path = "../common/mod.rs"]
mod common;

mod cli;
mod cli_allan;
mod cli_simulate;
mod config;
mod config_extremes;
mod metrics;
mod probe;
mod samples;
mod serial_pty;
mod socket;
mod state;
mod systemd;

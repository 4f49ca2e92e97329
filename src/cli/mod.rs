//! The `gyrolat` tool's subcommands (INTERFACE.md §4). Each module has a clap `Args` struct and a
//! `run` that prints through `error::Stdout` and returns a `CliError` when it fails; [`main`]
//! only dispatches, and says the error.
//!
//! The modules import one another one way only, with no cycle: `allan` uses `plot` (which
//! takes plain curves), `budget` uses `solve`'s formula choice, `replay` uses `watch`'s
//! rendering, `probe` uses `config` to write its section; they use `error` and `args` (the
//! arguments several share). This module is the front door: [`main`], which dispatches, and
//! [`tools`], what the evaluation and the tests call of the subcommands' code.

mod allan;
mod args;
mod budget;
mod error;
mod plot;
mod probe;
mod replay;
mod simulate;
mod solve;
mod watch;

/// The offline tools' code, as `gyrolat allan` and `gyrolat replay` run it, for the evaluation
/// and the tests that check those tools' results without a process between.
pub mod tools {
    pub use super::allan::{AccelFit, AllanReport, Fitted, GyroFit, allan, sensor_toml};
    pub use super::plot::register_font;
    pub use super::replay::replay;
}

use clap::{Parser, Subcommand};
use std::io::Write;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    version,
    about = "Latitude from an IMU: watch gyrolatd, solve and budget by hand, simulate"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Watch the daemon's reports.
    Watch(watch::WatchArgs),
    /// Latitude from averaged gyro and accelerometer vectors.
    Solve(solve::SolveArgs),
    /// The sensor accuracy a latitude error needs.
    Budget(budget::BudgetArgs),
    /// Run the daemon's pipeline over a capture and print the final report.
    Replay(replay::ReplayArgs),
    /// Write a synthetic IMU stream in any protocol.
    Simulate(Box<simulate::SimulateArgs>),
    /// The Allan deviation of every axis of a capture.
    Allan(allan::AllanArgs),
    /// What a serial port's IMU speaks (baud, protocol, rate, settings), or its udev rule.
    Probe(probe::ProbeArgs),
}

/// `gyrolat`'s whole main: parses the arguments, runs the subcommand and says its error (the
/// exit codes of INTERFACE.md §4). The binary only calls this.
pub fn main() -> ExitCode {
    let done = match Cli::parse().command {
        Command::Solve(a) => solve::run(&a),
        Command::Budget(a) => budget::run(&a),
        Command::Watch(a) => watch::run(&a),
        Command::Replay(a) => replay::run(&a),
        Command::Simulate(a) => simulate::run(&a),
        Command::Allan(a) => allan::run(&a),
        Command::Probe(a) => probe::run(&a),
    };
    match done {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of the output went away (a pipe to `head` that has read enough): nothing
        // is wrong and nothing more is wanted.
        Err(e) if e.is_broken_pipe() => ExitCode::SUCCESS,
        Err(e) => {
            // Said here and only here; a stderr that cannot take it leaves the exit code.
            let _ = writeln!(std::io::stderr(), "{e}");
            ExitCode::from(e.code())
        }
    }
}

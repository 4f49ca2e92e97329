//! `gyrolat`: watch the daemon, solve and budget by hand, simulate an IMU (INTERFACE.md §4).

use clap::{Parser, Subcommand};
use gyrolat::cli;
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
    Watch(cli::watch::WatchArgs),
    /// Latitude from averaged gyro and accelerometer vectors.
    Solve(cli::solve::SolveArgs),
    /// The sensor accuracy a latitude error needs.
    Budget(cli::budget::BudgetArgs),
    /// Run the daemon's pipeline over a capture and print the final report.
    Replay(cli::replay::ReplayArgs),
    /// Write a synthetic IMU stream in any protocol.
    Simulate(Box<cli::simulate::SimulateArgs>),
    /// The Allan deviation of every axis of a capture.
    Allan(cli::allan::AllanArgs),
    /// What a serial port's IMU speaks (baud, protocol, rate, settings), or its udev rule.
    Probe(cli::probe::ProbeArgs),
}

fn main() -> ExitCode {
    let done = match Cli::parse().command {
        Command::Solve(a) => cli::solve::run(&a),
        Command::Budget(a) => cli::budget::run(&a),
        Command::Watch(a) => cli::watch::run(&a),
        Command::Replay(a) => cli::replay::run(&a),
        Command::Simulate(a) => cli::simulate::run(&a),
        Command::Allan(a) => cli::allan::run(&a),
        Command::Probe(a) => cli::probe::run(&a),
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

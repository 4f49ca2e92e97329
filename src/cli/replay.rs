//! `gyrolat replay`: the daemon's own pipeline (decode, calibrate, estimate) over a capture, as
//! fast as possible, no socket; prints the final `LATITUDE` report.

use crate::config::Config;
use crate::estimator::Estimator;
use crate::publish::protocol::{self, Latitude, Snapshot};
use crate::source::replay::ReplayReader;
use clap::Args;
use std::time::SystemTime;

/// `gyrolat replay`.
#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// The config and the capture.
    #[command(flatten)]
    pub capture: super::CaptureArgs,
    /// Print the report as one JSON line.
    #[arg(long)]
    pub json: bool,
}

/// Runs the pipeline over a capture and returns the final report.
pub fn replay(config: &Config, file: &std::path::Path) -> Result<Latitude, String> {
    let mut reader = ReplayReader::open(file, &config.capture())
        .map_err(|e| format!("{}: {e}", file.display()))?;
    let mut estimator = Estimator::new(config.estimator).with_calibration(config.calibration);
    reader.feed_all(&mut estimator);
    if let Some(e) = reader.error() {
        return Err(format!("{}: {e}", file.display()));
    }
    let snap = Snapshot {
        estimate: estimator.estimate(),
        frames: reader.counts(),
        restored: None,
        device: Some(reader.health()),
        gnss: None,
    };
    Ok(protocol::latitude(&snap, SystemTime::now()))
}

/// Runs the subcommand; returns the exit code.
pub fn run(args: &ReplayArgs) -> i32 {
    let (config, file) = match args.capture.load("replay") {
        Ok(c) => c,
        Err(code) => return code,
    };
    match replay(&config, &file) {
        Ok(report) if args.json => {
            println!(
                "{}",
                serde_json::to_string(&report).expect("reports serialise")
            );
            0
        }
        Ok(report) => {
            println!("{}", super::watch::render(&report));
            0
        }
        Err(e) => {
            eprintln!("gyrolat replay: {e}");
            1
        }
    }
}

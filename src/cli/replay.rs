//! `gyrolat replay`: the daemon's own pipeline (decode, calibrate, estimate) over a capture, as
//! fast as possible, no socket; prints the final `LATITUDE` report.

use super::error::{CliError, Stdout};
use crate::config::Config;
use crate::estimator::Estimator;
use crate::publish::protocol::{self, Latitude, Snapshot};
use crate::source::replay::ReplayReader;
use clap::Args;
use std::time::SystemTime;

/// `gyrolat replay`.
#[derive(Args, Debug)]
pub(crate) struct ReplayArgs {
    /// The config and the capture.
    #[command(flatten)]
    pub capture: super::args::CaptureArgs,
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

/// Runs the subcommand. `Err` exits 78 for an invalid config, 2 for no capture, 1 when the
/// capture cannot be read.
pub(crate) fn run(args: &ReplayArgs) -> Result<(), CliError> {
    let (config, file) = args.capture.load("replay")?;
    let report = replay(&config, &file).map_err(|e| CliError::failed("replay", e, 1))?;
    let mut out = Stdout::new("replay");
    if args.json {
        writeln!(
            out,
            "{}",
            serde_json::to_string(&report).expect("reports serialise")
        )?;
    } else {
        writeln!(out, "{}", super::watch::render(&report))?;
    }
    out.flush()
}

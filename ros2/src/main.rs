//! `gyrolat-ros2`: the bridge's process: its command line, logging and signals (the crate's
//! library is the rest).
//!
//! Exit status: 0 on SIGTERM or SIGINT; 78 (`EX_CONFIG`) for a config it refuses (or a
//! `ROS_DOMAIN_ID` that is not a domain); 69
//! (`EX_UNAVAILABLE`) when DDS cannot start; 76 (`EX_PROTOCOL`) for a daemon of another
//! protocol.

use clap::Parser;
use gyrolat_ros2::bridge;
use gyrolat_ros2::config::{self, Config};
use std::path::PathBuf;
use std::process::ExitCode;
use tokio_util::sync::CancellationToken;

/// gyrolatd's IMU and attitude on ROS 2 topics (imu/data_raw, imu/data).
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// The daemon's socket (overrides `[daemon] socket`; default /run/gyrolat/gyrolat.sock).
    #[arg(long, value_name = "PATH")]
    socket: Option<PathBuf>,
    /// The config file (`[daemon]`, `[ros2]`); without one, every default.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The ROS 2 namespace of the node and its relative topics (overrides `[ros2] namespace`).
    #[arg(long, value_name = "NS")]
    namespace: Option<String>,
    /// Check the config, print it with every default filled in, and exit (0 if valid, 78 if
    /// not).
    #[arg(long)]
    check_config: bool,
}

const EX_CONFIG: u8 = 78;
const EX_UNAVAILABLE: u8 = 69;
const EX_PROTOCOL: u8 = 76;

fn main() -> ExitCode {
    let args = Args::parse();
    logging();
    let config = match load(&args) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("gyrolat-ros2: {e}");
            return ExitCode::from(EX_CONFIG);
        }
    };
    if let Err(e) = bridge::domain_id() {
        eprintln!("gyrolat-ros2: {e}");
        return ExitCode::from(EX_CONFIG);
    }
    if args.check_config {
        print!("{}", config.effective());
        return ExitCode::SUCCESS;
    }
    let dds = match bridge::Dds::open(&config) {
        Ok(d) => d,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::from(EX_UNAVAILABLE);
        }
    };
    let runtime = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            tracing::error!("the runtime: {e}");
            return ExitCode::from(EX_UNAVAILABLE);
        }
    };
    let outcome = runtime.block_on(async {
        let shutdown = CancellationToken::new();
        tokio::spawn(gyrolat_client::bridge::stop_on_signal(shutdown.clone()));
        bridge::run(&config, &dds, &shutdown).await
    });
    match outcome {
        Ok(()) => {
            tracing::info!("stopped");
            ExitCode::SUCCESS
        }
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::from(EX_PROTOCOL)
        }
    }
}

/// The config file, with the command line's overrides, checked.
fn load(args: &Args) -> Result<Config, config::Invalid> {
    let mut text = match &args.config {
        Some(path) => std::fs::read_to_string(path)
            .map_err(|e| config::Invalid(format!("{}: {e}", path.display())))?,
        None => String::new(),
    };
    let mut config: Config = Config::parse(&text).map_err(|config::Invalid(e)| {
        let file = args.config.as_deref().unwrap_or("(no file)".as_ref());
        config::Invalid(format!("{}: {e}", file.display()))
    })?;
    if args.socket.is_some() || args.namespace.is_some() {
        if let Some(s) = &args.socket {
            config.daemon.socket = s.clone();
        }
        if let Some(ns) = &args.namespace {
            config.ros2.namespace = ns.clone();
        }
        // Checked again with the overrides, as a file would be.
        text = config.effective();
        config = Config::parse(&text)
            .map_err(|config::Invalid(e)| config::Invalid(format!("the command line: {e}")))?;
    }
    Ok(config)
}

/// Logs to stderr; under journald (`JOURNAL_STREAM`) without a time of its own, which the
/// journal adds. `RUST_LOG` filters (default `info`; RustDDS's own chatter at `warn`, and
/// not ros2-client's note that `ROS_DISTRO` is unset, which it is without a ROS install).
fn logging() {
    gyrolat_client::bridge::logging(
        "info,rustdds=warn,ros2_client=warn,ros2_client::distributions=error",
    );
}

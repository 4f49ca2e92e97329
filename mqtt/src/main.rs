//! `gyrolat-mqtt`: the bridge's process: its command line, logging and signals (the crate's
//! library is the rest).
//!
//! Exit status: 0 on SIGTERM or SIGINT; 78 (`EX_CONFIG`) for a config it refuses (or a CA,
//! certificate, key or password file it cannot read); 76 (`EX_PROTOCOL`) for a daemon of
//! another protocol. A broker that is away or refuses is retried, never a reason to exit.

use clap::Parser;
use gyrolat_mqtt::config::{self, Config};
use gyrolat_mqtt::{bridge, broker};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use tokio_util::sync::CancellationToken;

/// gyrolatd's reports to an MQTT broker: retained latitude, last fix and online status.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Args {
    /// The config file (`[mqtt]` with at least `url`, and `[daemon]`).
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// Check the config (and read its CA, certificate, key and password files), print it with
    /// every default filled in, and exit (0 if valid, 78 if not).
    #[arg(long)]
    check_config: bool,
}

const EX_CONFIG: u8 = 78;
const EX_PROTOCOL: u8 = 76;

fn main() -> ExitCode {
    let args = Args::parse();
    logging();
    let loaded = load(&args.config).and_then(|c| broker::options(&c).map(|o| (c, o)));
    let (config, options) = match loaded {
        Ok(c) => c,
        Err(e) => {
            eprintln!("gyrolat-mqtt: {e}");
            return ExitCode::from(EX_CONFIG);
        }
    };
    if args.check_config {
        print!("{}", config.effective());
        return ExitCode::SUCCESS;
    }
    let runtime = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            tracing::error!("the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let outcome = runtime.block_on(async {
        let shutdown = CancellationToken::new();
        tokio::spawn(gyrolat_client::bridge::stop_on_signal(shutdown.clone()));
        bridge::run(&config, options, &shutdown).await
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

/// The config file, checked; its relative paths are its folder's.
fn load(path: &Path) -> Result<Config, config::Invalid> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| config::Invalid(format!("{}: {e}", path.display())))?;
    let base = path.parent().unwrap_or(Path::new("."));
    Config::parse(&text, base)
        .map_err(|config::Invalid(e)| config::Invalid(format!("{}: {e}", path.display())))
}

/// Logs to stderr; under journald (`JOURNAL_STREAM`) without a time of its own, which the
/// journal adds. `RUST_LOG` filters (default `info`, rumqttc's own at `warn`).
fn logging() {
    gyrolat_client::bridge::logging("info,rumqttc=warn");
}

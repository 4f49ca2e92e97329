//! `gyrolatd`: reads an IMU, estimates latitude, publishes it on a Unix socket (interface §1).

use anyhow::Context;
use clap::Parser;
use gyrolat::config::{Config, DEFAULT_CONFIG_PATH};
use gyrolat::{daemon, logging};
use std::path::PathBuf;
use std::process::ExitCode;
use tokio_util::sync::CancellationToken;

/// sysexits.h EX_CONFIG: the config is invalid.
const EX_CONFIG: u8 = 78;

#[derive(Parser)]
#[command(
    version,
    about = "Latitude from a strapdown IMU on a fixed base, published on a Unix socket"
)]
struct Args {
    /// The config file.
    #[arg(long, default_value = DEFAULT_CONFIG_PATH)]
    config: PathBuf,
    /// Validate the config, print the effective config, and exit.
    #[arg(long)]
    check_config: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let config = match Config::load(&args.config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("gyrolatd: invalid config: {e}");
            return ExitCode::from(EX_CONFIG);
        }
    };
    if args.check_config {
        print!("{}", config.effective_toml());
        eprintln!("gyrolatd: {} is valid", args.config.display());
        return ExitCode::SUCCESS;
    }
    let reload = logging::init(&config.log_level);
    match run(config, reload) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(config: Config, hooks: daemon::Hooks) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Runtime::new().context("starting the runtime")?;
    runtime.block_on(async {
        let shutdown = CancellationToken::new();
        let on_signal = shutdown.clone();
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            .context("installing the SIGTERM handler")?;
        tokio::spawn(async move {
            tokio::select! {
                _ = term.recv() => tracing::info!("SIGTERM"),
                _ = tokio::signal::ctrl_c() => tracing::info!("SIGINT"),
            }
            on_signal.cancel();
        });
        daemon::run(config, shutdown, hooks).await
    })
}

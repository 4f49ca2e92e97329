//! `gyrolatd`'s process: it reads an IMU, estimates latitude, publishes it on a Unix socket
//! (INTERFACE.md §1).
//!
//! Here is decided what [`run`] leaves to its caller: where the listening socket comes from (the
//! one systemd passes, or one bound at `[publish] socket`), the runtime (one thread: the daemon
//! is I/O-bound and a single thread wakes least), logging and signals.

use super::core_loop::Hooks;
use super::serve::run;
use crate::config::{Config, DEFAULT_CONFIG_PATH};
use crate::{logging, publish, systemd};
use anyhow::Context;
use clap::Parser;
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

/// `gyrolatd`'s whole main: the arguments, the config (exit 78 when it is invalid), logging,
/// then [`run`] on a one-thread runtime. The binary only calls this.
pub fn main() -> ExitCode {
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
    let level = logging::init(&config.log_level);
    let hooks = Hooks {
        set_log_level: Box::new(move |l| level.set(l)),
    };
    match on_runtime(config, hooks) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            ExitCode::FAILURE
        }
    }
}

/// [`run`] on a one-thread runtime, with the signals and the listening socket.
fn on_runtime(config: Config, hooks: Hooks) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the runtime")?;
    let result = runtime.block_on(async {
        // The stop's handlers before the socket: a client (or systemd) may signal as soon as it
        // can connect, and a signal with no handler yet would kill the daemon, its socket file
        // and state left behind.
        use tokio::signal::unix::{SignalKind, signal};
        let mut term = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
        let mut int = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
        let (listener, socket_file) =
            match systemd::listener().context("taking the socket systemd passed")? {
                Some(l) => {
                    tracing::info!("listening on the socket systemd passed");
                    (l, None)
                }
                None => {
                    let p = &config.publish;
                    let (l, f) = publish::bind(&p.socket, p.socket_mode)?;
                    tracing::info!(
                        "listening on {} (mode {:o})",
                        p.socket.display(),
                        p.socket_mode
                    );
                    (l, Some(f))
                }
            };
        let shutdown = CancellationToken::new();
        let on_signal = shutdown.clone();
        tokio::spawn(async move {
            tokio::select! {
                _ = term.recv() => tracing::info!("SIGTERM"),
                _ = int.recv() => tracing::info!("SIGINT"),
            }
            on_signal.cancel();
        });
        run(config, listener, shutdown, hooks).await?;
        // Our socket file goes, if it is still ours.
        drop(socket_file);
        Ok(())
    });
    // A blocking task may still run: a client's reset check stuck in an NSS group lookup (a
    // hung LDAP, say). The stop does not wait for it past this; the state is already written.
    runtime.shutdown_timeout(EXIT_GRACE);
    result
}

/// How long the stop waits for blocking tasks still running.
const EXIT_GRACE: std::time::Duration = std::time::Duration::from_secs(2);

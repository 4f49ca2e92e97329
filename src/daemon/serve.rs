//! The daemon in one process: [`run`] serves a listener with the config's source until it is
//! told to stop, so `gyrolatd`'s main and a test wire the whole daemon the same way.

use super::core_loop::{Core, Hooks};
use super::state::Disk;
use crate::config::{Config, SourceConfig};
use crate::publish::protocol::Snapshot;
use crate::publish::server::{self, Hub};
use crate::systemd::Notifier;
use std::time::Duration;
use tokio::net::UnixListener;
use tokio::sync::{mpsc, watch};
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

/// How long the stop waits for the clients and the tasks to end.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(2);

/// Why the daemon could not run.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// A signal handler could not be installed.
    #[error("installing the {signal} handler: {source}")]
    Signal {
        /// Which.
        signal: &'static str,
        /// Why.
        source: std::io::Error,
    },
}

/// Serves `listener` with the config's source until `shutdown` is cancelled; SIGHUP reloads the
/// config from its file. Tells systemd (if there is one) when it is ready, how it is, and that it
/// is alive.
pub async fn run(
    config: Config,
    listener: UnixListener,
    shutdown: CancellationToken,
    hooks: Hooks,
) -> Result<(), DaemonError> {
    serve(
        config,
        listener,
        shutdown,
        hooks,
        Notifier::from_env(),
        super::state::write,
    )
    .await
}

/// [`run`], telling `notifier` and writing `[state]` with `disk` (a test's own, in tests).
async fn serve(
    config: Config,
    listener: UnixListener,
    shutdown: CancellationToken,
    hooks: Hooks,
    notifier: Notifier,
    disk: Disk,
) -> Result<(), DaemonError> {
    if let SourceConfig::Serial { device, .. } = &config.source
        && let Some(advice) = crate::systemd::device_policy_advice(device)
    {
        tracing::warn!("{advice}");
    }
    let mut hangup = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::hangup())
        .map_err(|source| DaemonError::Signal {
            signal: "SIGHUP",
            source,
        })?;

    let (snapshot_tx, snapshot_rx) = watch::channel(Snapshot::EMPTY);
    let (command_tx, command_rx) = mpsc::channel(16);
    let hub = Hub::new(&config.publish, snapshot_rx, command_tx);
    let tracker = TaskTracker::new();
    let tasks = shutdown.child_token();
    tracker.spawn(server::serve(
        listener,
        hub.clone(),
        tasks.clone(),
        tracker.clone(),
    ));

    let mut core = Core::new(
        config,
        hub,
        snapshot_tx,
        notifier.clone(),
        (&tasks, &tracker),
        disk,
    );
    core.start();
    notifier.ready(&core.status_line());
    core.run(&shutdown, command_rx, &mut hangup, &hooks).await;

    tracing::info!("stopping");
    notifier.stopping();
    tasks.cancel();
    tracker.close();
    let tasks_end = async {
        if tokio::time::timeout(SHUTDOWN_GRACE, tracker.wait())
            .await
            .is_err()
        {
            tracing::warn!("some tasks did not stop within {SHUTDOWN_GRACE:?}");
        }
    };
    tokio::join!(core.save_last(), tasks_end);
    Ok(())
}

/// The whole daemon in one process (`tests.rs`, beside this file).
#[cfg(test)]
#[path = "tests.rs"]
mod tests;

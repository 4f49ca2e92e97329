//! What a bridge process built on this client shares (feature `bridge`): the `[daemon]` section
//! of its config and the error a refused config is, its logging, and its stop at SIGTERM or
//! SIGINT. `gyrolat-ros2` and `gyrolat-mqtt` are two; a fleet's own would be a third.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use tokio_util::sync::CancellationToken;

/// The daemon's socket, as its own default (`[publish] socket`).
pub const DEFAULT_SOCKET: &str = "/run/gyrolat/gyrolat.sock";

/// A bridge's `[daemon]` section: where the daemon is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaemonSection {
    /// `socket`: the daemon's Unix socket.
    pub socket: PathBuf,
}

impl Default for DaemonSection {
    fn default() -> DaemonSection {
        DaemonSection {
            socket: DEFAULT_SOCKET.into(),
        }
    }
}

/// What is wrong with a bridge's config: the message names the key (and, for the file's syntax, the
/// line and column).
#[derive(Debug)]
pub struct Invalid(pub String);

impl std::fmt::Display for Invalid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Invalid {}

/// Logs to stderr, filtered by `RUST_LOG` or else `default` (an `EnvFilter` directive, e.g.
/// `"info,rumqttc=warn"`); under journald (`JOURNAL_STREAM` set) without a time of its own,
/// which the journal adds.
pub fn logging(default: &str) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default));
    let fmt = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false);
    if std::env::var_os("JOURNAL_STREAM").is_some() {
        fmt.without_time().init();
    } else {
        fmt.init();
    }
}

/// Cancels `shutdown` at SIGTERM or SIGINT (a task of its own: spawn it).
pub async fn stop_on_signal(shutdown: CancellationToken) {
    use tokio::signal::unix::{SignalKind, signal};
    let (Ok(mut term), Ok(mut int)) = (
        signal(SignalKind::terminate()),
        signal(SignalKind::interrupt()),
    ) else {
        tracing::error!("cannot listen for SIGTERM and SIGINT");
        return;
    };
    tokio::select! {
        _ = term.recv() => {}
        _ = int.recv() => {}
    }
    shutdown.cancel();
}

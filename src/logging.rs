//! Logging through `tracing`: readable on a terminal, and under journald (`JOURNAL_STREAM` set)
//! without timestamps or colours, since the journal adds its own. `RUST_LOG` overrides
//! `[log] level`; a reload can change the level.

use crate::daemon::Hooks;
use tracing_subscriber::{EnvFilter, fmt, prelude::*, reload};

/// Installs the global subscriber; returns the hook that changes the level on reload.
pub fn init(level: &str) -> Hooks {
    let from_env = std::env::var("RUST_LOG").ok().filter(|s| !s.is_empty());
    let filter = from_env
        .as_deref()
        .and_then(|s| EnvFilter::try_new(s).ok())
        .unwrap_or_else(|| EnvFilter::new(level));
    let (filter, handle) = reload::Layer::new(filter);
    let journald = std::env::var_os("JOURNAL_STREAM").is_some();
    let registry = tracing_subscriber::registry().with(filter);
    if journald {
        registry
            .with(
                fmt::layer()
                    .with_writer(std::io::stderr)
                    .without_time()
                    .with_ansi(false)
                    .with_target(false),
            )
            .init();
    } else {
        let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
        registry
            .with(
                fmt::layer()
                    .with_writer(std::io::stderr)
                    .with_ansi(ansi)
                    .with_target(false),
            )
            .init();
    }
    Hooks {
        set_log_level: Box::new(move |level| {
            if from_env.is_some() {
                return Ok(()); // RUST_LOG wins over the file, on reload too.
            }
            let filter = EnvFilter::try_new(level).map_err(|e| e.to_string())?;
            handle.reload(filter).map_err(|e| e.to_string())
        }),
    }
}

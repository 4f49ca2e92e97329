//! Logging through `tracing`: readable on a terminal, and under journald (`JOURNAL_STREAM` set)
//! without timestamps or colours, since the journal adds its own. `RUST_LOG` overrides
//! `[log] level`; a reload can change the level.

use tracing_subscriber::{EnvFilter, Registry, fmt, prelude::*, reload};

/// Changes the level of the installed subscriber (a reload of `[log] level`).
pub struct LogLevel {
    handle: reload::Handle<EnvFilter, Registry>,
    /// `RUST_LOG` was set: it wins over the file, on reload too.
    from_env: bool,
}

impl LogLevel {
    /// Applies `level` (a level or a tracing filter); `Err` with the reason if it cannot.
    pub fn set(&self, level: &str) -> Result<(), String> {
        if self.from_env {
            return Ok(());
        }
        let filter = EnvFilter::try_new(level).map_err(|e| e.to_string())?;
        self.handle.reload(filter).map_err(|e| e.to_string())
    }
}

/// Installs the global subscriber; returns what changes its level on reload.
pub fn init(level: &str) -> LogLevel {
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
    LogLevel {
        handle,
        from_env: from_env.is_some(),
    }
}

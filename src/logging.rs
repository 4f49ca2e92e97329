//! Logging through `tracing`: readable on a terminal, and under journald (`JOURNAL_STREAM` set)
//! without timestamps or colours, since the journal adds its own, and with each line's level as
//! a syslog priority prefix (`<4>` for a warning), which journald turns into the entry's
//! `PRIORITY` (`journalctl -p warning` then shows the faults). `RUST_LOG` overrides
//! `[log] level`; a reload can change the level.

use tracing::{Event, Level, Subscriber};
use tracing_subscriber::fmt::format::{Format, Writer};
use tracing_subscriber::fmt::{FmtContext, FormatEvent, FormatFields};
use tracing_subscriber::registry::LookupSpan;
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
                    .event_format(Journald::default()),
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

/// The journal's line format: `<priority>` (sd-daemon(3)), then the message and its fields, no
/// time, level (the priority says it), target or colour.
struct Journald(Format<fmt::format::Full, ()>);

impl Default for Journald {
    fn default() -> Journald {
        Journald(
            fmt::format()
                .without_time()
                .with_level(false)
                .with_target(false)
                .with_ansi(false),
        )
    }
}

/// The syslog priority of a tracing level: error 3, warning 4, info 6, debug and trace 7.
fn priority(level: &Level) -> u8 {
    match *level {
        Level::ERROR => 3,
        Level::WARN => 4,
        Level::INFO => 6,
        _ => 7,
    }
}

impl<S, N> FormatEvent<S, N> for Journald
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
{
    fn format_event(
        &self,
        ctx: &FmtContext<'_, S, N>,
        mut writer: Writer<'_>,
        event: &Event<'_>,
    ) -> std::fmt::Result {
        write!(writer, "<{}>", priority(event.metadata().level()))?;
        self.0.format_event(ctx, writer, event)
    }
}

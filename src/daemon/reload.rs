//! A reload's read of the config file, and of the DBC file it names, off the runtime thread.
//!
//! The runtime has one thread, which also sends the reports and feeds the watchdog, so the read
//! (a file on a stalled disk, or a FIFO that nothing writes) runs on tokio's blocking pool and
//! the loop waits for it in its `select!` like anything else. A read that has not ended within
//! [`RELOAD_TIMEOUT`] is given up: the reload is refused and the running config kept. Its
//! thread cannot be stopped while it is blocked in the kernel; it is left to end by itself, and
//! the process does not wait for it at exit (`gyrolatd`'s runtime shuts down with a grace).
//!
//! A SIGHUP that comes while a read is under way is remembered, once: when the read ends, the
//! file is read again, so the last SIGHUP is always answered by a read that began after it.

use crate::config::{Config, ConfigError};
use std::path::PathBuf;
use std::time::Duration;
use tokio::task::JoinHandle;
use tokio::time::Instant;

/// How long a reload may take to read its files. A config and its DBC are read in
/// milliseconds; this is a stalled disk or a FIFO, and well under the unit's `WatchdogSec`.
pub(super) const RELOAD_TIMEOUT: Duration = Duration::from_secs(5);

/// A read under way.
pub(super) struct Read {
    task: JoinHandle<Result<Config, ConfigError>>,
    deadline: Instant,
    /// A SIGHUP came meanwhile: read again when this one ends.
    pub(super) again: bool,
}

/// How a read ended.
pub(super) enum Outcome {
    /// The new config, valid.
    Loaded(Box<Config>),
    /// It could not be read, or it is not valid: the reason, with the key where there is one.
    Refused(String),
}

impl Read {
    /// Starts reading `path` on the blocking pool.
    pub(super) fn start(path: PathBuf) -> Read {
        Read {
            task: tokio::task::spawn_blocking(move || Config::load(&path)),
            deadline: Instant::now() + RELOAD_TIMEOUT,
            again: false,
        }
    }

    /// Waits for the read to end, or for its time to be up. Cancel-safe: the loop polls it
    /// again after each of its other events.
    pub(super) async fn outcome(&mut self) -> Outcome {
        match tokio::time::timeout_at(self.deadline, &mut self.task).await {
            Ok(Ok(Ok(config))) => Outcome::Loaded(Box::new(config)),
            Ok(Ok(Err(e))) => Outcome::Refused(e.to_string()),
            Ok(Err(e)) => Outcome::Refused(format!("the read failed: {e}")),
            Err(_) => Outcome::Refused(format!(
                "reading the files did not end within {RELOAD_TIMEOUT:?} (a stalled disk, or a \
                 FIFO that nothing writes?)"
            )),
        }
    }
}

/// What a reload's new config changes, beside what is applied in place (`[log] level`, the
/// clients' settings, the stale time); what takes effect only at the next start is logged.
pub(super) struct Changes {
    /// Calibration or averaging: the estimator starts afresh.
    pub(super) averaging: bool,
    /// The source or its recording: it is reopened.
    pub(super) source: bool,
    /// `[nmea]`, or the source (its THS mode): the writer is started again.
    pub(super) nmea: bool,
    /// `[gnss]`: gpsd's client is started again.
    pub(super) gnss: bool,
    /// `[metrics]`: the textfile's writer is started again.
    pub(super) metrics: bool,
}

impl Changes {
    /// From `old` to `new`.
    pub(super) fn between(old: &Config, new: &Config) -> Changes {
        if new.publish.socket != old.publish.socket
            || new.publish.socket_mode != old.publish.socket_mode
        {
            tracing::warn!("publish.socket and publish.socket_mode take effect at the next start");
        }
        if new.state != old.state {
            tracing::warn!("[state] takes effect at the next start");
        }
        Changes {
            averaging: new.calibration != old.calibration || new.estimator != old.estimator,
            source: old.source != new.source || old.record != new.record,
            nmea: old.nmea != new.nmea || old.source != new.source,
            gnss: old.gnss != new.gnss,
            metrics: old.metrics != new.metrics,
        }
    }
}

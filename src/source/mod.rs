//! Sources: the async edges that produce decoded [`Record`]s, one task each. They own the I/O
//! and the clock; decoding stays in [`crate::frame`], averaging in [`crate::estimator`].
//!
//! Every source reports through the same [`SourceEvent`] channel, so the daemon's core does not
//! care where samples come from: it sees a source open, records arrive with the decoder's
//! running counts, and the source close (and be retried) or, for a replay, end.

pub mod can;
pub mod replay;
pub mod serial;
pub mod simulator;

use crate::config::SourceConfig;
use crate::frame::FrameCounts;
use crate::sample::Record;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio_util::sync::CancellationToken;

/// How often a closed or missing device is tried again.
pub const RETRY_INTERVAL: Duration = Duration::from_secs(1);
/// Records sent to the core in one batch, at most.
pub const BATCH: usize = 512;

/// What a source tells the daemon.
#[derive(Debug)]
pub enum SourceEvent {
    /// The device is open (or the replay started); what it is, for the log.
    Opened(String),
    /// Decoded records, with the counts of the current decoder so far.
    Records(Vec<Record>, FrameCounts),
    /// The device went away (unplugged, interface down, error); it will be tried again.
    Closed {
        /// Why, for the log.
        reason: String,
        /// The final counts of the decoder that served it.
        counts: FrameCounts,
    },
    /// A replay reached the end of its file; nothing more will come.
    Ended(FrameCounts),
}

/// The sending side, with the cancellation every source obeys.
#[derive(Clone, Debug)]
pub struct Sink {
    tx: mpsc::Sender<SourceEvent>,
    cancel: CancellationToken,
}

impl Sink {
    /// A sink sending to `tx`, stopping at `cancel`.
    pub fn new(tx: mpsc::Sender<SourceEvent>, cancel: CancellationToken) -> Sink {
        Sink { tx, cancel }
    }

    /// Sends an event; false when the daemon is gone or stopping (the source should return).
    pub async fn send(&self, event: SourceEvent) -> bool {
        tokio::select! {
            _ = self.cancel.cancelled() => false,
            r = self.tx.send(event) => r.is_ok(),
        }
    }

    /// Sleeps; false if cancelled meanwhile.
    pub async fn sleep(&self, d: Duration) -> bool {
        tokio::select! {
            _ = self.cancel.cancelled() => false,
            _ = tokio::time::sleep(d) => true,
        }
    }

    /// The cancellation token.
    pub fn cancelled(&self) -> tokio_util::sync::WaitForCancellationFuture<'_> {
        self.cancel.cancelled()
    }
}

/// Runs the configured source until cancelled.
pub async fn run(config: SourceConfig, sink: Sink) {
    match config {
        SourceConfig::Serial {
            device,
            baud,
            protocol,
        } => serial::run(&device, baud, &protocol, sink).await,
        SourceConfig::Can { interface, can } => can::run(&interface, &can, sink).await,
        SourceConfig::Replay { file, speed, input } => {
            replay::run(&file, speed, &input, sink).await
        }
        SourceConfig::Simulator(sim) => simulator::run(&sim, sink).await,
    }
}
